"""The tracker's start: the subject's body and the first pose, fitted to the ground
truth (``init="ground_truth"``) or read from a file (``init="file"``)."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import torch

from torchhmc.body.spec import BodySpec
from torchhmc.errors import InputError
from torchhmc.motion.retarget import retarget, subject_from_recording
from torchhmc.pipeline.config_files import pose_values, read_yaml
from torchhmc.sequence.loader import SequenceFolder

#: The ways of starting, the ``init`` setting's values.
INIT_MODES = ("ground_truth", "file")


def initial_pose(
    init: str,
    init_file: str | Path | None,
    spec: BodySpec,
    seq: SequenceFolder,
    start: int,
    source: str = "settings",
) -> tuple[BodySpec, torch.Tensor]:
    """The subject's body and the first pose (D,), radians and metres.

    ``ground_truth``: the body sized to the sequence's recorded joints and the
    pose fitted to frames [start, start + 3) of them; ``file``: ``spec`` itself
    and the pose in ``init_file``, a YAML of DOF values (degrees, metres) or an
    .npz holding ``pose`` (D,) in radians and metres. ``source`` names the
    settings in errors about ``init`` and ``init_file``.
    """
    if init == "ground_truth":
        truth = seq.ground_truth
        if truth is None:
            raise InputError(
                seq.path,
                "init",
                "ground_truth needs a sequence with ground truth; use init=file init_file=PATH",
            )
        joints = truth.joints.astype(np.float64)
        by_name = {n: joints[:, i] for i, n in enumerate(truth.names)}
        subject = subject_from_recording(spec, by_name)
        fit = retarget(spec, joints[start : start + 3], truth.names, subject=subject)
        return subject, torch.from_numpy(fit.poses[0]).float()
    if init == "file":
        if init_file is None:
            raise InputError(
                source, "init_file", "init=file needs init_file=PATH (YAML of DOF values or .npz)"
            )
        path = Path(str(init_file))
        if not path.is_file():
            raise InputError(path, "init_file", "no such file")
        if path.suffix == ".npz":
            return spec, _npz_pose(path, len(spec.dofs))
        return spec, torch.tensor(
            spec.pose_from_dict(pose_values(read_yaml(path), path)), dtype=torch.float32
        )
    raise InputError(source, "init", f"got {init!r}, expected ground_truth or file")


def _npz_pose(path: Path, dofs: int) -> torch.Tensor:
    """The (D,) ``pose`` of an .npz file, checked finite and of the body's length."""
    try:
        with np.load(path, allow_pickle=False) as data:
            if "pose" not in data:
                raise InputError(
                    path, "pose", "missing, expected a (D,) array in radians and metres"
                )
            pose = torch.from_numpy(np.asarray(data["pose"], np.float32))
    except InputError:
        raise  # an InputError is a ValueError: not to be reworded as unreadable below
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise InputError(path, None, f"not a readable .npz ({exc})") from None
    if pose.shape != (dofs,) or not torch.isfinite(pose).all():
        raise InputError(
            path, "pose", f"shape {tuple(pose.shape)}, expected ({dofs},) finite numbers"
        )
    return pose
