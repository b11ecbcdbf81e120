"""``torchhmc-track``: track a sequence with a particle filter and write the run folder."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import hydra
import numpy as np
import torch
import yaml
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig
from tqdm import tqdm

from torchhmc.apps.common import group_source, plain, user_errors_exit
from torchhmc.body.model import BodyModel
from torchhmc.body.spec import BodySpec, parse_body_spec
from torchhmc.cues.likelihood import Likelihood, cue_settings
from torchhmc.errors import InputError
from torchhmc.filters.dynamics import RandomWalk
from torchhmc.filters.registry import make_filter
from torchhmc.motion.retarget import retarget, subject_from_recording
from torchhmc.observe.observation import Observation, observer_for_sequence
from torchhmc.resources import CONFIG_PACKAGE
from torchhmc.sequence.loader import Frame, Sequence, open_sequence
from torchhmc.track_outputs import LiveOutputs, write_results
from torchhmc.tracking import FrameRecord, track

BUILTIN_DATA = {"default": "walking"}


def resolve_data(data: str, out: Path, spec: BodySpec) -> Sequence:
    """A sequence folder, or a built-in motion's name synthesised once under outputs/sequences/."""
    path = Path(data)
    if path.is_dir():
        return open_sequence(path)
    from torchhmc.motion.builtin import BUILTIN_MOTIONS

    motion = BUILTIN_DATA.get(data, data)
    if motion not in BUILTIN_MOTIONS:
        raise InputError(
            data,
            "data",
            f"no such folder, and not a built-in sequence ({['default', *BUILTIN_MOTIONS]})",
        )
    folder = Path("outputs") / "sequences" / data
    if not (folder / "metadata.json").is_file():
        from torchhmc.camera.calibration import load_rig
        from torchhmc.render.presets import load_preset
        from torchhmc.synthesis import centre_on_floor_area, load_joints, synthesize

        print(f"synthesising the built-in sequence {data!r} into {folder}")
        joints, provenance = load_joints(motion, spec, 25.0, 0.0, 10.0, 0)
        synthesize(
            centre_on_floor_area(joints),
            provenance,
            folder,
            load_rig("trinocular"),
            load_preset("clean"),
            spec,
            25.0,
            0,
            extra_metadata={"motion": motion, "preset": "clean"},
        )
    return open_sequence(folder)


