"""The ``smooth=fit`` pass: the filtered estimate fitted to the silhouettes by gradient.

After the forward run, the frames are read and observed again in chunks, and every
run's filtered pose of every frame is moved by ``steps`` Adam steps down the smooth
silhouette cost (torchhmc.cues.silhouette_distance: pixels) plus, with a temporal
weight, ``weight * mean_d ((x_{t+1} - 2 x_t + x_{t-1})_d / s_d)^2``, the second
difference of the poses over the filter's per-frame walk std ``s`` (DOFs it moves),
which keeps the fitted trajectory from jittering where the silhouettes say little.
The joint limits hold after every step. Why: the clouds of the forward run hold no
better poses than their mean (docs/benchmarks.md, "Offline smoothing"), while the
silhouettes, measured smoothly, still point the way; a gradient reaches poses no
particle visited.

The fit move inside the loop (torchhmc.pipeline.fit_move) takes the same steps on a
linearised projection (torchhmc.pipeline.linear_descent), with :class:`Adam`; this
exact descent is its tests' oracle.

Cost: no likelihood call; per step one forward and backward pass of the cost over a
chunk of frames and every run (the torch path: any device). Memory: a chunk holds
its frames' distance maps (C H W float32 each) and the (R, B, C, M, P) distances of
the unexplained term.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from torchhmc.body.model import BodyModel
from torchhmc.cues.likelihood import Likelihood
from torchhmc.cues.silhouette_distance import (
    SilhouetteTargets,
    silhouette_distance,
)
from torchhmc.filters.base import ParticleFilter
from torchhmc.filters.smoothing import Smoothing, filter_transition
from torchhmc.observe.observation import Observer
from torchhmc.sequence.loader import SequenceFolder

#: Frames fitted at once (their distance maps and distances in memory together).
CHUNK = 25
#: Adam's step size, radians and metres alike.
LEARNING_RATE = 0.01


@dataclass(frozen=True)
class FitParts:
    """The tracker's parts the fit reads: the body ``model``, the ``likelihood`` (its
    rig and sample pattern), the ``particle_filter`` (its walk scales the temporal
    term), the ``observer`` that observes the frames again, and the ``start`` frame."""

    model: BodyModel
    likelihood: Likelihood
    particle_filter: ParticleFilter
    observer: Observer
    start: int = 0


@dataclass(frozen=True)
class FittedPoses:
    """poses: (R, T, D) the fitted estimate, radians and metres; cost_before, cost_after:
    (R, T) the silhouette cost (pixels) of the filtered and the fitted poses; seconds:
    wall time of the pass (reading and observing the frames again included)."""

    poses: np.ndarray
    cost_before: np.ndarray
    cost_after: np.ndarray
    seconds: float


def fit_estimate(
    sequence: SequenceFolder,
    poses: np.ndarray,
    smoothing: Smoothing,
    parts: FitParts,
    on_frames: Callable[[int, int], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> FittedPoses | None:
    """Fit ``poses`` (R, T, D), the filtered estimate of frames [parts.start,
    parts.start + T), to those frames' silhouettes (module docstring); ``smoothing``
    gives the steps and the temporal weight. ``on_frames(done, total)`` after every
    chunk; ``should_stop`` asked after every chunk: True drops the fit (None is
    returned)."""
    began = time.perf_counter()
    model = parts.model
    template = model.lower  # (D,): the dtype and device of the poses
    walk = filter_transition(parts.particle_filter).std.to(template)
    moving = (walk > 0) & (model.upper > model.lower)
    scale = torch.where(moving, walk, torch.ones_like(walk))
    estimate = torch.as_tensor(poses, dtype=template.dtype, device=template.device)
    runs, frames = estimate.shape[:2]
    fitted = estimate.clone()
    before = torch.zeros(runs, frames, dtype=torch.float64)
    after = torch.zeros(runs, frames, dtype=torch.float64)
    masks = parts.observer.reads_masks
    first = parts.start
    chunk: list[np.ndarray] = []
    begin = 0
    for frame in sequence.frames(first, first + frames, masks=masks):
        chunk.append(parts.observer.observe(frame).silhouette.cpu().numpy())
        if len(chunk) == CHUNK or frame.index == first + frames - 1:
            targets = SilhouetteTargets.from_silhouettes(np.stack(chunk))
            targets = targets.to(template.device)
            span = slice(begin, begin + len(chunk))
            # the two fitted frames before the chunk hold its first second difference
            context = fitted[:, max(0, begin - 2) : begin]
            descent = descend(
                parts.model,
                parts.likelihood,
                estimate[:, span],
                targets,
                smoothing.steps,
                Temporal(smoothing.temporal, context, scale, moving),
            )
            fitted[:, span] = descent.poses
            before[:, span], after[:, span] = descent.cost_before, descent.cost_after
            begin += len(chunk)
            chunk = []
            if on_frames is not None:
                on_frames(begin, frames)
            if should_stop is not None and should_stop():
                return None
    return FittedPoses(
        fitted.cpu().numpy(), before.numpy(), after.numpy(), time.perf_counter() - began
    )


@dataclass(frozen=True)
class Temporal:
    """The fit's temporal term: ``weight`` times the mean over the ``moving`` DOFs (D,)
    bool of the squared second difference of the poses over ``scale`` (D,) (the
    filter's walk std); ``context`` (R, <= 2, D) the fitted frames just before the
    poses fitted."""

    weight: float
    context: torch.Tensor
    scale: torch.Tensor
    moving: torch.Tensor


@dataclass(frozen=True)
class Descent:
    """poses (R, B, D) after the steps; cost_before, cost_after (R, B) float64 CPU, the
    silhouette cost (pixels) of the start and of the poses (None where not measured)."""

    poses: torch.Tensor
    cost_before: torch.Tensor | None
    cost_after: torch.Tensor | None


class Adam:
    """Adam (Kingma and Ba 2015) of one tensor, the update of torch.optim.Adam on CPU (its
    single-tensor path, bit for bit: tests/pipeline/test_fit_pass.py) with its default
    betas and eps and :data:`LEARNING_RATE`. Why not torch.optim.Adam itself: making
    one imports torch._dynamo (1.7 s of start-up, once), and its step is a few times
    the arithmetic's own time for the fit move's 22 numbers a run."""

    BETAS = (0.9, 0.999)
    EPS = 1e-8

    def __init__(self, like: torch.Tensor, lr: float = LEARNING_RATE) -> None:
        self.lr = lr
        self.steps = 0
        with torch.no_grad():
            self.mean = torch.zeros_like(like)  # the gradient's running mean
            self.square = torch.zeros_like(like)  # and its square's

    def step(self, x: torch.Tensor, gradient: torch.Tensor) -> None:
        """One update of ``x`` in place by ``gradient`` (x's shape; no gradient kept)."""
        beta1, beta2 = self.BETAS
        self.steps += 1
        self.mean.lerp_(gradient, 1 - beta1)
        self.square.mul_(beta2).addcmul_(gradient, gradient, value=1 - beta2)
        step_size = self.lr / (1 - beta1**self.steps)
        root = (1 - beta2**self.steps) ** 0.5
        x.addcdiv_(self.mean, (self.square.sqrt() / root).add_(self.EPS), value=-step_size)


def descend(
    model: BodyModel,
    likelihood: Likelihood,
    start: torch.Tensor,
    targets: SilhouetteTargets,
    steps: int,
    temporal: Temporal | None = None,
    measure: bool = True,
) -> Descent:
    """Poses ``start`` (R, B, D) of B frames moved by ``steps`` Adam steps of
    :data:`LEARNING_RATE` down their frames' silhouette cost against ``targets`` (the
    rig and sample pattern: ``likelihood``'s), plus ``temporal`` where given with a
    weight > 0; the joint limits hold after every step. ``measure``: the cost before and
    after, one more forward pass each. Gradients on, whatever the caller's mode."""
    lower, upper = model.lower, model.upper
    rig, pattern = likelihood.rig, likelihood.pattern

    def cost(x: torch.Tensor) -> torch.Tensor:
        return silhouette_distance(model, rig, x, targets, pattern)

    with torch.inference_mode(False), torch.enable_grad():
        # tensors made in inference mode cannot be saved for backward: normal copies
        start = start.clone()
        targets = targets.for_autograd()
        cost_before = None
        if measure:
            with torch.no_grad():
                cost_before = cost(start).double().cpu()
        x = start.clone().requires_grad_(True)
        adam = Adam(x)
        for _ in range(steps):
            # a sum over frames and runs: each frame's step is the one it would take alone
            total = cost(x).sum()
            if temporal is not None and temporal.weight > 0:
                path = torch.cat((temporal.context, x), dim=1)
                if path.shape[1] >= 3:
                    second = (path[:, 2:] - 2 * path[:, 1:-1] + path[:, :-2]) / temporal.scale
                    moved = second[..., temporal.moving].pow(2).mean(-1).sum()
                    total = total + temporal.weight * moved
            (gradient,) = torch.autograd.grad(total, x)
            with torch.no_grad():
                adam.step(x, gradient)
                x.copy_(torch.minimum(torch.maximum(x, lower), upper))
        fitted = x.detach()
        cost_after = None
        if measure:
            with torch.no_grad():
                cost_after = cost(fitted).double().cpu()
    return Descent(fitted, cost_before, cost_after)
