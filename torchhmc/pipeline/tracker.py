"""The tracker built from plain settings: the model sized to the subject, the
likelihood, the particle filter, the observer and the initial particles' prior.

    settings = TrackerSettings(filter="partitioned_qrs", budget=500, runs=2)
    result = build_tracker(settings, sequence).track(sequence, seed=0)

The apps (torchhmc-track, torchhmc-evaluate) turn their Hydra config into
these settings; nothing here reads Hydra or OmegaConf objects.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from torchhmc.body.model import BodyModel
from torchhmc.body.spec import BodySpec, load_body_spec, parse_body_spec
from torchhmc.config_files import group_values
from torchhmc.cues.likelihood import CueSettings, Likelihood, check_layers, cue_settings
from torchhmc.errors import InputError
from torchhmc.filters.base import ParticleFilter
from torchhmc.filters.dynamics import RandomWalk
from torchhmc.filters.registry import make_filter
from torchhmc.filters.smoothing import Smoothing, filter_transition, parse_smoothing
from torchhmc.initial_pose.auto_search import AUTO_INIT_LAYERS
from torchhmc.initial_pose.choice import initial_pose, resolve_init
from torchhmc.initial_pose.truth_fit import TruthFits
from torchhmc.observe.observation import (
    Observation,
    Observer,
    check_config,
    makeable_layers,
    observer_for_sequence,
)
from torchhmc.pipeline.filter_config import (
    CONVERTED_FILTER_KEYS,
    converted_filter_option,
    dynamics_from_config,
    filter_options,
    time_power,
)
from torchhmc.pipeline.fit_check import THRESHOLDS, FitMeter, person_held_share
from torchhmc.pipeline.fit_pass import FitParts, fit_estimate
from torchhmc.pipeline.linear_descent import step_backend
from torchhmc.pipeline.passes import more_passes
from torchhmc.pipeline.settings import TrackerSettings
from torchhmc.pipeline.smoothing import SmoothedTrack, smooth_clouds, smoothed_track
from torchhmc.pipeline.tracking import (
    LONG_FRAME_S,
    FrameRecord,
    LoopHooks,
    LoopSettings,
    TrackResult,
    track,
)
from torchhmc.resources import config_file
from torchhmc.sequence.format import GroundTruth
from torchhmc.sequence.loader import Frame, SequenceFolder

log = logging.getLogger("torchhmc")


@dataclass
class Tracker:
    """Everything :func:`torchhmc.pipeline.tracking.track` needs besides the sequence.

    prior_mean: (D,) the first pose, radians and metres; prior_std: (D,) the
    initial particles' spread; runs: the independent runs the filter was built
    for; start: the frame the prior belongs to; fits: the truth fits of this tracker
    (the initial pose's and the search diagnostic's are one, computed once per
    sequence and body and kept beside the sequence: torchhmc.initial_pose.truth_fit);
    background_source: where the silhouettes' background came from: "plates", or the
    frames it was learned from ("clip", "start"; "+segmenter" where it was learned
    outside a person segmenter's masks); "segmenter" for the person segmenter's mask of
    every frame (no background); None for the sequence's own masks;
    smoothing: the offline smoother run over the clouds once the frames are tracked
    (the result's ``smoothed``; torchhmc.pipeline.smoothing); fit_move: the steps of
    the fit move after a frame's filter step (torchhmc.pipeline.fit_move; 0: off), on
    every ``fit_move_every``-th frame.
    """

    model: BodyModel
    likelihood: Likelihood
    particle_filter: ParticleFilter
    observer: Observer
    prior_mean: torch.Tensor
    prior_std: torch.Tensor
    runs: int = 1
    start: int = 0
    fits: TruthFits = dataclasses.field(default_factory=TruthFits)
    background_source: str | None = None
    smoothing: Smoothing = dataclasses.field(default_factory=Smoothing)
    fit_move: int = 0
    fit_move_every: int = 1

    def track(
        self,
        seq: SequenceFolder,
        runs: int | None = None,
        seed: int = 0,
        start: int | None = None,
        stop: int | None = None,
        on_frame: Callable[[Frame, Observation, FrameRecord], None] | None = None,
        diagnose: bool = True,
        should_stop: Callable[[], bool] | None = None,
        on_start: Callable[[], None] | None = None,
        long_frame_s: float = LONG_FRAME_S,
        fit_check: bool = True,
        on_pass_frame: Callable[[int, int], None] | None = None,
    ) -> TrackResult:
        """:func:`torchhmc.pipeline.tracking.track` of ``seq`` frames [start, stop) with
        this tracker (``runs`` and ``start`` default to the built ones); with ground truth and
        ``diagnose``, the search diagnostic's scores too; ``should_stop`` ends it early;
        ``on_start`` is called when start-up is over (a progress bar's clock starts there);
        a stop drops a frame still running after ``long_frame_s`` seconds; ``fit_check``
        measures run 0's estimate against the silhouettes (torchhmc.pipeline.fit_check);
        with the tracker's ``smoothing``, the result's ``smoothed`` holds the smoothed
        estimate (and ``clouds`` the forward run's clouds); ``passes:K`` tracks the frames
        K - 1 more times first (torchhmc.pipeline.passes; ``on_pass_frame(done, total)``
        after each of their frames; a stop there leaves ``smoothed`` None); ``fit`` fits the
        filtered estimate afterwards (:meth:`fit_smoothed`; ``on_pass_frame`` after each
        chunk of frames, a stop there leaves ``smoothed`` None)."""
        runs = self.runs if runs is None else runs
        if runs != self.runs:
            raise InputError(
                "settings", "runs", f"got {runs}, the tracker was built for {self.runs}"
            )
        start = self.start if start is None else start
        reference = None
        if diagnose:
            poses = self.fits.poses(seq, self.model.spec)
            reference = None if poses is None else torch.from_numpy(poses).float()
        self.fits.store()  # the run goes ahead: what was fitted is kept for the next
        loop = LoopSettings(
            model=self.model,
            likelihood=self.likelihood,
            particle_filter=self.particle_filter,
            observer=self.observer,
            prior_mean=self.prior_mean,
            prior_std=self.prior_std,
            runs=runs,
            seed=seed,
            start=start,
            stop=stop,
            truth_poses=reference,
            long_frame_s=long_frame_s,
            fit_meter=FitMeter(self.model, self.likelihood.rig) if fit_check else None,
            keep_clouds=self.smoothing.keeps_clouds,
            fit_move=self.fit_move,
            fit_move_every=self.fit_move_every,
        )
        result = track(seq, loop, LoopHooks(on_frame, should_stop, on_start))
        if not self.smoothing.enabled or result.poses.shape[1] == 0:
            return result
        if self.smoothing.method == "fit":
            if should_stop is not None and should_stop():
                return result  # stopped: the frames done stand, not fitted
            result.smoothed = self.fit_smoothed(
                seq, result.poses, self.smoothing, start, on_pass_frame, should_stop
            )
            return result
        if result.clouds is None:
            return result
        frames = start + np.arange(result.joints.shape[1])
        truth = _truth_of(seq, frames)
        smooth = functools.partial(
            smooth_clouds,
            particle_filter=self.particle_filter,
            model=self.model,
            smoothing=self.smoothing,
            truth=truth,
            frames=frames,
        )
        if self.smoothing.method != "passes":
            result.smoothed = smooth(*result.clouds)
            return result
        if should_stop is not None and should_stop():
            return result  # stopped: the frames done stand, not tracked again
        passes = more_passes(
            seq, loop, result.clouds, self.smoothing.passes, should_stop, on_pass_frame
        )
        if passes is not None:
            smoothed = smooth(passes.particles, None, log_likelihood=passes.log_likelihood)
            result.smoothed = dataclasses.replace(
                smoothed,
                seconds=smoothed.seconds + passes.seconds,
                likelihood_calls_per_frame=passes.likelihood_calls_per_frame,
            )
        return result

    def fit_smoothed(
        self,
        seq: SequenceFolder,
        poses: np.ndarray,
        smoothing: Smoothing,
        start: int | None = None,
        on_frames: Callable[[int, int], None] | None = None,
        should_stop: Callable[[], bool] | None = None,
    ) -> SmoothedTrack | None:
        """``smooth=fit`` (torchhmc.pipeline.fit_pass) of a filtered estimate ``poses``
        (R, T, D) of ``seq``'s frames from ``start`` (default: the built one); with
        ground truth, its joint error; None where ``should_stop`` stopped it."""
        start = self.start if start is None else start
        parts = FitParts(self.model, self.likelihood, self.particle_filter, self.observer, start)
        fitted = fit_estimate(seq, poses, smoothing, parts, on_frames, should_stop)
        if fitted is None:
            return None
        frames = start + np.arange(poses.shape[1])
        std = filter_transition(self.particle_filter).std.cpu().numpy()
        truth = _truth_of(seq, frames)
        costs = np.stack((fitted.cost_before.mean(1), fitted.cost_after.mean(1)), -1)  # (R, 2)
        return smoothed_track(
            smoothing, fitted.poses, self.model, fitted.seconds, std, truth, frames, costs
        )


def _truth_of(seq: SequenceFolder, frames: np.ndarray) -> GroundTruth | None:
    """The sequence's ground truth where it covers the video ``frames`` (T,), else None."""
    truth = seq.ground_truth
    return None if truth is None or frames.max() >= len(truth.joints) else truth


def body_spec(value: object, source: str | None = None) -> BodySpec:
    """The body from a BodySpec, a shipped name (``"cones22"``), a YAML path or a mapping."""
    if isinstance(value, BodySpec):
        return value
    if isinstance(value, str):
        return load_body_spec(config_file("body", value))
    raw, where = group_values("body", value, source)  # type: ignore[arg-type]
    return parse_body_spec(raw, where)


def build_tracker(settings: TrackerSettings, seq: SequenceFolder) -> Tracker:
    """The tracker for ``seq`` from ``settings``: every group read and checked here
    (an unknown key or a bad value is an InputError naming its file and field)."""
    sources = settings.sources
    device = torch.device(settings.device)
    filter_raw, filter_source = group_values("filter", settings.filter, sources.get("filter"))
    options = filter_options(filter_raw, filter_source)
    if isinstance(settings.cues, CueSettings):
        cues, cues_source = settings.cues, sources.get("cues", "settings")
    else:
        cues_raw, cues_source = group_values("cues", settings.cues, sources.get("cues"))
        cues = cue_settings(cues_raw, cues_source)
    observe_raw, observe_source = group_values("observe", settings.observe, sources.get("observe"))
    spec = body_spec(settings.body, sources.get("body"))
    # The observer makes only the layers the active cues need (no edge maps without the
    # edge cue, no foreground samples without the dual cue by samples: each costs ms
    # per frame), and what init=auto reads; a cue needing one it cannot make is named.
    init = resolve_init(settings.init, seq)
    layers = cues.layers | (AUTO_INIT_LAYERS if init == "auto" else frozenset())
    can_make = makeable_layers(check_config(observe_raw, observe_source)["edges"])
    check_layers(cues, can_make, f"the observer ({observe_source})", cues_source)
    # The observer comes first: init=auto finds the first pose in what it sees.
    observer = observer_for_sequence(
        observe_raw, seq, device=device, source=observe_source, layers=layers
    )
    background_source = _background_source(observer, observe_raw, observe_source, seq)
    _warn_person_lost(observer, seq)
    # One fit of the truth for the first pose and the search diagnostic; stored when the
    # tracker tracks, so that a run refused below leaves the sequence folder as it was.
    fits = TruthFits(deferred=True)
    subject, pose = initial_pose(
        init,
        settings.init_file,
        spec,
        seq,
        settings.start,
        settings.origin,
        observer=observer,
        cues=cues,
        device=device,
        knobs=settings.auto_init,
        fits=fits,
    )
    # The filter's partition set decides the partition-aware likelihood's stages too.
    subject = subject.with_partition_set(str(filter_raw.get("partition_set", "paper")))
    model = BodyModel.from_spec(subject, device=device)
    fps = float(seq.fps)
    walk_raw = filter_raw.get("dynamics", {})
    dynamics = dynamics_from_config(
        {**walk_raw, "limit_mode": filter_raw.get("limit_mode", "clamp")},
        model,
        filter_source,
        fps=fps,
        scale=settings.dynamics_scale,
    )
    if settings.compile:  # the likelihood's own backend: nothing process-wide changes
        cues = dataclasses.replace(cues, backend="torch-compile")
    # The cameras the observations are made in (scaled where observe.max_pixels shrinks them).
    likelihood = Likelihood(model, observer.rig or seq.rig, cues)
    particle_filter = _particle_filter(
        filter_raw, filter_source, options, settings, model, dynamics, likelihood, fps
    )
    if settings.fit_move > 0 and step_backend("auto", model.lower) == "numba":
        from torchhmc.pipeline.linear_descent_numba import compile_ahead

        compile_ahead()  # the move's compiled steps, before the first frame's clock
    return Tracker(
        model,
        likelihood,
        particle_filter,
        observer,
        pose,
        dynamics.std * settings.init_noise,
        settings.runs,
        settings.start,
        fits,
        background_source,
        parse_smoothing(settings.smooth, settings.origin),
        settings.fit_move,
        settings.fit_move_every,
    )


def _warn_person_lost(observer: Observer, seq: SequenceFolder) -> None:
    """One warning before the tracking when a background learned outside the person
    segmenter's masks holds too little of the person it found (the fit check will call
    the run poor: :attr:`torchhmc.pipeline.fit_check.FitThresholds.person_held`), so a
    user can stop it at once."""
    share = person_held_share(getattr(observer.background, "person_held", None))
    if THRESHOLDS.loses_person(share):
        log.warning(
            "%s: observe: the silhouettes of the learning frames hold %.0f%% of the person "
            "the segmenter finds (threshold %.0f%%): the background learned around a person "
            "who stays in place keeps part of them, and the run will be marked poor; fix: "
            "observe.segmentation=person (docs/observe.md), or record background plates "
            "(docs/sequences.md)",
            seq.path,
            100 * share,
            100 * THRESHOLDS.person_held,
        )


def _background_source(
    observer: Observer, observe_raw: dict[str, Any], observe_source: str, seq: SequenceFolder
) -> str | None:
    """Where the silhouettes' background came from (Tracker.background_source);
    "segmenter" for silhouettes from the person segmenter on every frame."""
    if observer.segmentation == "person":
        return "segmenter"
    if observer.segmentation != "background":
        return None
    knobs = check_config(observe_raw, observe_source)
    source = "plates" if seq.has_background else str(knobs["learn_from"])
    if not seq.has_background and knobs.get("person_segmenter", "none") != "none":
        source += "+segmenter"  # learned outside a person segmenter's masks
    return source


def _particle_filter(
    filter_raw: dict[str, Any],
    filter_source: str,
    options: dict[str, Any],
    settings: TrackerSettings,
    model: BodyModel,
    dynamics: RandomWalk,
    likelihood: Likelihood,
    fps: float,
) -> ParticleFilter:
    """The filter group's filter over ``model``'s partitions, its options in the model's
    units (rates per frame at ``fps``); a filter's own check names the user's file."""
    walk_raw = filter_raw.get("dynamics", {})
    for key, option in CONVERTED_FILTER_KEYS.items():
        if key in filter_raw:
            options[option] = converted_filter_option(
                key,
                filter_raw[key],
                model,
                filter_source,
                fps=fps,
                scale=settings.dynamics_scale,
                power=time_power(walk_raw, filter_source),
            )
    partitions = [torch.tensor(dofs, device=settings.device) for _, dofs in model.spec.partitions]
    try:
        particle_filter = make_filter(
            str(filter_raw["name"]),
            settings.budget,
            dynamics,
            likelihood,
            partitions,
            runs=settings.runs,
            resampler=str(filter_raw.get("resampler", "multinomial")),
            layers=int(filter_raw.get("layers", 3)),
            **options,
        )
    except InputError as exc:
        if exc.source != "filter":
            raise
        # A filter's own check names the option; the user's file is the filter group's.
        raise InputError(filter_source, f"filter.{exc.field}", exc.problem) from None
    return particle_filter