def dynamics_from_config(raw: dict[str, Any], model: BodyModel, source: str) -> RandomWalk:
    """The random walk's per-DOF std from conf/filter's `dynamics` (metres, degrees)."""
    try:
        translation = float(raw["translation_m"])
        root = math.radians(float(raw["root_rotation_deg"]))
        limbs = math.radians(float(raw["rotation_deg"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(
            source,
            "filter.dynamics",
            f"{exc}: expected translation_m, root_rotation_deg, rotation_deg",
        ) from None
    torso = set(model.spec.partitions[0][1])
    std = [
        translation if d.kind == "translation" else (root if i in torso else limbs)
        for i, d in enumerate(model.spec.dofs)
    ]
    return RandomWalk(
        torch.tensor(std, device=model.device),
        model.lower,
        model.upper,
        limit_mode=str(raw.get("limit_mode", "clamp")),
    )


def initial_pose(
    cfg: DictConfig, spec: BodySpec, seq: Sequence, start: int
) -> tuple[BodySpec, torch.Tensor]:
    """The subject's body and the first pose: fitted to the ground truth, or read from a file."""
    if cfg.init == "ground_truth":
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
    if cfg.init == "file":
        if cfg.init_file is None:
            raise InputError(
                "track", "init_file", "init=file needs init_file=PATH (YAML of DOF values or .npz)"
            )
        path = Path(str(cfg.init_file))
        if not path.is_file():
            raise InputError(path, "init_file", "no such file")
        if path.suffix == ".npz":
            with np.load(path) as data:
                if "pose" not in data:
                    raise InputError(
                        path, "pose", "missing, expected a (D,) array in radians and metres"
                    )
                pose = torch.from_numpy(np.asarray(data["pose"], np.float32))
            if pose.shape != (len(spec.dofs),):
                raise InputError(
                    path, "pose", f"shape {tuple(pose.shape)}, expected ({len(spec.dofs)},)"
                )
            return spec, pose
        values = yaml.safe_load(path.read_text()) or {}
        if not isinstance(values, dict):
            raise InputError(
                path, None, "expected a mapping of DOF name to value (degrees, metres)"
            )
        return spec, torch.tensor(spec.pose_from_dict(values), dtype=torch.float32)
    raise InputError("track", "init", f"got {cfg.init!r}, expected ground_truth or file")


@hydra.main(config_path=CONFIG_PACKAGE, config_name="track", version_base="1.3")
@user_errors_exit
def main(cfg: DictConfig) -> None:
    choices = HydraConfig.get().runtime.choices
    spec = parse_body_spec(plain(cfg.body, "body"), group_source("body", choices))
    device = torch.device(str(cfg.device))
    if device.type == "cuda" and not torch.cuda.is_available():
        raise InputError("track", "device", "cuda asked for but no GPU is visible; use device=cpu")
    out = Path(str(cfg.out))
    seq = resolve_data(str(cfg.data), out, spec)
    budget, runs, start = int(cfg.budget), int(cfg.runs), int(cfg.start)
    if budget < 1 or runs < 1:
        raise InputError("track", "budget" if budget < 1 else "runs", "expected an integer >= 1")
    subject, pose = initial_pose(cfg, spec, seq, start)
    model = BodyModel.from_spec(subject, device=device)
    filter_cfg = plain(cfg.filter, "filter")
    dynamics = dynamics_from_config(
        {**filter_cfg.get("dynamics", {}), "limit_mode": filter_cfg.get("limit_mode", "clamp")},
        model,
        group_source("filter", choices),
    )
    likelihood = Likelihood(
        model, seq.rig, cue_settings(plain(cfg.cues, "cues"), group_source("cues", choices))
    )
    if bool(cfg.compile):
        from torchhmc.body.geometry import use_compiled_kernels

        use_compiled_kernels()
    partitions = [torch.tensor(dofs, device=device) for _, dofs in subject.partitions]
    particle_filter = make_filter(
        str(filter_cfg.get("name", choices.get("filter"))),
        budget,
        dynamics,
        likelihood,
        partitions,
        runs=runs,
        resampler=str(filter_cfg.get("resampler", "multinomial")),
        layers=int(filter_cfg.get("layers", 3)),
    )
    observer = observer_for_sequence(
        plain(cfg.observe, "observe"), seq, device=device, source=group_source("observe", choices)
    )
    stop = None if cfg.frames is None else start + int(cfg.frames)
    total = (stop or seq.num_frames) - start
    live = LiveOutputs(
        out, model, seq.rig, seq.fps, seq.ground_truth, bool(cfg.overlay), bool(cfg.tensorboard)
    )
    bar = tqdm(
        total=total, desc=f"track {seq.path.name}", unit="frame", disable=not bool(cfg.progress)
    )

    def on_frame(frame: Frame, obs: Observation, record: FrameRecord) -> None:
        live(frame, obs, record)
        bar.set_postfix(fps=f"{1.0 / max(record.seconds, 1e-9):.1f}", refresh=False)
        bar.update()

    try:
        result = track(
            seq,
            model,
            likelihood,
            particle_filter,
            observer,
            pose,
            dynamics.std * float(cfg.init_noise),
            runs,
            int(cfg.seed),
            start,
            stop,
            on_frame,
        )
    finally:
        bar.close()
        live.close()
    frames = np.arange(start, start + result.joints.shape[1])
    metrics = write_results(
        out,
        result,
        model,
        frames,
        {
            "filter": choices.get("filter"),
            "budget": budget,
            "particles": particle_filter.n,
            "sequence": str(seq.path),
            "seed": int(cfg.seed),
            "device": str(device),
        },
    )
    error = metrics.get("mean_joint_error_mm")
    summary = f", mean joint error {error:.1f} mm" if error is not None else ""
    print(f"tracked {len(frames)} frames at {metrics['fps']:.1f} fps{summary}; outputs in {out}")


if __name__ == "__main__":
    main()
