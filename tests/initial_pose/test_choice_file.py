"""init=file: the pose file's values, a DOF it names wrongly, values outside the limits."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from torchhmc.body.model import BodyModel
from torchhmc.errors import InputError
from torchhmc.initial_pose.choice import initial_pose


def test_a_pose_outside_the_limits_is_clamped_and_said(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """Issue #25: l_elbow_flex 720 and l_knee_flex -90 were clamped without a word."""
    spec = BodyModel.load("cones22").spec
    path = tmp_path / "pose.yaml"
    path.write_text("l_elbow_flex: 720\nl_knee_flex: -90\nr_elbow_flex: 10\n")
    with caplog.at_level("WARNING", logger="torchhmc"):
        _, pose = initial_pose("file", path, spec, None, 0)  # type: ignore[arg-type]
    (said,) = [r.getMessage() for r in caplog.records if "clamped" in r.getMessage()]
    elbow, knee = (
        spec.dofs[spec.dof_index("l_elbow_flex")],
        spec.dofs[spec.dof_index("l_knee_flex")],
    )
    assert str(path) in said and "2 DOF(s)" in said
    assert f"l_elbow_flex 720 deg -> {np.degrees(elbow.upper):g} deg" in said, said
    assert f"l_knee_flex -90 deg -> {np.degrees(knee.lower):g}" in said
    assert "r_elbow_flex" not in said
    assert float(pose[spec.dof_index("l_elbow_flex")]) == pytest.approx(elbow.upper)


def test_an_unknown_dof_names_the_pose_file(tmp_path: Path) -> None:
    """Issue #25: the error named conf/body/cones22.yaml, not the user's file."""
    spec = BodyModel.load("cones22").spec
    path = tmp_path / "pose.yaml"
    path.write_text("l_wing: 10\n")
    with pytest.raises(InputError) as raised:
        initial_pose("file", path, spec, None, 0)  # type: ignore[arg-type]
    assert str(raised.value).startswith(f"{path}: l_wing: unknown DOF of the body cones22")


def test_a_camera_that_cannot_see_the_person_is_said(caplog: pytest.LogCaptureFixture) -> None:
    """Issue #25: a rig whose cameras look away from the person, or a camera inside the
    person, tracked at a normal-looking error with no warning."""
    import torch

    from torchhmc.camera.calibration import load_rig
    from torchhmc.camera.rig import Rig
    from torchhmc.initial_pose.choice import warn_unseen

    model = BodyModel.load("cones22")
    rig = load_rig("trinocular")
    pose = torch.tensor(model.spec.neutral_pose, dtype=torch.float32)
    joints = model.joints(pose)
    assert warn_unseen(model, rig, pose, "seq") == []  # the default rig sees the walker
    # each camera turned half round about its own vertical axis, where it stands: looks away
    flip = torch.diag(torch.tensor([-1.0, 1.0, -1.0]))
    turned = Rig(rig.names, rig.K, rig.dist, flip @ rig.R, rig.t @ flip, rig.image_sizes)
    assert torch.allclose(turned.centres, rig.centres, atol=1e-5)
    # camera 1 moved into the person: its centre onto the pelvis
    moved = rig.t.clone()
    moved[1] = -(rig.R[1] @ joints[0])
    inside = Rig(rig.names, rig.K, rig.dist, rig.R, moved, rig.image_sizes)
    with caplog.at_level("WARNING", logger="torchhmc"):
        away = warn_unseen(model, turned, pose, "seq")
        within = warn_unseen(model, inside, pose, "seq")
    assert len(away) == 3 and all("sees none of the first pose's" in s for s in away), away
    assert len(within) == 1 and "camera " + rig.names[1] + " stands 0.00 m" in within[0]
    assert len([r for r in caplog.records if r.levelname == "WARNING"]) == 4
