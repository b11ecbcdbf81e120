"""The fit as a move inside the filter (``fit_move=S``, issue 22's gradient move).

After a frame's filter step, each run's filtered estimate x (its cloud's weighted mean)
takes S Adam steps down that frame's silhouette cost to x': the projection linearised
at x (torchhmc.pipeline.linear_descent: the sample pixels and their Jacobian found
once, the steps compiled), the points' visibility found at x and kept. The cues' full
log-likelihood then scores x and x' (two poses per run, counted in the frame's
likelihood calls): where l(x') >= l(x), every particle of the run moves by x' - x
(joint limits applied), so that the estimate is x' and the next frame searches around
it; elsewhere the cloud stays as the filter left it. The weights are kept: the move
shifts the cloud, it does not weigh it again. ``fit_move_every=K`` moves after every
K-th frame only (torchhmc.pipeline.tracking.LoopSettings.moves).

Why the cues' check: the silhouette cost alone can pull a limb onto another limb's
pixels, and a mistake kept by the next frame's particles stays (rule G,
docs/benchmarks.md: moved unchecked, a walk at 15 fps lost its legs in two runs of
three); the cues (edges, skin blobs and the silhouette's own counts) reject most such
moves, and the check also catches a step the linear model got wrong, since it scores
the pose itself. Cost per frame, for the R runs together: the distance maps over
windows around the silhouettes (cues/silhouette_distance), one batched projection of
2 D + 1 poses a run, the S compiled steps and the two scored poses; the loop makes the
maps (:func:`move_targets`) while the filter steps. About 1.4 times the loop's time
for one run at budget 1000 (rule X, docs/benchmarks.md; the exact descent of rules
G-V, 4.8 times). No Python loop over runs or particles.
"""

from __future__ import annotations

import dataclasses

import torch

from torchhmc.body.model import BodyModel
from torchhmc.cues.likelihood import Likelihood, PreparedObservation
from torchhmc.cues.silhouette_distance import SilhouetteTargets
from torchhmc.filters.state import FilterState
from torchhmc.pipeline.linear_descent import descend_linearised, linearise

#: Poses the cues score per run and frame for the check (the estimate and its fit).
CHECK_CALLS = 2
#: The distance maps' window around each silhouette (pixels; cues/silhouette_distance):
#: a third of the image's transform, and the same cost wherever the model's points lie
#: within this of the silhouette's box.
WINDOW_MARGIN_PX = 64


def move_targets(silhouettes: torch.Tensor) -> SilhouetteTargets:
    """The move's targets (CPU) of one frame's ``silhouettes`` (C, H, W) bool: the
    distance maps over windows of :data:`WINDOW_MARGIN_PX`. OpenCV's transforms, which
    let other threads run: the loop makes them beside the filter's step
    (torchhmc.pipeline.tracking)."""
    return SilhouetteTargets.from_silhouettes(
        silhouettes.cpu().numpy()[None], margin=WINDOW_MARGIN_PX
    )


def fit_move(
    model: BodyModel,
    likelihood: Likelihood,
    steps: int,
    state: FilterState,
    targets: SilhouetteTargets,
    prepared: PreparedObservation,
) -> tuple[FilterState, torch.Tensor]:
    """The move (module docstring) of ``state`` (R runs of N particles) on one frame's
    ``targets`` (:func:`move_targets`), ``prepared`` its observation for the cues: (the
    moved state, its likelihood calls raised by :data:`CHECK_CALLS`; moved (R,) bool,
    the runs whose cloud moved)."""
    estimate = state.mmse()  # (R, D)
    linear = linearise(model, likelihood.rig, likelihood.pattern, estimate)
    fitted = descend_linearised(
        linear, targets.to(estimate.device), model.lower, model.upper, steps
    ).to(estimate)
    both = torch.stack((estimate, fitted), dim=1)  # (R, 2, D)
    scores = likelihood(both, prepared)  # (R, 2)
    moved = scores[:, 1] >= scores[:, 0]
    shift = torch.where(moved[:, None], fitted - estimate, torch.zeros_like(fitted))
    shifted = state.particles + shift[:, None]
    particles = torch.minimum(torch.maximum(shifted, model.lower), model.upper)
    calls = state.diagnostics.likelihood_calls + CHECK_CALLS
    diagnostics = dataclasses.replace(state.diagnostics, likelihood_calls=calls)
    return dataclasses.replace(state, particles=particles, diagnostics=diagnostics), moved
