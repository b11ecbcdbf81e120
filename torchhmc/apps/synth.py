"""``torchhmc-synth``: a synthetic multi-camera sequence from a mocap file or a built-in motion."""

from __future__ import annotations

import time
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from torchhmc.apps.common import (
    MAX_SEED,
    apply_threads,
    choice,
    flag,
    group_node,
    group_source,
    hydra_entry,
    integer,
    number,
    text,
    user_errors_exit,
)
from torchhmc.atomic import StagedFolder
from torchhmc.body.spec import parse_body_spec
from torchhmc.camera.calibration import rig_from_config
from torchhmc.errors import SequenceError
from torchhmc.render.presets import knobs_from_mapping
from torchhmc.resources import CONFIG_PACKAGE
from torchhmc.synth.synthesis import (
    LOOPS,
    MAX_FPS,
    MAX_SECONDS,
    VIDEOS,
    centre_on_floor_area,
    load_clip,
    synthesize,
)

SOURCE = "synth"


@hydra_entry
@hydra.main(config_path=CONFIG_PACKAGE, config_name="synth", version_base="1.3")
@user_errors_exit
def main(cfg: DictConfig) -> None:
    started = time.time()
    apply_threads(cfg, "synth")
    choices = HydraConfig.get().runtime.choices
    # Every option is checked, and the sequence folder claimed, before any work.
    out = text(cfg, "out", SOURCE, "FOLDER for the sequence")
    fps = number(cfg, "fps", SOURCE, above=0.0, maximum=MAX_FPS)
    seconds = number(cfg, "seconds", SOURCE, above=0.0, maximum=MAX_SECONDS, optional=True)
    start_s = number(cfg, "start", SOURCE, minimum=0.0)
    clip = number(cfg, "clip", SOURCE, above=0.0, maximum=MAX_SECONDS, optional=True)
    seed = integer(cfg, "seed", SOURCE, minimum=0, maximum=MAX_SEED)
    fit_fps = number(cfg, "fit_fps", SOURCE, minimum=0.0)
    overwrite, centre, progress = (
        flag(cfg, k, SOURCE) for k in ("overwrite", "centre", "progress")
    )
    video = choice(cfg, "video", SOURCE, VIDEOS)
    loop = choice(cfg, "loop", SOURCE, LOOPS)
    motion = text(cfg, "motion", SOURCE, "a built-in motion or a .bvh / .amc file")
    skeleton = None if cfg.get("skeleton") is None else text(cfg, "skeleton", SOURCE, "an .asf")
    skeleton_map = text(cfg, "skeleton_map", SOURCE, "auto, a conf/joint_map name or a path")
    spec = parse_body_spec(group_node(cfg, "body"), group_source("body", choices))
    rig = rig_from_config(group_node(cfg, "rig"), group_source("rig", choices))
    knobs = knobs_from_mapping(group_node(cfg, "preset"), group_source("preset", choices))
    # refused now, not after loading and fitting the motion (the writer checks again)
    StagedFolder.check(Path(out), overwrite, error=SequenceError, kind="sequence")
    joints, provenance = load_clip(
        motion, spec, fps, start_s, seconds, seed, skeleton, skeleton_map, clip_s=clip, loop=loop
    )
    if centre:
        joints = centre_on_floor_area(joints)
    result = synthesize(
        joints,
        provenance,
        Path(out),
        rig,
        knobs,
        spec,
        fps,
        seed,
        video=video,
        overwrite=overwrite,
        fit_fps=fit_fps,
        progress=progress,
        extra_metadata={
            "motion": motion,
            "preset": choices.get("preset"),
            "rig": choices.get("rig"),
            "start_s": start_s,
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
