"""The tracker's start: the subject's body and the first pose, fitted to the ground
truth (``init="ground_truth"``), read from a file (``init="file"``) or found in
the images alone (``init="auto"``, :mod:`torchhmc.initial_pose.auto_search`). Left
unset (None), it is ``ground_truth`` for a sequence with ground truth (the
studies) and ``auto`` for one without (a user's recording), said in one
logged line (:func:`resolve_init`)."""

from __future__ import annotations

import logging
import zipfile
from pathlib import Path

import numpy as np
import torch

from torchhmc.body.model import BodyModel
from torchhmc.body.spec import BodySpec
from torchhmc.camera.rig import Rig
from torchhmc.config_files import pose_values, read_yaml
from torchhmc.cues.likelihood import CueSettings
from torchhmc.errors import InputError
from torchhmc.initial_pose.auto_search import SearchKnobs, auto_initial_pose
from torchhmc.initial_pose.truth_fit import TruthFits
from torchhmc.motion.retarget import subject_from_recording
from torchhmc.observe.observation import Observer
from torchhmc.sequence.loader import SequenceFolder

log = logging.getLogger("torchhmc")

#: The ways of starting, the ``init`` setting's values (None: :func:`resolve_init`).
INIT_MODES = ("ground_truth", "file", "auto")


def resolve_init(init: str | None, seq: SequenceFolder) -> str:
    """``init`` itself, or for None: ``ground_truth`` where ``seq`` has ground truth,
    else ``auto`` (logged once: a recording's first pose is found in its images)."""
    if init is not None:
        return init
    if seq.ground_truth is not None:
        return "ground_truth"
    log.info(
        "init: %s has no ground truth, so init=auto: the first pose is found in the images "
        "(init=file init_file=PATH gives it instead)",
        seq.path,
    )
    return "auto"


def initial_pose(
    init: str | None,
    init_file: str | Path | None,
    spec: BodySpec,
    seq: SequenceFolder,
    start: int,
    source: str = "settings",
    observer: Observer | None = None,
    cues: CueSettings | None = None,
    device: torch.device | str = "cpu",
    knobs: SearchKnobs | None = None,
    fits: TruthFits | None = None,
) -> tuple[BodySpec, torch.Tensor]:
    """The subject's body and the first pose (D,), radians and metres.

    ``ground_truth``: the body sized to the sequence's recorded joints and the
    pose of frame ``start`` in that body's fit to the whole ground truth, the
    fit the search diagnostic scores too (``fits``, stored beside the sequence:
    :mod:`torchhmc.initial_pose.truth_fit`; None: a new :class:`TruthFits`);
    ``file``: ``spec`` itself and the pose in ``init_file``, a YAML of DOF values
    (degrees, metres) or an .npz holding ``pose`` (D,) in radians and metres;
    ``auto``: ``spec`` scaled
    to the silhouettes' height and the pose searched in the first frames, seen
    through ``observer``, scored with ``cues`` and searched with ``knobs`` (None:
    the defaults, :class:`torchhmc.initial_pose.auto_search.SearchKnobs`)
    (:func:`torchhmc.initial_pose.auto_search.auto_initial_pose`); None: as
    :func:`resolve_init` says. ``source`` names the settings in errors about
    ``init`` and ``init_file``.
    """
    init = resolve_init(init, seq)
    if init == "auto":
        if observer is None:
            raise ValueError("init=auto needs the observer that sees the sequence")
        found = auto_initial_pose(
            spec, seq, observer, cues or CueSettings(), start, device, knobs=knobs
        )
        return found.subject, found.pose
    if init == "ground_truth":
        truth = seq.ground_truth
        if truth is None:
            raise InputError(
                seq.path,
                "init",
                "ground_truth needs a sequence with ground truth; use init=auto, or init=file "
                "init_file=PATH",
            )
        joints = truth.joints.astype(np.float64)
        by_name = {n: joints[:, i] for i, n in enumerate(truth.names)}
        subject = subject_from_recording(spec, by_name)
        poses = (fits or TruthFits()).poses(seq, subject)
        if poses is None or start >= len(poses):
            raise InputError(
                seq.path, "start", f"{start} is past the ground truth's {len(truth.joints)} frames"
            )
        return subject, torch.from_numpy(poses[start]).float()
    if init == "file":
        if init_file is None:
            raise InputError(
                source, "init_file", "init=file needs init_file=PATH (YAML of DOF values or .npz)"
            )
        path = Path(str(init_file))
        if not path.is_file():
            raise InputError(path, "init_file", "no such file")
        if path.suffix == ".npz":
            return spec, within_limits(spec, _npz_pose(path, len(spec.dofs)), path)
        values = spec.pose_from_dict(pose_values(read_yaml(path), path), source=path, prefix="")
        return spec, within_limits(spec, torch.tensor(values, dtype=torch.float32), path)
    raise InputError(source, "init", f"got {init!r}, expected one of {list(INIT_MODES)} or null")


