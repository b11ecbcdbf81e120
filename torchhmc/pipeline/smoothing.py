"""The smoothed estimate of a finished run: the offline smoother
(:mod:`torchhmc.filters.smoothing`) over the clouds the frame loop kept, reported
beside the filtered estimate (which stays the run's, and the study's, criterion).

Memory: the loop keeps every frame's final cloud on the CPU in float32,
T x R x N x (D + 1) x 4 bytes: 250 frames of 1000 particles, 22 DOFs and one run
are 23 MB (PARTITIONED ANNEALED at budget 1000 has N = 200: 4.6 MB).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
import torch

from torchhmc.body.model import BodyModel
from torchhmc.filters.base import ParticleFilter
from torchhmc.filters.smoothing import (
    Smoothing,
    Transition,
    filter_transition,
    grid_log_weights,
    smooth_log_weights,
    weighted_mean,
)
from torchhmc.sequence.format import GroundTruth


@dataclass(frozen=True)
class SmoothedTrack:
    """The smoothed estimate of a run.

    method: ``ffbs``, ``lag:L``, ``passes:K`` or ``fit:S:W``; poses: (R, T, D)
    radians and metres; joints: (R, T, J, 3) metres (the evaluation joints);
    error_mm: (R, T) mean joint error per run and frame with ground truth; seconds:
    wall time of the backward pass (with ``passes:K``, the later passes' tracking too;
    with ``fit``, the fit); std: (D,) the transition's per-frame std it used (radians,
    metres; ``fit``: the walk's, which scales its temporal term);
    likelihood_calls_per_frame: per run, what the later passes of ``passes:K`` spent
    (0 for the others); silhouette_px: with ``fit``, (R, 2) each run's mean silhouette
    cost (pixels, torchhmc.cues.silhouette_distance) of the filtered and of the fitted
    poses, the fit's own measure of what it gained where there is no ground truth.
    """

    method: str
    poses: np.ndarray
    joints: np.ndarray
    error_mm: np.ndarray | None
    seconds: float
    std: np.ndarray
    likelihood_calls_per_frame: float = 0.0
    silhouette_px: np.ndarray | None = None

    @property
    def mean_joint_error_mm(self) -> float | None:
        return None if self.error_mm is None else float(self.error_mm.mean())


def smooth_clouds(
    particles: torch.Tensor,
    log_weights: torch.Tensor | None,
    particle_filter: ParticleFilter,
    model: BodyModel,
    smoothing: Smoothing,
    truth: GroundTruth | None = None,
    frames: np.ndarray | None = None,
    inflation: float = 1.0,
    log_likelihood: torch.Tensor | None = None,
) -> SmoothedTrack:
    """The smoothed estimate from the clouds: particles (T, R, N, D) and normalised
    log-weights (T, R, N) of every frame, the filter that made them (its walk is the
    transition: :func:`torchhmc.filters.smoothing.filter_transition`), the model for
    the joints; with ``truth`` and the video ``frames`` (T,), the joint error too;
    ``inflation`` multiplies the transition's std (1 in the tracker). ``passes:K``
    reads the points' ``log_likelihood`` (T, R, N) instead of ``log_weights`` (None:
    the clouds are the union of the passes', torchhmc.pipeline.passes)."""
    began = time.perf_counter()
    transition = _on_cpu(filter_transition(particle_filter, inflation))
    with torch.inference_mode():
        if smoothing.method == "passes":
            if log_likelihood is None:
                raise ValueError("passes:K smooths by the points' log-likelihood, none given")
            log_weights = grid_log_weights(particles, log_likelihood, transition)
        assert log_weights is not None
        log_w = smooth_log_weights(particles, log_weights, transition, smoothing)
        poses = weighted_mean(particles.double(), log_w).to(particles.dtype)  # (T, R, D)
        poses = poses.transpose(0, 1).contiguous()  # (R, T, D)
    seconds = time.perf_counter() - began
    return smoothed_track(
        smoothing, poses.numpy(), model, seconds, transition.std.cpu().numpy(), truth, frames
    )


def smoothed_track(
    smoothing: Smoothing,
    poses: np.ndarray,
    model: BodyModel,
    seconds: float,
    std: np.ndarray,
    truth: GroundTruth | None = None,
    frames: np.ndarray | None = None,
    silhouette_px: np.ndarray | None = None,
) -> SmoothedTrack:
    """The :class:`SmoothedTrack` of smoothed poses (R, T, D): their joints, and with
    ``truth`` and the video ``frames`` (T,) their joint error; ``silhouette_px`` (R, 2)
    as :class:`SmoothedTrack` has it."""
    from torchhmc.pipeline.tracking import joint_error_mm  # tracking imports this module

    with torch.inference_mode():
        joints = model.joints(torch.as_tensor(poses).to(model.lower)).cpu().numpy()
    error = None
    if truth is not None and frames is not None:
        error = joint_error_mm(
            joints, truth.joints[frames], model.spec.evaluation_joint_names, truth.names
        )
    return SmoothedTrack(
        str(smoothing), poses, joints, error, seconds, std, silhouette_px=silhouette_px
    )


def _on_cpu(transition: Transition) -> Transition:
    """The transition's tensors on the CPU, where the clouds are kept."""
    return replace(
        transition,
        std=transition.std.cpu(),
        lower=transition.lower.cpu(),
        upper=transition.upper.cpu(),
    )
