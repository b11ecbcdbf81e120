"""init=auto: the visual hull against known scenes, the body's scale, the first pose
found in a rendered walk, the default where there is no truth, and bad input."""

from __future__ import annotations

import dataclasses
import logging
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from scenes import rendered_scene

from torchhmc.body.model import BodyModel
from torchhmc.camera.calibration import load_rig
from torchhmc.cues.likelihood import CueSettings, Likelihood
from torchhmc.errors import InputError
from torchhmc.initial_pose.auto_search import (
    SearchKnobs,
    anneal,
    auto_initial_pose,
    face_votes,
    standing_height,
)
from torchhmc.initial_pose.choice import resolve_init
from torchhmc.observe.hull import locate_person, rig_centre
from torchhmc.observe.observation import Observer, observer_for_sequence
from torchhmc.pipeline.settings import TrackerSettings
from torchhmc.sequence.loader import open_sequence

#: A small search for the fast suite (the default's 3000 x 12 takes tens of seconds here).
# Small enough for make test; 10 layers rather than 8: with 8 the search's outcome
# hangs on float rounding (the lane kernel's counts, equal to the torch backend's
# within the parity test, gave 0.21 m for 2 of 5 seeds; 10 layers: 0.08-0.16 m).
SMALL = SearchKnobs(
    particles=800,
    layers=10,
    twin_particles=500,
    twin_layers=5,
    follow_particles=100,
    follow_layers=2,
)


