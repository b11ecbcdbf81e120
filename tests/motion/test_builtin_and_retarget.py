"""Built-in motions and retargeting the body model to recorded joints."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from torchhmc.body.model import BodyModel
from torchhmc.errors import InputError
from torchhmc.motion.builtin import BUILTIN_MOTIONS, builtin_motion, builtin_poses, subject_body
from torchhmc.motion.retarget import retarget, subject_from_recording


@pytest.mark.parametrize("name", sorted(BUILTIN_MOTIONS))
def test_builtin_motions_stay_in_view_and_within_limits(model: BodyModel, name: str) -> None:
    motion = builtin_motion(model.spec, name, seconds=8.0, fps=25.0, seed=2)
    assert motion.positions.shape == (200, 18, 3) and motion.fps == 25.0
    pelvis = motion.joint("pelvis")
    assert (
        np.abs(pelvis[:, 0]).max() <= 1.0 and np.abs(pelvis[:, 1]).max() <= 0.75
    )  # central region
    assert motion.positions[..., 2].min() > 0.0  # above the floor
    if name != "bending":  # standing upright
        assert (motion.joint("head_top")[:, 2] > motion.joint("l_ankle")[:, 2] + 1.3).all()
    poses = builtin_poses(model.spec, name, 8.0, 25.0)
    lower, upper = model.lower.double().numpy(), model.upper.double().numpy()
    assert ((poses >= lower - 1e-9) & (poses <= upper + 1e-9)).all()
    # it moves: some joint travels at least 30 cm over the clip
    travel = np.linalg.norm(motion.positions.max(0) - motion.positions.min(0), axis=-1)
    assert travel.max() > 0.3


def _from_vertical(vectors: np.ndarray) -> np.ndarray:
    """(T, 3) -> (T,) degrees between each vector and the vertical."""
    return np.degrees(np.arccos(vectors[:, 2] / np.linalg.norm(vectors, axis=-1)))


def test_bending_leans_the_torso_and_keeps_the_legs_upright(model: BodyModel) -> None:
    """The joints, not the DOFs: the pelvis-to-thorax line leans past 55 degrees from the
    vertical at the deepest bends and comes back within 10, the hip-to-ankle lines stay
    within 15 degrees of it, the head stays above the hips."""
    motion = builtin_motion(model.spec, "bending", seconds=5.0, fps=25.0, seed=2)
    torso = _from_vertical(motion.joint("thorax") - motion.joint("pelvis"))
    assert torso.max() > 55.0 and torso.min() < 10.0
    for side in ("l", "r"):
        leg = _from_vertical(motion.joint(f"{side}_hip") - motion.joint(f"{side}_ankle"))
        assert leg.max() < 15.0
    assert (motion.joint("head_top")[:, 2] > motion.joint("l_hip")[:, 2]).all()


def test_builtin_subjects_differ_from_the_tracker_model(model: BodyModel) -> None:
    a, b = subject_body(model.spec, 1), subject_body(model.spec, 2)
    la = np.array([s.cone.length for s in a.segments])
    lb = np.array([s.cone.length for s in b.segments])
    l0 = np.array([s.cone.length for s in model.spec.segments])
    assert not np.allclose(la, l0, atol=1e-3) and not np.allclose(la, lb, atol=1e-3)
    assert np.abs(la / l0 - 1).max() < 0.1
    with pytest.raises(InputError, match="built-in: "):
        builtin_motion(model.spec, "moonwalk", 1.0, 25.0)


def test_subject_lengths_measured_from_the_recording(model: BodyModel) -> None:
    subject = subject_body(model.spec, 5)
    motion = builtin_motion(model.spec, "jumping_jacks", 3.0, 25.0, seed=5)
    by_name = {n: motion.joint(n) for n in motion.names}
    measured = subject_from_recording(model.spec, by_name)
    for seg, truth in zip(measured.segments, subject.segments, strict=True):
        assert seg.cone.length == pytest.approx(truth.cone.length, abs=1e-6), seg.name
    upper_arm = measured.segment_names.index("l_upper_arm")
    np.testing.assert_allclose(
        measured.segments[upper_arm].origin, subject.segments[upper_arm].origin, atol=1e-6
    )


@pytest.mark.parametrize(
    ("name", "limit_mm"),
    [
        ("walking", 3.0),
        # the other two with make test-slow (5 s each): make test stays under 6 minutes
        pytest.param("jumping_jacks", 2.0, marks=pytest.mark.slow),
        pytest.param("pointing", 4.0, marks=pytest.mark.slow),
    ],
)
def test_retarget_recovers_reachable_motions(model: BodyModel, name: str, limit_mm: float) -> None:
    motion = builtin_motion(model.spec, name, seconds=4.0, fps=25.0, seed=3)
    result = retarget(model.spec, motion.positions, motion.names)
    assert result.poses.shape == (100, 22)
    assert result.mean_residual_mm < limit_mm
    assert result.residual_mm.shape == (18,)
    # the fit is inside the limits and its joints are those FK gives for its poses
    fitted = BodyModel.from_spec(result.spec, dtype=torch.float64)
    assert (
        (result.poses >= fitted.lower.numpy() - 1e-12)
        & (result.poses <= fitted.upper.numpy() + 1e-12)
    ).all()
    again = fitted.forward(torch.from_numpy(result.poses)).points.numpy()
    index = [result.spec.point_names.index(n) for n in result.names]
    np.testing.assert_allclose(again[:, index], result.fitted, atol=1e-9)


def test_retarget_needs_the_evaluation_joints(model: BodyModel) -> None:
    motion = builtin_motion(model.spec, "walking", 1.0, 25.0)
    keep = [i for i, n in enumerate(motion.names) if n != "l_wrist"]
    with pytest.raises(InputError, match=r"missing joints \['l_wrist'\]"):
        retarget(model.spec, motion.positions[:, keep], [motion.names[i] for i in keep])


SHARED_FILES = [
    ("cmu/01_01.amc", "cmu_asf"),
    ("cmu/11_01.amc", "cmu_asf"),
    ("cmu/13_30.amc", "cmu_asf"),
    ("cmu/01_01.bvh", "cmu_bvh"),
    ("bandai-namco/dataset-1_walk_normal_001.bvh", "bandai"),
    ("bandai-namco/dataset-1_guide_normal_001.bvh", "bandai"),
    ("bandai-namco/dataset-2_wave-right-hand_normal_001.bvh", "bandai"),
    ("bandai-namco/dataset-2_raise-up-right-hand_normal_001.bvh", "bandai"),
]


def _recording(name: str, family: str, seconds: float | None) -> np.ndarray:
    from mocap_files import MOCAP, need

    from torchhmc.motion.readers import read_motion
    from torchhmc.motion.resample import resample
    from torchhmc.motion.skeleton_map import MAPPED_JOINTS, load_skeleton_map, map_joints

    path = need(MOCAP / name)
    skeleton = MOCAP / "cmu" / "01.asf" if name.endswith("13_30.amc") else None
    motion = resample(
        read_motion(path, skeleton=skeleton or (family if path.suffix == ".bvh" else None)), 25.0
    )
    joints = map_joints(motion, load_skeleton_map(family), MAPPED_JOINTS)
    return joints if seconds is None else joints[: int(seconds * 25)]


#: One file of each skeleton family for make test (3 s each); every file, whole, below.
FAST_SHARED_FILES = [
    f
    if f[0] in ("cmu/13_30.amc", "cmu/01_01.bvh", "bandai-namco/dataset-1_walk_normal_001.bvh")
    else pytest.param(*f, marks=pytest.mark.slow)
    for f in SHARED_FILES
]


@pytest.mark.parametrize(("name", "family"), FAST_SHARED_FILES)
def test_retarget_residual_on_shared_recordings(model: BodyModel, name: str, family: str) -> None:
    """The first 3 s of a shared file at 25 fps (the whole files: the slow test below)."""
    from torchhmc.motion.skeleton_map import MAPPED_JOINTS

    result = retarget(model.spec, _recording(name, family, 3.0), MAPPED_JOINTS)
    assert result.mean_residual_mm <= 30.0


@pytest.mark.slow
@pytest.mark.parametrize(("name", "family"), SHARED_FILES)
def test_retarget_residual_on_whole_shared_recordings(
    model: BodyModel, name: str, family: str
) -> None:
    from torchhmc.motion.skeleton_map import MAPPED_JOINTS

    result = retarget(model.spec, _recording(name, family, None), MAPPED_JOINTS)
    assert result.mean_residual_mm <= 30.0
