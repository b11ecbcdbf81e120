"""The fit move's descent on a linearised projection (rule X, docs/benchmarks.md).

The exact descent (torchhmc.pipeline.fit_pass.descend) projects the body anew at every
step: about 300 small torch operations for 22 numbers a run, 4-5 ms a step on one CPU
core, nearly all of it overhead. Here the body is projected once per frame: at the
estimates x0 (R, D), the sample pixels p0 and their Jacobian J in the DOFs by central
differences (:data:`DIFFERENCE`; the 2 D + 1 poses of every run in one batched
projection), the points' visibility found at x0 and kept over the steps.
Then S Adam steps (fit_pass.Adam, fit_pass.LEARNING_RATE) go down the same silhouette
cost (cues.silhouette_distance.pixel_cost) of the pixels p0 + J (x - x0), the joint
limits after every step. Why it is safe: the move's check (torchhmc.pipeline.fit_move)
scores the pose x itself with the cues, so a step the linear model got wrong is
refused, never taken blind; 10 steps of 0.01 move a limb by a few centimetres, where
the projection is close to linear.

Two backends of the steps, one rule: ``numba`` (one compiled loop,
linear_descent_numba.py) where the poses are on the CPU and numba is installed, else
``torch`` (the tensor code, any device). The same steps: in float64 to 1e-6, and the
first step's signs DOF by DOF in float32 (tests/pipeline/test_linear_descent.py; over
10 float32 steps Adam's sign-like updates let a DOF with a flat gradient wander a few
millimetres apart).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from torchhmc.body.geometry import project_cones
from torchhmc.body.model import BodyModel
from torchhmc.camera.rig import Rig
from torchhmc.cues.counts_numba import numba  # None where numba is not installed
from torchhmc.cues.silhouette_distance import SilhouetteTargets, pixel_cost, sample_visibility
from torchhmc.pipeline.fit_pass import LEARNING_RATE, Adam

#: Central differences' step for the Jacobian (radians and metres alike): float32
#: pixels of a few hundred round to 3e-5 px, so the derivatives (100-1000 px a radian)
#: keep about 4 digits.
DIFFERENCE = 1e-3
#: The steps' backends; "auto" takes numba where it serves (module docstring).
STEP_BACKENDS = ("auto", "numba", "torch")


@dataclass(frozen=True)
class Linearised:
    """R poses' sample pixels and their derivatives, for C cameras and P points a
    camera: start (R, D) the poses (radians, metres); pixels (R, C, P, 2) (x, y);
    jacobian (R, C, P, 2, D), pixels per radian or metre; seen (R, C, P) bool, the
    points visible at the poses (kept over the steps)."""

    start: torch.Tensor
    pixels: torch.Tensor
    jacobian: torch.Tensor
    seen: torch.Tensor


def linearise(model: BodyModel, rig: Rig, pattern: torch.Tensor, poses: torch.Tensor) -> Linearised:
    """The projection of ``poses`` (R, D) linearised (:class:`Linearised`), ``pattern``
    (K, 2) the likelihood's interior sample pattern."""
    with torch.no_grad():
        d = poses.shape[-1]
        seen = sample_visibility(model, rig, poses[:, None], pattern)[:, 0]  # (R, C, S, K)
        nudge = torch.eye(d, dtype=poses.dtype, device=poses.device) * DIFFERENCE
        around = torch.cat((poses[:, None], poses[:, None] + nudge, poses[:, None] - nudge), 1)
        cones = project_cones(
            model, model.forward(around), rig, pattern, placement="image", hidden_parts=False
        )
        pixels = cones.sample_pixels.flatten(-3, -2)  # (R, 1 + 2D, C, P, 2)
        jacobian = (pixels[:, 1 : 1 + d] - pixels[:, 1 + d :]) / (2 * DIFFERENCE)
        return Linearised(
            poses, pixels[:, 0], jacobian.permute(0, 2, 3, 4, 1).contiguous(), seen.flatten(-2)
        )


def step_backend(name: str, poses: torch.Tensor) -> str:
    """The backend (``numba`` or ``torch``) that ``name`` picks for ``poses``: "auto"
    takes numba on the CPU where it is installed, else torch; a named one must serve."""
    if name not in STEP_BACKENDS:
        raise ValueError(f"step backend {name!r}: expected one of {list(STEP_BACKENDS)}")
    numba_serves = poses.device.type == "cpu" and numba is not None
    if name == "numba" and not numba_serves:
        raise ValueError("step backend 'numba' needs the poses on the CPU and numba installed")
    if name == "auto":
        return "numba" if numba_serves else "torch"
    return name


def descend_linearised(
    linear: Linearised,
    targets: SilhouetteTargets,
    lower: torch.Tensor,
    upper: torch.Tensor,
    steps: int,
    backend: str = "auto",
) -> torch.Tensor:
    """(R, D) the poses ``linear.start`` after ``steps`` Adam steps down the cost of the
    linearised pixels (module docstring) against ``targets`` of one frame, within
    ``lower`` and ``upper`` (D,) after every step."""
    if step_backend(backend, linear.start) == "numba":
        from torchhmc.pipeline.linear_descent_numba import linear_steps

        return linear_steps(linear, targets, lower, upper, steps, LEARNING_RATE)
    with torch.inference_mode(False), torch.enable_grad():
        # tensors made in inference mode cannot be saved for backward: normal copies
        start, pixels, jacobian, seen = (t.clone() for t in vars(linear).values())
        targets = targets.for_autograd()
        x = start.clone().requires_grad_(True)
        adam = Adam(x)
        for _ in range(steps):
            moved = pixels + torch.einsum("rcpkd,rd->rcpk", jacobian, x - start)
            total = pixel_cost(moved[:, None], seen[:, None], targets).sum()
            (gradient,) = torch.autograd.grad(total, x)
            with torch.no_grad():
                adam.step(x, gradient)
                x.copy_(torch.minimum(torch.maximum(x, lower), upper))
        return x.detach()
