"""Forward kinematics against hand-computed poses and an independent per-point oracle."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from torchhmc.body.limits import apply_limits, reflect_into, within_limits
from torchhmc.body.model import BodyModel
from torchhmc.errors import BodySpecError


def _points(model: BodyModel, **degrees: float) -> dict[str, np.ndarray]:
    pose = torch.tensor(model.spec.pose_from_dict(degrees), dtype=torch.float64)
    model64 = BodyModel.from_spec(model.spec, dtype=torch.float64)
    points = model64.forward(pose).points.numpy()
    return dict(zip(model.spec.point_names, points, strict=True))


def test_neutral_pose_by_hand(model: BodyModel) -> None:
    p = _points(model)
    np.testing.assert_allclose(p["pelvis"], [0, 0, 0.95], atol=1e-9)
    np.testing.assert_allclose(p["thorax"], [0, 0, 0.95 + 0.52], atol=1e-9)
    np.testing.assert_allclose(p["head_top"], [0, 0, 0.95 + 0.52 + 0.25], atol=1e-9)
    np.testing.assert_allclose(p["l_shoulder"], [-0.19, 0, 0.95 + 0.47], atol=1e-9)
    np.testing.assert_allclose(p["r_wrist"], [0.19, 0, 0.95 + 0.47 - 0.29 - 0.26], atol=1e-9)
    np.testing.assert_allclose(p["l_ankle"], [-0.09, 0, 0.95 - 0.44 - 0.43], atol=1e-9)


# (DOFs in degrees, point, expected displacement of the point from its reference point)
HAND_CASES = [
    ({"root_rz": 90}, "l_shoulder", "pelvis", [0.0, -0.19, 0.47]),
    ({"root_rx": 90}, "thorax", "pelvis", [0.0, 0.52, 0.0]),  # leans forward, towards +y
    ({"root_ry": 90}, "thorax", "pelvis", [0.52, 0.0, 0.0]),  # leans to the right, +x
    ({"neck_flex": 90}, "head_top", "thorax", [0.0, 0.25, 0.0]),
    ({"neck_yaw": 90, "neck_flex": 90}, "head_top", "thorax", [-0.25, 0.0, 0.0]),
    ({"l_shoulder_flex": 90}, "l_wrist", "l_shoulder", [0.0, 0.55, 0.0]),
    ({"l_shoulder_abd": 90}, "l_wrist", "l_shoulder", [-0.55, 0.0, 0.0]),
    ({"l_elbow_flex": 90, "l_shoulder_twist": 90}, "l_wrist", "l_elbow", [-0.26, 0.0, 0.0]),
    ({"l_elbow_flex": 90}, "l_wrist", "l_elbow", [0.0, 0.26, 0.0]),
    ({"r_shoulder_flex": 90}, "r_wrist", "r_shoulder", [0.0, 0.55, 0.0]),
    ({"r_shoulder_abd": 90}, "r_wrist", "r_shoulder", [0.55, 0.0, 0.0]),
    ({"r_elbow_flex": 90, "r_shoulder_twist": 90}, "r_wrist", "r_elbow", [0.26, 0.0, 0.0]),
    ({"r_elbow_flex": 90}, "r_wrist", "r_elbow", [0.0, 0.26, 0.0]),
    ({"l_hip_flex": 90}, "l_ankle", "l_hip", [0.0, 0.87, 0.0]),
    ({"l_hip_abd": 90}, "l_ankle", "l_hip", [-0.87, 0.0, 0.0]),
    ({"l_knee_flex": 90}, "l_ankle", "l_knee", [0.0, -0.43, 0.0]),
    ({"r_hip_flex": 90}, "r_ankle", "r_hip", [0.0, 0.87, 0.0]),
    ({"r_hip_abd": 90}, "r_ankle", "r_hip", [0.87, 0.0, 0.0]),
    ({"r_knee_flex": 90}, "r_ankle", "r_knee", [0.0, -0.43, 0.0]),
]


@pytest.mark.parametrize(("dofs", "point", "reference", "expected"), HAND_CASES)
def test_one_rotation_per_dof_by_hand(model: BodyModel, dofs, point, reference, expected) -> None:
    p = _points(model, **dofs)
    np.testing.assert_allclose(p[point] - p[reference], expected, atol=1e-9)


def test_hand_cases_on_the_device(
    model: BodyModel, device: torch.device, dtype: torch.dtype
) -> None:
    """The hand cases in one batch, through the tensor code, on --device and --dtype."""
    on_device = BodyModel.from_spec(model.spec, device, dtype)
    poses = torch.tensor(
        [model.spec.pose_from_dict(dofs) for dofs, *_ in HAND_CASES], dtype=dtype, device=device
    )  # (cases, D)
    points = on_device.forward(poses).points
    assert points.device.type == device.type and points.dtype == dtype
    index = {name: i for i, name in enumerate(model.spec.point_names)}
    for case, (_, point, reference, expected) in enumerate(HAND_CASES):
        moved = points[case, index[point]] - points[case, index[reference]]
        np.testing.assert_allclose(moved.cpu().double().numpy(), expected, atol=1e-6)


def test_every_rotation_dof_is_covered_by_a_hand_case(model: BodyModel) -> None:
    covered = {name for dofs, *_ in HAND_CASES for name in dofs}
    rotations = {d.name for d in model.spec.dofs if d.kind == "rotation"}
    assert rotations <= covered


def test_root_translation_moves_everything(model: BodyModel) -> None:
    base = _points(model)
    moved = _points(model, root_tx=1.5, root_ty=-0.5, root_tz=1.0)
    for name in model.spec.point_names:
        np.testing.assert_allclose(moved[name] - base[name], [1.5, -0.5, 0.05], atol=1e-9)


def _axis_matrix(axis: tuple[float, float, float], angle: float) -> np.ndarray:
    a = np.asarray(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def _oracle_points(model: BodyModel, pose: np.ndarray) -> np.ndarray:
    """Independent FK: walk each point's chain to the root, one segment at a time."""
    spec = model.spec

    def frame(index: int) -> tuple[np.ndarray, np.ndarray]:
        seg = spec.segments[index]
        local = np.eye(3)
        for dof, axis in seg.rotation:
            local = local @ _axis_matrix(axis, pose[dof])
        offset = np.asarray(seg.origin) + (
            np.array([pose[i] for i in seg.translation]) if seg.translation else 0
        )
        if seg.parent < 0:
            return local, offset
        rot, origin = frame(seg.parent)
        return rot @ local, origin + rot @ offset

    out = []
    for index, point in enumerate(spec.points):
        rot, origin = frame(point.segment)
        out.append(origin + rot @ np.asarray(spec.point_local(index)))
    return np.stack(out)


