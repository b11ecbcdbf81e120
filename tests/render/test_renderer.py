"""The renderer: masks agree with images and joints, depth order, seeds, not the cone model."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest
import torch
from render_poses import joints_of, pose_of

import torchhmc.render.renderer as renderer_module
from torchhmc.body.geometry import project_cones, stratified_pattern
from torchhmc.body.model import BodyModel
from torchhmc.camera.calibration import load_rig
from torchhmc.camera.rig import Rig, look_at_rotation, make_rig
from torchhmc.render.person import JOINT_INDEX, JOINTS, PersonShape, make_person, skin_like
from torchhmc.render.presets import RenderKnobs, load_preset
from torchhmc.render.renderer import RenderedFrame, render_frame, render_sequence
from torchhmc.render.scene import Scene, make_scene
from torchhmc.viz.draw import draw_cones


@pytest.fixture(scope="module")
def quiet_scene(rig: Rig, quiet: RenderKnobs) -> Scene:
    return make_scene(rig, quiet, seed=0)


@pytest.fixture(scope="module")
def person(quiet: RenderKnobs) -> PersonShape:
    return make_person(0, quiet)


@pytest.fixture(scope="module")
def frame(standing: np.ndarray, person: PersonShape, rig: Rig, quiet_scene: Scene) -> RenderedFrame:
    return render_frame(standing, person, rig, quiet_scene, 0, np.random.default_rng(0))


def _pixels(rig: Rig, joints: np.ndarray) -> np.ndarray:
    """(C, 18, 2) rounded integer pixels of the joints through rig.project (with distortion)."""
    pixels, depth = rig.project(torch.tensor(joints, dtype=torch.float32))
    assert bool((depth > 0).all())
    return np.round(pixels.numpy()).astype(int)


def test_outputs_have_the_documented_shapes(frame: RenderedFrame, rig: Rig) -> None:
    w, h = rig.image_sizes[0]
    c = rig.num_cameras
    assert frame.images.shape == (c, h, w, 3) and frame.images.dtype == np.uint8
    assert frame.foreground.shape == frame.skin.shape == (c, h, w)
    assert frame.foreground.dtype == frame.skin.dtype == bool
    assert frame.labels.dtype == np.uint8
    np.testing.assert_array_equal(frame.foreground, frame.labels > 0)


def test_masks_agree_with_the_images(frame: RenderedFrame, quiet_scene: Scene) -> None:
    plates = quiet_scene.plates
    kernel = np.ones((3, 3), np.uint8)
    for c in range(len(plates)):
        mask = frame.foreground[c].astype(np.uint8)
        assert mask.sum() > 2000  # the person is in view
        # Bilinear resampling blends one pixel across the mask's edge; beyond it, exact.
        outside = cv2.dilate(mask, kernel) == 0
        inside = cv2.erode(mask, kernel) == 1
        np.testing.assert_array_equal(frame.images[c][outside], plates[c][outside])
        differs = (frame.images[c] != plates[c]).any(axis=-1)
        assert differs[inside].mean() > 0.99


def test_projected_joints_fall_on_the_person(
    model: BodyModel, person: PersonShape, rig: Rig, quiet_scene: Scene
) -> None:
    poses = [
        pose_of(model, l_shoulder_abd=75.0, r_shoulder_abd=75.0),
        pose_of(model),
        pose_of(model, root_rz=40.0, l_shoulder_flex=90.0, r_elbow_flex=100.0, l_knee_flex=50.0),
    ]
    for pose in poses:
        joints = joints_of(model, pose)
        out = render_frame(joints, person, rig, quiet_scene, 0, np.random.default_rng(0))
        for c, points in enumerate(_pixels(rig, joints)):
            hit = out.foreground[c][points[:, 1], points[:, 0]]
            assert hit.all(), (rig.names[c], [JOINTS[i] for i in np.flatnonzero(~hit)])


def test_skin_mask_is_inside_foreground_and_covers_head_and_hands(
    frame: RenderedFrame, standing: np.ndarray, rig: Rig
) -> None:
    assert not (frame.skin & ~frame.foreground).any()
    pixels = _pixels(rig, standing)

    def skin_near(c: int, joint: str) -> bool:
        x, y = pixels[c, JOINT_INDEX[joint]]
        return bool(frame.skin[c, y - 1 : y + 2, x - 1 : x + 2].any())

    for c in range(rig.num_cameras):
        assert skin_near(c, "l_hand") and skin_near(c, "r_hand"), rig.names[c]
    # cam2 faces the person's front: the face; cam0 and cam1 see the hair at the head's centre.
    assert skin_near(2, "head")
    assert not skin_near(0, "head")


def test_a_skin_detector_finds_the_skin_mask(frame: RenderedFrame) -> None:
    detected = skin_like(frame.images)
    assert detected[frame.skin].mean() > 0.95
    clothes = frame.foreground & ~frame.skin
    assert detected[clothes].mean() < 0.01


def test_distractors_are_skin_like_and_the_rest_of_the_scene_is_not(
    rig: Rig, quiet: RenderKnobs
) -> None:
    bare = make_scene(rig, dataclasses.replace(quiet, distractors=0), seed=3)
    assert not skin_like(bare.plates).any()
    busy = make_scene(rig, dataclasses.replace(quiet, distractors=6), seed=3)
    assert len(busy.distractors) == 6
    assert skin_like(busy.plates).sum() > 1000


def _front_and_back_rig() -> Rig:
    """Two undistorted 640x480 cameras 4 m in front of (+y) and behind the origin, chest high."""
    positions = torch.tensor([[0.0, 4.0, 1.3], [0.0, -4.0, 1.3]], dtype=torch.float64)
    target = torch.tensor([0.0, 0.0, 1.1], dtype=torch.float64)
    R = torch.stack([look_at_rotation(p, target) for p in positions])
    t = -(R @ positions.unsqueeze(-1)).squeeze(-1)
    K = torch.tensor([[500.0, 0.0, 319.5], [0.0, 500.0, 239.5], [0.0, 0.0, 1.0]]).repeat(2, 1, 1)
    return make_rig(["front", "back"], K, torch.zeros(2, 5), R, t, [(640, 480)] * 2)


def test_an_arm_in_front_of_the_chest_hides_it(
    standing: np.ndarray, person: PersonShape, quiet: RenderKnobs
) -> None:
    rig = _front_and_back_rig()
    scene = make_scene(rig, quiet, seed=0)
    # Left forearm held horizontally across the chest, 18 cm in front of it (+y is forward).
    joints = standing.copy()
    j = JOINT_INDEX
    joints[j["l_elbow"]] = joints[j["l_shoulder"]] + np.array([0.0, 0.18, -0.2])
    joints[j["l_wrist"]] = joints[j["l_elbow"]] + np.array([0.3, 0.0, 0.0])
    joints[j["l_hand"]] = joints[j["l_wrist"]] + np.array([0.09, 0.0, 0.0])
    green, blue = (40, 200, 40), (200, 60, 60)
    colour = {"l_forearm": green, "chest": blue, "belly": blue}
    parts = tuple(dataclasses.replace(p, colour=colour.get(p.name, p.colour)) for p in person.parts)
    marked = dataclasses.replace(person, parts=parts)
    out = render_frame(joints, marked, rig, scene, 0, np.random.default_rng(0))
    # The forearm's point in front of the sternum.
    middle = joints[j["l_elbow"]] + (0.0 - joints[j["l_elbow"], 0]) / 0.3 * (
        joints[j["l_wrist"]] - joints[j["l_elbow"]]
    )
    pixels, _ = rig.project(torch.tensor(middle[None], dtype=torch.float32))
    forearm = 1 + marked.part_index("l_forearm")
    torso = {1 + marked.part_index("chest"), 1 + marked.part_index("belly")}
    for c, seen, arm_colour in ((0, {forearm}, True), (1, torso, False)):
        x, y = np.round(pixels[c, 0].numpy()).astype(int)
        label = int(out.labels[c, y, x])
        b, g, _ = out.images[c, y, x].astype(int)
        assert label in seen, (rig.names[c], marked.part_names[label - 1])
        assert (g > b + 40) == arm_colour and (b > g + 40) != arm_colour, (rig.names[c], b, g)
    # The whole forearm is hidden from behind, where the torso covers it.
    assert (out.labels[1] == forearm).sum() < 0.2 * (out.labels[0] == forearm).sum()


def test_same_seeds_same_frames_other_seeds_differ(
    standing: np.ndarray, rig: Rig, quiet_scene: Scene
) -> None:
    hard = load_preset("hard")
    scene = make_scene(rig, hard, seed=1)
    person = make_person(2, hard)
    a = render_frame(standing, person, rig, scene, 5, np.random.default_rng(9))
    b = render_frame(standing, person, rig, make_scene(rig, hard, 1), 5, np.random.default_rng(9))
    np.testing.assert_array_equal(a.images, b.images)
    np.testing.assert_array_equal(a.labels, b.labels)
    noise = render_frame(standing, person, rig, scene, 5, np.random.default_rng(10))
    assert (noise.images != a.images).mean() > 0.3  # fresh sensor noise
    np.testing.assert_array_equal(noise.labels, a.labels)
    other = render_frame(standing, make_person(3, hard), rig, scene, 5, np.random.default_rng(9))
    assert (other.labels != a.labels).any()
    assert not np.array_equal(make_scene(rig, hard, 2).plates, scene.plates)


def test_the_person_is_not_the_cone_model(
    model: BodyModel, standing: np.ndarray, frame: RenderedFrame, rig: Rig, person: PersonShape
) -> None:
    pose = pose_of(model, l_shoulder_abd=75.0, r_shoulder_abd=75.0)
    cones = project_cones(model, model.forward(pose), rig, stratified_pattern(2, 2))
    w, h = rig.image_sizes[0]
    for c in range(rig.num_cameras):
        silhouette = draw_cones(np.zeros((h, w, 3), np.uint8), cones, c).any(axis=-1)
        ours = frame.foreground[c]
        iou = (silhouette & ours).sum() / (silhouette | ours).sum()
        assert 0.3 < iou < 0.95, (rig.names[c], iou)
    # And the shapes differ where they overlap: elliptical, not circular, cross-sections.
    _, _, semi = renderer_module.place_parts(person, standing)
    thigh = semi[person.part_index("l_thigh")]
    assert abs(thigh[1] - thigh[2]) > 1e-3
    cone_radius = float(model.radius_start[model.spec.segment_names.index("l_thigh")])
    assert not np.isclose(thigh[1], cone_radius, atol=2e-3)


def test_shadow_darkens_the_floor_around_the_feet(
    standing: np.ndarray, person: PersonShape, rig: Rig, quiet: RenderKnobs
) -> None:
    shaded = dataclasses.replace(quiet, shadow_strength=0.5)
    scene = make_scene(rig, shaded, seed=0)
    out = render_frame(standing, person, rig, scene, 0, np.random.default_rng(0))
    feet = 0.5 * (standing[JOINT_INDEX["l_ankle"]] + standing[JOINT_INDEX["r_ankle"]])
    for c, (x, y) in enumerate(_pixels(rig, feet[None] * np.array([1.0, 1.0, 0.0]))[:, 0]):
        window = (slice(y - 8, y + 8), slice(x - 20, x + 20))
        free = ~out.foreground[c][window]
        image = out.images[c][window].astype(int).sum(-1)
        plate = scene.plates[c][window].astype(int).sum(-1)
        assert (image[free] < plate[free]).mean() > 0.6
        assert image[free].mean() < 0.8 * plate[free].mean()


def test_illumination_drifts_slowly_in_hard_only(rig: Rig, quiet_scene: Scene) -> None:
    hard = make_scene(rig, load_preset("hard"), seed=0)
    fps = hard.knobs.fps
    gains = np.array([hard.gain(0, f) for f in range(int(20 * fps))])
    amplitude = hard.knobs.drift_amplitude
    assert np.abs(gains - 1).max() <= amplitude + 1e-9
    assert gains.max() - gains.min() > amplitude
    assert np.abs(np.diff(gains)).max() < 0.01  # slow: under 1 % a frame
    assert hard.gain(0, 40) != hard.gain(1, 40)  # each camera its own phase
    assert all(quiet_scene.gain(0, f) == 1.0 for f in range(0, 500, 50))
    rng = np.random.default_rng(0)
    bright = [hard.background(f, rng)[0].mean() for f in range(0, 200, 20)]
    assert max(bright) - min(bright) > 5.0


def test_noise_has_the_preset_sigma(rig: Rig, quiet: RenderKnobs) -> None:
    scene = make_scene(rig, dataclasses.replace(quiet, noise_sigma=3.0), seed=0)
    images = scene.background(0, np.random.default_rng(0)).astype(float)
    residual = images - scene.plates
    unclipped = (scene.plates > 20) & (scene.plates < 235)
    assert abs(residual[unclipped].std() - 3.0) < 0.15
    assert abs(residual[unclipped].mean()) < 0.1


def test_distortion_maps_match_rig_project(rig: Rig, quiet_scene: Scene) -> None:
    # World points over the image: the canvas pixel the nearest map reads at a point's
    # distorted pixel (rig.project) is its undistorted canvas projection, within a pixel.
    gen = np.random.default_rng(0)
    points = np.column_stack(
        [gen.uniform(-3, 3, 400), gen.uniform(-3, 3, 400), gen.uniform(0, 2.5, 400)]
    )
    pixels, depth = rig.project(torch.tensor(points, dtype=torch.float64).float())
    w, h = rig.image_sizes[0]
    for c, cam in enumerate(quiet_scene.cameras):
        px = pixels[c].double().numpy()
        ok = (depth[c].numpy() > 0) & (px[:, 0] > 0) & (px[:, 0] < w - 1)
        ok &= (px[:, 1] > 0) & (px[:, 1] < h - 1)
        assert ok.sum() > 50
        cam_pts = points[ok] @ cam.R.T + cam.t
        canvas = (cam_pts / cam_pts[:, 2:]) @ cam.K.T
        ix, iy = np.round(px[ok]).astype(int).T
        read = cam.map_nearest[iy, ix].astype(float)
        # The map is taken at the rounded pixel: allow half a pixel for that, plus slack.
        assert np.abs(read - canvas[:, :2]).max() < 1.25


def test_only_the_touched_window_is_remapped_and_that_changes_nothing(
    standing: np.ndarray,
    person: PersonShape,
    rig: Rig,
    quiet_scene: Scene,
    frame: RenderedFrame,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(renderer_module, "_image_box", lambda cam, box, size: (0, 0, *size))
    full = render_frame(standing, person, rig, quiet_scene, 0, np.random.default_rng(0))
    np.testing.assert_array_equal(full.images, frame.images)
    np.testing.assert_array_equal(full.labels, frame.labels)


def test_render_sequence_yields_the_frames(
    standing: np.ndarray, person: PersonShape, rig: Rig, quiet_scene: Scene
) -> None:
    motion = np.stack([standing + np.array([0.1 * k, 0.0, 0.0]) for k in range(3)])
    frames = list(render_sequence(motion, person, rig, quiet_scene, seed=0))
    assert len(frames) == 3
    assert frames[0].foreground.sum() > 0
    assert not np.array_equal(frames[0].labels, frames[2].labels)  # the person moved


def test_bad_input_is_refused(
    standing: np.ndarray, person: PersonShape, rig: Rig, quiet_scene: Scene
) -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match=r"expected \(18, 3\)"):
        render_frame(standing[:15], person, rig, quiet_scene, 0, rng)
    broken = standing.copy()
    broken[3, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        render_frame(broken, person, rig, quiet_scene, 0, rng)
    with pytest.raises(ValueError, match="scene was made for"):
        render_frame(standing, person, rig.subset([0, 1]), quiet_scene, 0, rng)
    with pytest.raises(ValueError, match=r"expected \(T, 18, 3\)"):
        next(render_sequence(standing, person, rig, quiet_scene))
    moved = dataclasses.replace(rig, R=rig.R.flip(0))
    with pytest.raises(ValueError, match="another calibration"):
        render_frame(standing, person, moved, quiet_scene, 0, rng)


def test_a_person_away_from_the_centre_and_partly_out_of_view(
    standing: np.ndarray, person: PersonShape, quiet_scene: Scene
) -> None:
    rig = load_rig("trinocular")
    far = standing + np.array([3.2, 0.0, 0.0])  # beyond the area: partly outside some views
    out = render_frame(far, person, rig, quiet_scene, 0, np.random.default_rng(0))
    assert out.foreground.any()
    assert out.images.shape[0] == rig.num_cameras
