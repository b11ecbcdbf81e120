"""init=file: the pose file's values, a DOF it names wrongly, values outside the limits."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from torchhmc.body.model import BodyModel
from torchhmc.errors import InputError
from torchhmc.pipeline.initial_pose import initial_pose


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