def test_batched_fk_matches_oracle_on_random_poses(model: BodyModel) -> None:
    gen = torch.Generator().manual_seed(3)
    lower, upper = model.lower.double(), model.upper.double()
    poses = lower + (upper - lower) * torch.rand(4, 5, 22, generator=gen, dtype=torch.float64)
    model64 = BodyModel.from_spec(model.spec, dtype=torch.float64)
    kin = model64.forward(poses)
    assert kin.points.shape == (4, 5, len(model.spec.points), 3)
    assert kin.rotations.shape == (4, 5, 10, 3, 3)
    for r in range(4):
        for n in range(5):
            np.testing.assert_allclose(
                kin.points[r, n].numpy(), _oracle_points(model, poses[r, n].numpy()), atol=1e-10
            )
    # frames stay orthonormal
    rot = kin.rotations
    eye = torch.eye(3, dtype=rot.dtype).expand_as(rot)
    assert torch.allclose(rot @ rot.transpose(-1, -2), eye, atol=1e-10)


def test_float32_default_shapes_and_gradients(model: BodyModel) -> None:
    poses = model.neutral.expand(3, 7, 22).clone().requires_grad_(True)
    joints = model.joints(poses)
    assert joints.shape == (3, 7, 15, 3) and joints.dtype == torch.float32
    joints[..., 5, 1].sum().backward()  # l_wrist forward position
    grad = poses.grad[0, 0]
    assert (
        grad[model.spec.dof_index("l_shoulder_flex")] > 0.5
    )  # raising the arm moves the wrist forward
    assert grad[model.spec.dof_index("root_ty")] == pytest.approx(1.0)
    assert grad[model.spec.dof_index("r_knee_flex")] == 0.0


