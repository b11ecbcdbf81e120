"""``torchhmc-synth``: a synthetic multi-camera sequence from a mocap file or a built-in motion."""

from __future__ import annotations

import time
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from torchhmc.apps.common import apply_threads, group_source, plain, user_errors_exit
from torchhmc.body.spec import parse_body_spec
from torchhmc.camera.calibration import rig_from_config
from torchhmc.errors import InputError
from torchhmc.render.presets import knobs_from_mapping
from torchhmc.resources import CONFIG_PACKAGE
from torchhmc.synthesis import centre_on_floor_area, load_clip, synthesize


@hydra.main(config_path=CONFIG_PACKAGE, config_name="synth", version_base="1.3")
@user_errors_exit
def main(cfg: DictConfig) -> None:
    started = time.time()
    apply_threads(cfg, "synth")
    choices = HydraConfig.get().runtime.choices
    spec = parse_body_spec(plain(cfg.body, "body"), group_source("body", choices))
    rig = rig_from_config(plain(cfg.rig, "rig"), group_source("rig", choices))
    knobs = knobs_from_mapping(plain(cfg.preset, "preset"), group_source("preset", choices))
    if cfg.get("out") is None or str(cfg.out) in ("", "???"):
        raise InputError("synth", "out", "must be set: out=FOLDER for the sequence")
    fps = float(cfg.fps)
    if fps <= 0:
        raise InputError("synth", "fps", f"got {fps}, expected > 0")
    seconds = None if cfg.seconds is None else float(cfg.seconds)
    if seconds is not None and seconds <= 0:
        raise InputError("synth", "seconds", f"got {seconds}, expected > 0")
    clip = None if cfg.get("clip") is None else float(cfg.clip)
    if clip is not None and clip <= 0:
        raise InputError("synth", "clip", f"got {clip}, expected > 0")
    joints, provenance = load_clip(
        str(cfg.motion),
        spec,
        fps,
        float(cfg.start),
        seconds,
        int(cfg.seed),
        None if cfg.skeleton is None else str(cfg.skeleton),
        str(cfg.skeleton_map),
        clip_s=clip,
        loop=str(cfg.get("loop", "none")),
    )
    if bool(cfg.centre):
        joints = centre_on_floor_area(joints)
    result = synthesize(
        joints,
        provenance,
        Path(str(cfg.out)),
        rig,
        knobs,
        spec,
        fps,
        int(cfg.seed),
        video=str(cfg.video),
        overwrite=bool(cfg.overwrite),
        fit_fps=float(cfg.fit_fps),
        progress=bool(cfg.progress),
        extra_metadata={
            "motion": str(cfg.motion),
            "preset": choices.get("preset"),
            "rig": choices.get("rig"),
            "start_s": float(cfg.start),
            "seconds": round(len(joints) / fps, 3),
        },
    )
    residual = (
        "" if result.residual_mm is None else f", model fit residual {result.residual_mm:.1f} mm"
    )
    print(
        f"wrote {result.path}: {result.num_frames} frames at {result.fps:g} fps{residual}, "
        f"{time.time() - started:.1f} s"
    )


if __name__ == "__main__":
    main()
