"""``torchhmc-evaluate``: the filter comparison study, one Hydra multirun job per cell.

Each job is one (sequence, filter, budget) cell of the study preset's grid:
its R runs go through the filter as one tensor, the criteria are computed
against the ground truth, and one record lands in ``out/records``; then the
table out/results.csv is rewritten from all records. A job whose record
exists is skipped, so a study started again picks up where it stopped.
"""

from __future__ import annotations

import shutil
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import hydra
import numpy as np
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig
from tqdm import tqdm

from torchhmc.apps.common import group_source, plain, user_errors_exit
from torchhmc.apps.pipeline import build_tracker, device_from_config
from torchhmc.body.spec import parse_body_spec
from torchhmc.errors import InputError
from torchhmc.evaluate.metrics import MetricSettings, StudyMetrics, evaluate
from torchhmc.evaluate.records import (
    SEARCH_COLUMNS,
    ResultsStore,
    code_version,
    fingerprint,
    job_key,
)
from torchhmc.evaluate.sequences import study_sequence
from torchhmc.observe.observation import Observation
from torchhmc.resources import CONFIG_PACKAGE
from torchhmc.sequence.loader import Frame
from torchhmc.tracking import FrameRecord, TrackResult

SOURCE = "conf/evaluate.yaml"


def metric_settings(raw: dict[str, Any], seed: int) -> MetricSettings:
    """The ``metrics`` node as :class:`MetricSettings`, errors naming the field."""
    allowed = set(MetricSettings.__dataclass_fields__) - {"seed"}
    unknown = sorted(set(raw) - allowed)
    if unknown:
        raise InputError(SOURCE, f"metrics.{unknown[0]}", f"unknown; expected {sorted(allowed)}")
    try:
        return MetricSettings(**raw, seed=seed)
    except (TypeError, ValueError) as exc:
        raise InputError(SOURCE, "metrics", str(exc)) from None


def log_tensorboard(
    folder: Path,
    result: TrackResult,
    metrics: StudyMetrics,
    hparams: dict[str, Any],
    search: dict[str, float] | None = None,
) -> None:
    """Per-frame joint error, RMSE, dispersion, bias and ESS, and the final metrics as hparams."""
    from torch.utils.tensorboard import SummaryWriter

    if folder.exists():
        shutil.rmtree(folder)  # what a killed attempt of this job left
    writer = SummaryWriter(str(folder))
    try:
        ess = result.ess.mean(axis=(1, 2))  # (T,) over runs and stages
        per_frame = {**metrics.per_frame, "ess": ess}
        for t in range(len(ess)):
            for name, values in per_frame.items():
                writer.add_scalar(f"frame/{name}", float(values[t]), t)
        writer.add_hparams(
            hparams,
            {f"study/{k}": v.value for k, v in metrics.scalars.items()}
            | {"study/fps": result.fps}
            | {f"study/{k}": search[k] for k in SEARCH_COLUMNS if search and k in search},
            run_name=".",
        )
    finally:
        writer.close()