def test_bone_lengths_do_not_depend_on_pose(model: BodyModel) -> None:
    gen = torch.Generator().manual_seed(0)
    poses = model.lower + (model.upper - model.lower) * torch.rand(50, 22, generator=gen)
    joints = model.joints(poses)
    names = model.spec.evaluation_joint_names
    upper_arm = (joints[:, names.index("l_elbow")] - joints[:, names.index("l_shoulder")]).norm(
        dim=-1
    )
    shin = (joints[:, names.index("r_ankle")] - joints[:, names.index("r_knee")]).norm(dim=-1)
    assert torch.allclose(upper_arm, torch.full_like(upper_arm, 0.29), atol=1e-5)
    assert torch.allclose(shin, torch.full_like(shin, 0.43), atol=1e-5)


def test_limits_clamp_reflect_and_validity() -> None:
    lower, upper = torch.tensor([0.0, -1.0]), torch.tensor([1.0, 1.0])
    x = torch.tensor([[1.2, 0.0], [-0.3, 3.5], [2.5, -1.0], [3.7, 1.0]])
    np.testing.assert_allclose(
        reflect_into(x, lower, upper).numpy(),
        [[0.8, 0.0], [0.3, -0.5], [0.5, -1.0], [0.3, 1.0]],
        atol=1e-6,
    )
    np.testing.assert_allclose(
        apply_limits(x, lower, upper, "clamp").numpy(),
        [[1.0, 0.0], [0.0, 1.0], [1.0, -1.0], [1.0, 1.0]],
    )
    assert within_limits(x, lower, upper).tolist() == [False, False, False, False]
    assert within_limits(torch.tensor([0.5, 1.0]), lower, upper).item()
    with pytest.raises(ValueError, match="expected 'clamp' or 'reflect'"):
        apply_limits(x, lower, upper, "wrap")  # type: ignore[arg-type]


def test_reflect_keeps_every_sample_inside(model: BodyModel) -> None:
    gen = torch.Generator().manual_seed(1)
    x = model.neutral + 20.0 * torch.randn(1000, 22, generator=gen)
    for mode in ("clamp", "reflect"):
        y = apply_limits(x, model.lower, model.upper, mode)
        assert within_limits(y, model.lower, model.upper).all()
    inside = model.lower + 0.5 * (model.upper - model.lower)
    assert torch.equal(reflect_into(inside, model.lower, model.upper), inside)


def test_resized_body_moves_children_and_end_points(model: BodyModel) -> None:
    spec = model.spec.resized(
        lengths={"l_upper_arm": 0.35, "l_forearm": 0.2}, origins={"r_upper_arm": (0.25, 0.0, 0.45)}
    )
    resized = BodyModel.from_spec(spec, dtype=torch.float64)
    p = dict(zip(spec.point_names, resized.forward(resized.neutral).points.numpy(), strict=True))
    np.testing.assert_allclose(p["l_elbow"] - p["l_shoulder"], [0, 0, -0.35], atol=1e-9)
    np.testing.assert_allclose(p["l_wrist"] - p["l_elbow"], [0, 0, -0.2], atol=1e-9)
    # the hand keeps its fraction (0.34 / 0.26) of the forearm
    np.testing.assert_allclose(p["l_hand"] - p["l_elbow"], [0, 0, -0.2 * 0.34 / 0.26], atol=1e-9)
    np.testing.assert_allclose(p["r_shoulder"] - p["pelvis"], [0.25, 0, 0.45], atol=1e-9)
    with pytest.raises(BodySpecError, match=r"segments\.tail: unknown segment"):
        model.spec.resized(lengths={"tail": 1.0})