def within_limits(spec: BodySpec, pose: torch.Tensor, source: str | Path) -> torch.Tensor:
    """``pose`` (D,) radians and metres moved into the body's limits, each DOF moved
    logged by name, from what to what (degrees for rotations), as one warning naming
    ``source``: the tracker starts from the nearest pose the body can take."""
    lower = torch.tensor([d.lower for d in spec.dofs], dtype=pose.dtype)
    upper = torch.tensor([d.upper for d in spec.dofs], dtype=pose.dtype)
    inside = torch.minimum(torch.maximum(pose, lower), upper)
    moved = [i for i in range(len(spec.dofs)) if float(inside[i]) != float(pose[i])]
    if moved:

        def shown(dof_index: int, value: float) -> str:
            dof = spec.dofs[dof_index]
            return f"{np.degrees(value):g} deg" if dof.kind == "rotation" else f"{value:g} m"

        log.warning(
            "init: %s: %d DOF(s) outside the body %s's limits, clamped: %s",
            source,
            len(moved),
            spec.name,
            ", ".join(
                f"{spec.dofs[i].name} {shown(i, float(pose[i]))} -> {shown(i, float(inside[i]))}"
                for i in moved
            ),
        )
    return inside


#: A camera nearer than this to a joint of the first pose stands inside or against the person.
INSIDE_M = 0.25


def warn_unseen(model: BodyModel, rig: Rig, pose: torch.Tensor, where: str | Path) -> list[str]:
    """Warn (one line per camera) about the cameras that cannot see the person at the
    first pose (D,): none of its joints in front of the camera and inside its image (it
    looks away), or the camera within :data:`INSIDE_M` of a joint (inside the person).
    Such a camera adds only noise to the likelihood while the run looks normal.
    Returns the warnings."""
    joints = model.joints(pose.to(model.lower.device, model.lower.dtype))  # (J, 3)
    rig = rig.to(joints.device, joints.dtype)
    pixels, depth = rig.project(joints)  # (C, J, 2), (C, J)
    said = []
    names = model.spec.evaluation_joint_names
    for c, name in enumerate(rig.names):
        w, h = rig.image_sizes[c]
        u, v = pixels[c, :, 0], pixels[c, :, 1]
        inside = (depth[c] > 0) & (u >= 0) & (u < w) & (v >= 0) & (v < h)
        gaps = torch.linalg.norm(joints - rig.centres[c], dim=-1)
        nearest = int(torch.argmin(gaps))
        if float(gaps[nearest]) < INSIDE_M:
            said.append(
                f"{where}: camera {name} stands {float(gaps[nearest]):.2f} m from the first "
                f"pose's {names[nearest]}: inside or against the person, it sees no whole body"
            )
        elif not bool(inside.any()):
            said.append(
                f"{where}: camera {name} sees none of the first pose's {len(names)} joints "
                "(it looks away from the person, or they stand behind it): it adds only noise"
            )
    for line in said:
        log.warning("%s", line)
    return said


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