@hydra.main(config_path=CONFIG_PACKAGE, config_name="evaluate", version_base="1.3")
@user_errors_exit
def main(cfg: DictConfig) -> None:
    started = time.time()
    choices = HydraConfig.get().runtime.choices
    if cfg.get("out") in (None, "", "???"):
        raise InputError(SOURCE, "out", "must be set: out=FOLDER for the results")
    if cfg.data is None:
        raise InputError(SOURCE, "data", "no sequence: pick a study= preset or pass data=NAME|DIR")
    if cfg.threads is not None:
        torch.set_num_threads(int(cfg.threads))
    store = ResultsStore(Path(str(cfg.out)))
    spec = parse_body_spec(plain(cfg.body, "body"), group_source("body", choices))
    device = device_from_config(cfg, "evaluate")
    clips = plain(cfg.sequences, "sequences")
    name, seq, identity = study_sequence(
        str(cfg.data),
        clips,
        Path(str(cfg.sequences_dir)),
        spec,
        group_source("study", choices),
        mocap=None if cfg.get("mocap") is None else Path(str(cfg.mocap)),
    )
    if seq.ground_truth is None:
        raise InputError(seq.path, "ground_truth", "the study needs sequences with ground truth")
    filter_cfg = plain(cfg.filter, "filter")
    filter_name = str(filter_cfg.get("name", choices.get("filter")))
    budget, runs, start, seed = int(cfg.budget), int(cfg.runs), int(cfg.start), int(cfg.seed)
    key = job_key(name, filter_name, budget) + ("" if cfg.label is None else f"__{cfg.label}")
    settings = {
        "sequence": identity,
        "filter": filter_cfg,
        "cues": plain(cfg.cues, "cues"),
        "observe": plain(cfg.observe, "observe"),
        "body": plain(cfg.body, "body"),
        "metrics": plain(cfg.metrics, "metrics"),
        **{
            k: cfg.get(k)
            for k in ("budget", "runs", "seed", "start", "frames", "init", "init_noise")
        },
        "init_file": None if cfg.init_file is None else str(cfg.init_file),
        "dynamics_scale": float(cfg.dynamics_scale),
    }
    stamp = fingerprint(settings)
    if store.is_done(key, stamp):
        print(f"{key}: done before, skipped")
        store.aggregate()
        return
    measure = metric_settings(settings["metrics"], seed)
    tracker = build_tracker(cfg, choices, spec, seq, budget, runs, start, device)
    stop = None if cfg.frames is None else start + int(cfg.frames)
    bar = tqdm(
        total=(stop or seq.num_frames) - start,
        desc=key,
        unit="frame",
        disable=not bool(cfg.progress),
    )

    def on_frame(frame: Frame, obs: Observation, record: FrameRecord) -> None:
        bar.update()

    try:
        result = tracker.track(seq, runs, seed, start, stop, on_frame, bool(cfg.search_diagnostic))
    finally:
        bar.close()
    truth = seq.ground_truth
    frames = np.arange(start, start + result.joints.shape[1])
    index = [truth.names.index(n) for n in result.names]
    metrics = evaluate(result.joints, truth.joints[frames][:, index], measure)
    search = result.search_diagnostic(tracker.likelihood.settings.sharpness, measure.failure_mm)
    search_values = {} if search is None else search.as_dict()
    hparams = {
        "sequence": name,
        "filter": filter_name,
        "budget": budget,
        "runs": runs,
        "dynamics_scale": float(cfg.dynamics_scale),
    }
    if bool(cfg.tensorboard):
        log_tensorboard(store.root / "tensorboard" / key, result, metrics, hparams, search_values)
    record = {
        "key": key,
        "sequence": name,
        "filter": filter_name,
        "budget": budget,
        "runs": runs,
        "frames": len(frames),
        "particles": tracker.particle_filter.n,
        "seed": seed,
        "label": cfg.label,
        "study": choices.get("study"),
        "device": str(device),
        "threads": torch.get_num_threads(),
        "code_version": code_version(),
        "fingerprint": stamp,
        "settings": settings,
        "metrics": metrics.flat(),
        "search": search_values,
        "fps": result.fps,
        "track_seconds": float(result.seconds.sum()),
        "seconds": time.time() - started,
        "likelihood_calls_per_frame": float(result.calls.mean()),
        "finished": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "joint_names": list(result.names),
    }
    arrays = {
        "estimates": result.joints.astype(np.float32),
        "frames": frames,
        "ess": result.ess,
        "frame_seconds": result.seconds,
        **(
            {"truth_log_l": result.truth_log_l, "estimate_log_l": result.estimate_log_l}
            if search is not None
            else {}
        ),
        **{f"per_joint_{k}": v for k, v in metrics.per_joint.items()},
        **{f"per_frame_{k}": v for k, v in metrics.per_frame.items()},
        **{f"per_run_{k}": v for k, v in metrics.per_run.items()},
    }
    store.write(record, arrays)
    store.aggregate()
    m = metrics.scalars
    print(
        f"{key}: RMSE {m['rmse_mm'].value:.1f} mm [{m['rmse_mm'].lo:.1f}, {m['rmse_mm'].hi:.1f}], "
        f"dispersion {m['dispersion_mm'].value:.1f} mm, failure {m['failure_rate'].value:.1%}, "
        f"bias {m['bias_mm'].value:.1f} mm, {result.fps:.2f} fps"
        + (
            f", search gap {search.search_gap_nats:.1f} nats, cue at fault "
            f"{search.cue_fault_share:.0%}"
            if search is not None
            else ""
        )
    )


if __name__ == "__main__":
    main()
