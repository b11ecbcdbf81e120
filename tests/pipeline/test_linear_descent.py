"""The fit move's linearised descent: the Jacobian against autograd's, the two step
backends against each other (one parity test), the linear steps against the exact
descent, and the backends' selection rule."""

from __future__ import annotations

import pytest
import torch
from scenes import rendered_scene

from torchhmc.body.geometry import project_cones
from torchhmc.cues.silhouette_distance import (
    SilhouetteTargets,
    pixel_cost,
    silhouette_distance,
)
from torchhmc.pipeline import TrackerSettings, build_tracker
from torchhmc.pipeline.fit_move import WINDOW_MARGIN_PX
from torchhmc.pipeline.fit_pass import LEARNING_RATE, descend
from torchhmc.pipeline.linear_descent import (
    Linearised,
    descend_linearised,
    linearise,
    step_backend,
)
from torchhmc.pipeline.tracker import Tracker
from torchhmc.sequence.loader import SequenceFolder, open_sequence

BACKENDS = ("torch", "numba")
#: The joint gap allowed after 10 steps (a move of about 130 mm here) between the linear
#: model and the exact descent.
EXACT_GAP_MM = 15.0


@pytest.fixture(scope="module")
def frame(
    tmp_path_factory: pytest.TempPathFactory,
) -> tuple[Tracker, SilhouetteTargets, torch.Tensor]:
    """The rendered walk's tracker, its first frame's targets (the move's windows) and
    two poses off the truth's (0.04 on every DOF, within the limits)."""
    scene = rendered_scene(tmp_path_factory.mktemp("linear"), "walking", 1.0, 0.24)
    seq: SequenceFolder = open_sequence(scene.path)
    tracker = build_tracker(TrackerSettings(budget=60, runs=2), seq)
    obs = tracker.observer.observe(next(iter(seq.frames(0, 1))))
    targets = SilhouetteTargets.from_silhouettes(
        obs.silhouette.numpy()[None], margin=WINDOW_MARGIN_PX
    )
    truth = torch.from_numpy(tracker.fits.poses(seq, tracker.model.spec)[0]).float()
    gen = torch.Generator().manual_seed(4)
    model = tracker.model
    poses = truth + 0.04 * torch.randn((2, truth.shape[0]), generator=gen)
    return tracker, targets, torch.minimum(torch.maximum(poses, model.lower), model.upper)


def _linear(tracker: Tracker, poses: torch.Tensor) -> Linearised:
    return linearise(tracker.model, tracker.likelihood.rig, tracker.likelihood.pattern, poses)


def _joint_gap_mm(tracker: Tracker, a: torch.Tensor, b: torch.Tensor) -> float:
    """The largest joint distance (mm) between poses a and b (R, D): where the
    gradient is flat, Adam's sign-like steps wander a DOF that moves no joint much."""
    return float(1e3 * (tracker.model.joints(a) - tracker.model.joints(b)).norm(dim=-1).max())


def test_the_jacobian_is_autograds(frame: tuple[Tracker, SilhouetteTargets, torch.Tensor]) -> None:
    tracker, _, poses = frame
    model, rig, pattern = tracker.model, tracker.likelihood.rig, tracker.likelihood.pattern
    linear = _linear(tracker, poses)

    def pixels(x: torch.Tensor) -> torch.Tensor:
        cones = project_cones(
            model, model.forward(x[None]), rig, pattern, placement="image", hidden_parts=False
        )
        return cones.sample_pixels.flatten(-3, -2)[0]  # (C, P, 2)

    for r in range(2):
        oracle = torch.autograd.functional.jacobian(pixels, poses[r].double().float())
        scale = oracle.abs().max()
        torch.testing.assert_close(linear.jacobian[r], oracle, rtol=0, atol=2e-3 * scale)
        torch.testing.assert_close(linear.pixels[r], pixels(poses[r]))


