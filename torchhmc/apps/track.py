"""``torchhmc-track``: track a sequence with a particle filter and write the run folder."""

from __future__ import annotations

from pathlib import Path

import hydra
import numpy as np
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig
from tqdm import tqdm

from torchhmc.apps.common import group_source, plain, user_errors_exit
from torchhmc.apps.pipeline import build_tracker, device_from_config
from torchhmc.body.spec import BodySpec, parse_body_spec
from torchhmc.errors import InputError
from torchhmc.observe.observation import Observation
from torchhmc.resources import CONFIG_PACKAGE
from torchhmc.sequence.loader import Frame, Sequence, open_sequence
from torchhmc.track_outputs import (
    LiveOutputs,
    write_error_plot,
    write_results,
    write_run_exports,
)
from torchhmc.tracking import FrameRecord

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


@hydra.main(config_path=CONFIG_PACKAGE, config_name="track", version_base="1.3")
@user_errors_exit
def main(cfg: DictConfig) -> None:
    choices = HydraConfig.get().runtime.choices
    spec = parse_body_spec(plain(cfg.body, "body"), group_source("body", choices))
    device = device_from_config(cfg, "track")
    out = Path(str(cfg.out))
    seq = resolve_data(str(cfg.data), out, spec)
    budget, runs, start = int(cfg.budget), int(cfg.runs), int(cfg.start)
    tracker = build_tracker(cfg, choices, spec, seq, budget, runs, start, device)
    stop = None if cfg.frames is None else start + int(cfg.frames)
    total = (stop or seq.num_frames) - start
    live = LiveOutputs(
        out,
        tracker.model,
        seq.rig,
        seq.fps,
        seq.ground_truth,
        bool(cfg.overlay),
        bool(cfg.tensorboard),
    )
    bar = tqdm(
        total=total, desc=f"track {seq.path.name}", unit="frame", disable=not bool(cfg.progress)
    )

    def on_frame(frame: Frame, obs: Observation, record: FrameRecord) -> None:
        live(frame, obs, record)
        bar.set_postfix(fps=f"{1.0 / max(record.seconds, 1e-9):.1f}", refresh=False)
        bar.update()

    try:
        result = tracker.track(
            seq, runs, int(cfg.seed), start, stop, on_frame, bool(cfg.search_diagnostic)
        )
    except BaseException:
        live.close(completed=False)  # no overlay of a run that did not finish
        raise
    finally:
        bar.close()
    frames = np.arange(start, start + result.joints.shape[1])
    settings = {
        "filter": choices.get("filter"),
        "budget": budget,
        "particles": tracker.particle_filter.n,
        "sequence": str(seq.path),
        "seed": int(cfg.seed),
        "device": str(device),
    }
    try:
        metrics = write_results(
            out,
            result,
            tracker.model,
            frames,
            settings,
            tracker.likelihood.settings.sharpness,
            seq.fps,
        )
        if bool(cfg.plot):
            title = f"{seq.path.name}, {choices.get('filter')}"
            write_error_plot(out, result, frames, seq.ground_truth, title)
        write_run_exports(out, result, tracker.model, frames, seq.fps)
        live.finish(
            {
                "filter": str(choices.get("filter")),
                "budget": budget,
                "sequence": seq.path.name,
                "runs": runs,
                "seed": int(cfg.seed),
            },
            result.fps,
            metrics.get("mean_joint_error_mm"),
        )
    finally:
        live.close()
    error = metrics.get("mean_joint_error_mm")
    summary = f", mean joint error {error:.1f} mm" if error is not None else ""
    if "cue_fault_share" in metrics:
        summary += (
            f" (search gap {metrics['search_gap_nats']:.1f} nats, "
            f"cue at fault in {metrics['cue_fault_share']:.0%} of frames)"
        )
    print(f"tracked {len(frames)} frames at {metrics['fps']:.1f} fps{summary}; outputs in {out}")


if __name__ == "__main__":
    main()