def _cylinder_silhouettes(centre: tuple[float, float], radius: float, top: float):
    """Silhouettes (C, H, W) of a solid upright cylinder on the floor in the default rig:
    dense points of its volume projected, each pixel they hit set, small gaps closed."""
    rig = load_rig("trinocular")
    rng = np.random.default_rng(0)
    n = 150_000
    r = radius * np.sqrt(rng.random(n))
    a = rng.random(n) * 2 * np.pi
    points = np.stack(
        [centre[0] + r * np.cos(a), centre[1] + r * np.sin(a), rng.random(n) * top], axis=-1
    )
    pixels, _ = rig.project(torch.tensor(points, dtype=torch.float32))
    w, h = rig.image_sizes[0]
    masks = np.zeros((rig.num_cameras, h, w), np.uint8)
    for c in range(rig.num_cameras):
        xy = np.rint(pixels[c].numpy()).astype(int)
        keep = (xy[:, 0] >= 0) & (xy[:, 0] < w) & (xy[:, 1] >= 0) & (xy[:, 1] < h)
        masks[c, xy[keep, 1], xy[keep, 0]] = 1
        masks[c] = cv2.morphologyEx(masks[c], cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
    return torch.from_numpy(masks.astype(bool)), rig


def test_hull_of_a_cylinder_gives_its_centre_floor_and_top() -> None:
    silhouettes, rig = _cylinder_silhouettes((0.6, -0.4), 0.2, 1.5)
    hull = locate_person(silhouettes, torch.ones(3, dtype=torch.bool), rig)
    assert hull is not None
    # Three views of a cylinder carve a body a little larger than it: the centre
    # stays, the floor and the top are met within a voxel or two.
    assert hull.centre[0] == pytest.approx(0.6, abs=0.02)
    assert hull.centre[1] == pytest.approx(-0.4, abs=0.02)
    assert hull.bottom_z == pytest.approx(0.0, abs=0.03)
    assert hull.top_z == pytest.approx(1.5, abs=0.05)
    assert hull.crown_z == pytest.approx(1.5, abs=0.05)
    # The cylinder's volume, 0.188 m^3, and not much more.
    assert 0.18 < hull.volume_m3 < 0.30
    # One camera's silhouette moved elsewhere: the cones meet nowhere near, so no person.
    moved = silhouettes.clone()
    moved[1] = torch.roll(moved[1], 250, dims=1)
    far = locate_person(moved, torch.ones(3, dtype=torch.bool), rig)
    assert far is None or math.dist(far.centre[:2], (0.6, -0.4)) > 0.3


def test_rig_centre_is_where_the_axes_meet() -> None:
    rig = load_rig("trinocular")
    centre = rig_centre(rig)
    # Every optical axis passes within 0.5 m of it (the default rig aims at the middle).
    for c, axis in zip(rig.centres.double(), rig.optical_axes.double(), strict=True):
        offset = centre - c
        assert float(torch.linalg.norm(offset - (offset @ axis) * axis)) < 0.5


def test_hull_of_the_rendered_scene_finds_the_person(scene) -> None:
    obs = scene.observations[scene.frame]
    hull = locate_person(obs.silhouette, obs.present, scene.likelihood.rig)
    assert hull is not None
    spec = scene.model.spec
    points = scene.model.forward(scene.pose[None]).points[0]
    pelvis = points[spec.point_names.index("pelvis")]
    head_top = points[spec.point_names.index("head_top")]
    assert math.dist(hull.centre[:2], pelvis[:2].tolist()) < 0.06
    assert hull.bottom_z == pytest.approx(0.0, abs=0.06)
    assert hull.crown_z == pytest.approx(float(head_top[2]), abs=0.08)


def test_scaled_body_is_a_similar_body() -> None:
    base = BodyModel.load("cones22")
    bigger = BodyModel.from_spec(base.spec.scaled(1.1))
    torch.testing.assert_close(
        bigger.forward(bigger.neutral[None]).points, 1.1 * base.forward(base.neutral[None]).points
    )
    torch.testing.assert_close(bigger.radius_start, 1.1 * base.radius_start)
    assert standing_height(bigger.spec) == pytest.approx(1.1 * standing_height(base.spec))
    with pytest.raises(InputError, match="scale"):
        base.spec.scaled(0.0)


@pytest.fixture(scope="module")
def walk(tmp_path_factory: pytest.TempPathFactory):
    return rendered_scene(tmp_path_factory.mktemp("auto"), "walking", 2.0, 0.2)


def test_auto_init_finds_a_rendered_walker(walk, monkeypatch: pytest.MonkeyPatch) -> None:
    from contextlib import contextmanager

    from torchhmc.initial_pose import auto_search

    shown: dict[str, int] = {}

    @contextmanager
    def counted(what: str, total: int, unit: str = "step", show: bool = True):
        shown.update(total=total, done=0)

        def count(n: int) -> None:
            shown["done"] += n

        yield count

    monkeypatch.setattr(auto_search, "counted", counted)
    seq = open_sequence(walk.path)
    spec = BodyModel.load("cones22").spec
    found = auto_initial_pose(spec, seq, observer_for_sequence({}, seq), CueSettings(), knobs=SMALL)
    # the progress bar's total is the search's cost, the documented 14 200, and is reached
    assert shown["done"] == shown["total"] == 14_200
    truth = walk.model.forward(walk.poses[0][None]).points[0]
    model = BodyModel.from_spec(found.subject)
    points = model.forward(found.pose[None]).points[0]
    names = spec.point_names
    pelvis = names.index("pelvis")
    assert math.dist(points[pelvis, :2].tolist(), truth[pelvis, :2].tolist()) < 0.1
    # The walker's body (its fit to the truth) against the scale found from the hull.
    assert found.scale == pytest.approx(
        standing_height(walk.model.spec) / standing_height(spec), abs=0.06
    )
    joints = model.evaluation_index
    error = (points[joints] - truth[joints]).norm(dim=-1).mean()
    assert float(error) < 0.2


def test_the_search_runs_on_the_device(walk, device: torch.device) -> None:
    """init=auto's tensor path on ``device``: the likelihood, the anneal (tempering,
    resampling and random-walk moves, its noise drawn by a CPU generator) and the
    face votes. The search keeps the best pose it scored, so it ends no worse than
    the best of its start, and near the truth it started around."""
    model = BodyModel.from_spec(walk.model.spec, device=device)
    likelihood = Likelihood(model, walk.rig, CueSettings())
    obs = walk.observations[0]
    prepared = likelihood.prepare(obs)
    truth = walk.poses[0]
    gen = torch.Generator().manual_seed(0)
    start = truth + 0.05 * torch.randn(200, len(truth), generator=gen)
    start = torch.maximum(torch.minimum(start, model.upper.cpu()), model.lower.cpu())
    spread = torch.full_like(truth, 0.05)
    pose, log_l = anneal(likelihood, prepared, start, spread, 3, 0.8, gen)
    assert pose.device.type == device.type and pose.shape == truth.shape
    with torch.inference_mode():
        first = float(likelihood(start.to(device), prepared).max())
    assert math.isfinite(log_l) and log_l >= first
    assert float((pose.cpu() - truth).abs().max()) < 0.3
    assert isinstance(face_votes(model, pose, obs, likelihood.rig), float)


def test_init_auto_is_the_default_without_truth(walk, caplog: pytest.LogCaptureFixture) -> None:
    assert TrackerSettings().init is None
    seq = open_sequence(walk.path)
    with caplog.at_level(logging.INFO, logger="torchhmc"):
        assert resolve_init(None, seq) == "ground_truth"
        assert resolve_init("file", seq) == "file"
    assert not caplog.records
    bare = dataclasses.replace(seq, ground_truth=None)
    with caplog.at_level(logging.INFO, logger="torchhmc"):
        assert resolve_init(None, bare) == "auto"
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 1 and "so init=auto" in lines[0]


class _BlindCamera(Observer):
    """An observer whose camera 1 sees nothing."""

    def __init__(self, inner: Observer) -> None:
        self.inner = inner
        self.rig = inner.rig  # the cameras its observations are made in

    def observe(self, frame):
        obs = self.inner.observe(frame)
        silhouette = obs.silhouette.clone()
        silhouette[1] = False
        return dataclasses.replace(obs, silhouette=silhouette)


def test_no_silhouette_in_a_camera_is_a_one_line_error(walk) -> None:
    seq = open_sequence(walk.path)
    blind = _BlindCamera(observer_for_sequence({}, seq))
    spec = BodyModel.load("cones22").spec
    with pytest.raises(InputError) as error:
        auto_initial_pose(spec, seq, blind, CueSettings(), knobs=SMALL)
    message = str(error.value)
    assert "\n" not in message
    assert message.startswith(f"{seq.path}: init: auto: no silhouette in camera 'cam1'")
    assert "plates" not in message  # this sequence has them


def test_without_plates_no_silhouette_names_plates(walk, tmp_path) -> None:
    """The same sequence without its background/ folder: the message names plates (and a
    person segmenter) as the fix for a person who does not move."""
    bare = tmp_path / "bare"
    bare.mkdir()
    for item in walk.path.iterdir():
        if item.name != "background":
            (bare / item.name).symlink_to(item.resolve())
    seq = open_sequence(bare)
    assert not seq.has_background
    blind = _BlindCamera(observer_for_sequence({"learn_frames": 3, "learn_refine": False}, seq))
    with pytest.raises(InputError) as error:
        auto_initial_pose(BodyModel.load("cones22").spec, seq, blind, CueSettings(), knobs=SMALL)
    message = str(error.value)
    assert "\n" not in message and ": init: auto: no silhouette in camera" in message
    assert "a person who does not move is absorbed into a background learned" in message
    assert "background/CAM.png" in message and "person segmenter" in message
    assert "observe.segmentation=person" in message
    # silhouettes from the person segmenter: the message says it found no one, no background
    blind.segmentation = "person"
    with pytest.raises(InputError) as error:
        auto_initial_pose(BodyModel.load("cones22").spec, seq, blind, CueSettings(), knobs=SMALL)
    message = str(error.value)
    assert "the person segmenter (observe.segmentation=person) found no one" in message
    assert "absorbed" not in message and "\n" not in message


def test_the_face_votes_over_the_frames_face_frames_asks_for(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Two headings of a person who stays in place (no walk): the first frame's skin blobs
    favour the wrong one (+3 against -3), the four later frames the right one (+2 against
    -2 each). Voting on the first frame alone picks the wrong heading; on all five frames
    (each heading's pose followed to them) the right one; and the followed pose, not the
    first one, is what a later frame's vote sees."""
    from types import SimpleNamespace

    from torchhmc.initial_pose import auto_search

    spec = BodyModel.load("cones22").spec
    h = spec.root_heading_dof
    right, wrong = torch.zeros(len(spec.dof_names)), torch.zeros(len(spec.dof_names))
    wrong[h] = math.pi
    seen: list[tuple[float, int]] = []

    def votes(model, pose: torch.Tensor, obs: int, rig) -> float:
        seen.append((float(pose[h]), obs))
        facing_right = abs(float(pose[h])) < 1.0
        if obs == 0:
            return -3.0 if facing_right else 3.0
        return 2.0 if facing_right else -2.0

    def follow(start: torch.Tensor, frame: int, layers: int, widen: float):
        return start[0] + 0.01 * frame, 0.0  # the followed pose moves a little each frame

    monkeypatch.setattr(auto_search, "face_votes", votes)
    likelihood = SimpleNamespace(model=None, rig=None)
    candidates = [(right, 0.0), (wrong, 0.0)]

    def choose(face_frames: int) -> int:
        knobs = dataclasses.replace(SMALL, face_frames=face_frames)
        return auto_search._choose_heading(
            candidates, likelihood, [None] * 5, [0, 1, 2, 3, 4], spec, knobs, follow, [(0, 0)]
        )

    assert choose(1) == 1
    assert choose(5) == 0
    assert choose(9) == 0  # more than the first second holds: all five
    # the later frames' votes read each heading's pose as followed to that frame
    assert (pytest.approx(0.06), 3) in seen and (pytest.approx(math.pi + 0.10), 4) in seen
    with pytest.raises(InputError, match=r"auto_init\.face_frames"):
        SearchKnobs(face_frames=0)


@pytest.mark.slow
def test_auto_init_with_the_default_search(walk) -> None:
    """The default knobs: the first pose within 120 mm of the truth, heading within 30 deg."""
    seq = open_sequence(walk.path)
    spec = BodyModel.load("cones22").spec
    found = auto_initial_pose(spec, seq, observer_for_sequence({}, seq), CueSettings())
    model = BodyModel.from_spec(found.subject)
    joints = model.joints(found.pose[None])[0]
    truth = walk.model.joints(walk.poses[0][None])[0]
    assert float((joints - truth).norm(dim=-1).mean()) < 0.12
    h = spec.root_heading_dof
    turn = float(found.pose[h] - walk.poses[0, h])
    assert abs(math.degrees(math.atan2(math.sin(turn), math.cos(turn)))) < 30


def test_hull_of_the_real_bodytrack_frame_stands_where_parsec_puts_the_person(
    bodytrack: Path,
) -> None:
    """PARSEC bodytrack's own pose of this frame (InitialPose.txt: rotation (3), then
    its torso's translation (3), millimetres, in the calibration's world) against
    the hull of the frame's given masks (4 real cameras)."""
    seq = open_sequence(bodytrack)
    obs = observer_for_sequence({}, seq).observe(next(seq.frames()))
    hull = locate_person(obs.silhouette, obs.present, seq.rig)
    assert hull is not None
    numbers = [float(v) for v in (bodytrack / "InitialPose.txt").read_text().split()]
    torso = np.array(numbers[3:6]) / 1000.0
    assert math.dist(hull.centre[:2], torso[:2]) < 0.05
    assert 1.5 < hull.crown_z < 2.0  # a standing adult


def test_an_unsure_front_back_choice_is_said(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    """One warning where the face's votes part the two headings by SURE_FACE_VOTES or
    fewer (a tie included), none where they part them by more or where a walk decides."""
    from types import SimpleNamespace

    from torchhmc.initial_pose import auto_search

    spec = BodyModel.load("cones22").spec
    h = spec.root_heading_dof
    right, wrong = torch.zeros(len(spec.dof_names)), torch.zeros(len(spec.dof_names))
    wrong[h] = math.pi
    margin = {"votes": 0.0}

    def votes(model, pose: torch.Tensor, obs: int, rig) -> float:  # on the first frame only
        return margin["votes"] if abs(float(pose[h])) < 1.0 and obs == 0 else 0.0

    monkeypatch.setattr(auto_search, "face_votes", votes)
    likelihood = SimpleNamespace(model=None, rig=None)

    def follow(start: torch.Tensor, frame: int, layers: int, widen: float):
        return start[0], 0.0

    def unsure(parted_by: float, walked: list[tuple[float, float]]) -> bool:
        margin["votes"] = parted_by
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="torchhmc"):
            auto_search._choose_heading(
                [(right, 0.0), (wrong, 0.0)], likelihood, [None] * 5, [0, 1, 2, 3, 4], spec,
                SMALL, follow, walked,
            )  # fmt: skip
        said = [r for r in caplog.records if "front/back choice is unsure" in r.getMessage()]
        return len(said) == 1

    sure = auto_search.SURE_FACE_VOTES
    still = [(0.0, 0.0)]
    assert unsure(sure, still) and unsure(0, still) and unsure(-sure, still)
    assert not unsure(sure + 1, still) and not unsure(-sure - 1, still)
    assert not unsure(0, [(0.0, 0.0), (0.0, 1.0)])  # a walk of 1 m decides