def test_the_linear_cost_at_the_start_is_the_cost(
    frame: tuple[Tracker, SilhouetteTargets, torch.Tensor],
) -> None:
    tracker, targets, poses = frame
    linear = _linear(tracker, poses)
    model, rig, pattern = tracker.model, tracker.likelihood.rig, tracker.likelihood.pattern
    exact = silhouette_distance(model, rig, poses[:, None], targets, pattern)
    linear_cost = pixel_cost(linear.pixels[:, None], linear.seen[:, None], targets)
    torch.testing.assert_close(linear_cost, exact)


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_linear_steps_follow_the_exact_descent(
    frame: tuple[Tracker, SilhouetteTargets, torch.Tensor], backend: str
) -> None:
    """Each backend's 10 steps lower the silhouette cost as the exact descent does (the
    projection and visibility found at every step: to a few hundredths of a pixel) and
    land within a few millimetres of its poses."""
    tracker, targets, poses = frame
    model, rig, pattern = tracker.model, tracker.likelihood.rig, tracker.likelihood.pattern
    linear = _linear(tracker, poses)
    got = descend_linearised(linear, targets, model.lower, model.upper, 10, backend)
    exact = descend(model, tracker.likelihood, poses[:, None], targets, 10)

    def cost(x: torch.Tensor) -> torch.Tensor:
        return silhouette_distance(model, rig, x[:, None], targets, pattern)[:, 0]

    before, after, oracle = cost(poses), cost(got), cost(exact.poses[:, 0])
    assert (after < before - 0.5).all(), (before, after)
    assert _joint_gap_mm(tracker, poses, exact.poses[:, 0]) > 100  # a real move
    torch.testing.assert_close(after, oracle, rtol=0, atol=0.05)
    assert _joint_gap_mm(tracker, got, exact.poses[:, 0]) < EXACT_GAP_MM, backend
    assert ((got >= model.lower) & (got <= model.upper)).all()


def test_the_backends_take_the_same_steps(
    frame: tuple[Tracker, SilhouetteTargets, torch.Tensor],
) -> None:
    """The one parity test of the steps' backends: Adam's first step is the learning
    rate against the gradient's sign, so one step compares the gradients' signs DOF by
    DOF; ten steps in float64 land on the same poses."""
    tracker, targets, poses = frame
    model = tracker.model
    linear = _linear(tracker, poses)
    moving = model.upper > model.lower

    def descent(steps: int, backend: str) -> torch.Tensor:
        return descend_linearised(linear, targets, model.lower, model.upper, steps, backend)

    steps = {b: descent(1, b) - poses for b in BACKENDS}
    free = moving & (steps["torch"].abs() > 0.9 * LEARNING_RATE)  # not stopped by a limit
    assert free.sum() > 20
    torch.testing.assert_close(steps["numba"][free], steps["torch"][free], rtol=0, atol=1e-5)
    # ten steps in float64 on both (the kernel's own precision): the same poses, where
    # float32's rounding would let Adam's sign-like steps wander a flat DOF apart
    wide = Linearised(*(t.double() if t.is_floating_point() else t for t in vars(linear).values()))
    lower, upper = model.lower.double(), model.upper.double()
    ten = {b: descend_linearised(wide, targets, lower, upper, 10, b) for b in BACKENDS}
    torch.testing.assert_close(ten["numba"], ten["torch"], rtol=0, atol=1e-6)


@pytest.mark.parametrize("backend", BACKENDS)
def test_nothing_seen_nothing_moves(
    frame: tuple[Tracker, SilhouetteTargets, torch.Tensor], backend: str
) -> None:
    tracker, targets, poses = frame
    blank = SilhouetteTargets.from_silhouettes(
        torch.zeros(1, *targets.distance.shape[1:2], 40, 50, dtype=torch.bool).numpy(), margin=8
    )
    model = tracker.model
    got = descend_linearised(_linear(tracker, poses), blank, model.lower, model.upper, 5, backend)
    torch.testing.assert_close(got, poses, rtol=0, atol=0)


def test_the_step_backend_rule() -> None:
    cpu = torch.zeros(2, 3)
    assert step_backend("auto", cpu) == "numba"
    assert step_backend("torch", cpu) == "torch"
    assert step_backend("numba", cpu) == "numba"
    elsewhere = torch.zeros(2, 3, device="meta")
    assert step_backend("auto", elsewhere) == "torch"
    with pytest.raises(ValueError, match="numba"):
        step_backend("numba", elsewhere)
    with pytest.raises(ValueError, match="expected one of"):
        step_backend("fast", cpu)
