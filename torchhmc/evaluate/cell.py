"""One cell of the study: a (sequence, filter, budget) job tracked, scored and recorded.

The study's app (``torchhmc-evaluate``) turns its config into a :class:`Cell` (plain
settings) and a way to build each block's tracker, then calls :func:`run_cell`. Its R
runs go through the filter as one tensor (or ``renderings`` blocks of runs, each on its
own rendering of the clip: torchhmc.evaluate.blocks), the criteria are computed against
the ground truth, and one record lands in the study's ``records/``; then the table
``results.csv`` is rewritten from all records. A job whose record exists is skipped; a
record made by an older version of the statistics
(:data:`torchhmc.evaluate.metrics.STATISTICS_VERSION`) with the same settings has its
criteria recomputed from its stored estimates, without tracking again.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from torchhmc.atomic import remove_inside
from torchhmc.errors import InputError
from torchhmc.evaluate.blocks import block_seed, block_sizes, join_results, join_search
from torchhmc.evaluate.metrics import (
    STATISTICS_VERSION,
    MetricSettings,
    StudyMetrics,
    study_metrics,
)
from torchhmc.evaluate.records import SEARCH_COLUMNS, ResultsStore, code_version
from torchhmc.observe.observation import Observation
from torchhmc.pipeline.settings import TrackerSettings
from torchhmc.pipeline.tracker import build_tracker
from torchhmc.pipeline.tracking import FrameRecord, TrackResult, joint_errors_mm
from torchhmc.sequence.loader import Frame, MissingImages, SequenceFolder
from torchhmc.viz.tensorboard import TrackingLog


@dataclass(frozen=True)
class Cell:
    """One study job, in plain settings.

    key: its record's name; name: the clip's; filter_name, budget, runs, seed; renderings:
    the blocks of runs (each on its own rendering); start, stop: the frames [start, stop);
    dynamics_scale, label (as configured), study (the preset's name), device; diagnose: the search
    diagnostic; tensorboard, progress: a TensorBoard log and a progress bar; measure: the
    criteria's settings; stamp: the fingerprint of ``settings`` (what the record holds);
    inputs: the identities of the files the job reads; source: where the study's clips
    are defined, for errors.
    """

    key: str
    name: str
    filter_name: str
    budget: int
    runs: int
    seed: int
    renderings: int
    start: int
    stop: int
    dynamics_scale: float
    label: Any
    study: str | None
    device: torch.device
    diagnose: bool
    tensorboard: bool
    progress: bool
    measure: MetricSettings
    stamp: str
    settings: dict[str, Any]
    inputs: dict[str, Any]
    source: str


def metric_arrays(metrics: StudyMetrics) -> dict[str, np.ndarray]:
    """A record's arrays made from its metrics: per joint / frame / run figures, draws."""
    return {
        **{f"per_joint_{k}": v for k, v in metrics.per_joint.items()},
        **{f"per_frame_{k}": v for k, v in metrics.per_frame.items()},
        **{f"per_run_{k}": v for k, v in metrics.per_run.items()},
        **{f"draws_{k}": v for k, v in metrics.draws.items()},
    }


def upgrade_statistics(
    store: ResultsStore, key: str, truth: np.ndarray, names: list[str], measure: MetricSettings
) -> None:
    """Recompute the criteria of record ``key`` (made by older statistics, same settings) from
    its stored estimates and the truth (F, J', 3) of its sequence (joints ``names``)."""
    record = store.read(key)
    assert record is not None
    with np.load(store.records_dir / f"{key}.npz") as data:
        arrays = {k: data[k] for k in data.files}
    if "estimates" not in arrays:
        raise InputError(
            store.records_dir / f"{key}.npz",
            "estimates",
            "an archived record (torchhmc.evaluate.archive) made by older statistics, with no "
            "estimates to recompute them from; delete its .json and .npz to redo the job",
        )
    index = [names.index(n) for n in record["joint_names"]]
    estimates = arrays["estimates"].astype(np.float64)
    metrics = study_metrics(estimates, truth[arrays["frames"]][:, index], measure)
    arrays.update(metric_arrays(metrics))
    record.update(metrics=metrics.flat(), statistics=STATISTICS_VERSION)
    store.write(record, arrays)


def log_tensorboard(
    folder: Path,
    result: TrackResult,
    metrics: StudyMetrics,
    hparams: dict[str, Any],
    frames: np.ndarray,
    errors_mm: np.ndarray,
    search: dict[str, float] | None = None,
) -> None:
    """Per frame the tags ``torchhmc-track`` logs too (torchhmc.viz.tensorboard: joint
    error mean and per joint, ESS, likelihood calls, fps) and the study's RMSE,
    dispersion and bias; the final metrics as hparams. errors_mm: (R, T, J)."""
    remove_inside(folder, folder.parents[1])  # what a killed attempt of this job left
    log = TrackingLog(folder)
    try:
        per_joint = errors_mm.mean(axis=0)  # (T, J) over runs
        ess = result.ess.mean(axis=1)  # (T, stages) over runs
        for t, frame in enumerate(int(f) for f in frames):
            log.frame(frame, ess[t], result.calls[t], result.seconds[t], per_joint[t], result.names)
            for name in ("rmse_mm", "dispersion_mm", "bias_mm"):
                log.scalar(f"frame/{name}", metrics.per_frame[name][t], frame)
        log.hparams(
            hparams,
            result.fps,
            float(errors_mm.mean()),
            {f"study/{k}": v.value for k, v in metrics.scalars.items()}
            | {f"study/{k}": search[k] for k in SEARCH_COLUMNS if search and k in search},
        )
    finally:
        log.close()


@dataclass
class _Tracked:
    """The blocks' joined result, its search diagnostic, particles per run and the
    images the frames lacked (per camera)."""

    result: TrackResult
    search: dict[str, float]
    particles: int
    missing: dict[str, int]
    blocks: list[TrackResult]


def run_cell(
    cell: Cell,
    store: ResultsStore,
    rendering: Callable[[int], SequenceFolder],
    tracker_settings: Callable[[int], TrackerSettings],
    ended: Callable[[str], None],
    started: float,
) -> None:
    """Track, score and record ``cell`` into ``store`` (skipped or recomputed when done).

    rendering(k): the clip's k-th rendering (0: the one the app opened); tracker_settings(n):
    the tracker's settings for a block of n runs; ended(status): called once the job is
    over ("tracked", "skipped", "recomputed"); started: the job's start (time.time()).
    Holds the job's claim while it works: one process per job at a time, on any host
    sharing the study folder (records.py).
    """
    with store.job_claim(cell.key, lambda who: print(f"{cell.key}: held by {who}; waiting for it")):
        truth = rendering(0).ground_truth
        if store.is_done(cell.key, cell.stamp, cell.settings, cell.inputs):
            upgraded = (store.read(cell.key) or {}).get("statistics") != STATISTICS_VERSION
            if upgraded:
                upgrade_statistics(store, cell.key, truth.joints, list(truth.names), cell.measure)
                print(f"{cell.key}: done before, its statistics recomputed (v{STATISTICS_VERSION})")
            else:
                print(f"{cell.key}: done before, skipped")
            store.aggregate()
            ended("recomputed" if upgraded else "skipped")
            return
        tracked = _track_blocks(cell, rendering, tracker_settings)
        _record(cell, store, tracked, truth, started)
        ended("tracked")


def _track_blocks(
    cell: Cell,
    rendering: Callable[[int], SequenceFolder],
    tracker_settings: Callable[[int], TrackerSettings],
) -> _Tracked:
    """Every block of runs tracked on its rendering, joined (torchhmc.evaluate.blocks)."""
    sizes = block_sizes(cell.runs, cell.renderings)
    # Every rendering first: a clip whose motion changes with the seed is refused before
    # any tracking (each block is scored against the one truth).
    sequences = [rendering(k) for k in range(cell.renderings)]
    truth = sequences[0].ground_truth
    if any(not np.array_equal(s.ground_truth.joints, truth.joints) for s in sequences[1:]):
        raise InputError(
            cell.source,
            "renderings",
            f"clip {cell.name!r} moves differently in each rendering (a built-in motion drawn "
            "from the seed): expected renderings=1 for it",
        )
    frames = (cell.stop - cell.start) * cell.renderings
    bar = tqdm(total=frames, desc=cell.key, unit="frame", disable=not cell.progress)
    missing = MissingImages(sequences[0].rig.names)

    def on_frame(frame: Frame, obs: Observation, record: FrameRecord) -> None:
        missing.add(frame)
        bar.update()

    blocks: list[TrackResult] = []
    searches: list[dict[str, float]] = []
    try:
        for k, (block_runs, block_seq) in enumerate(zip(sizes, sequences, strict=True)):
            tracker = build_tracker(tracker_settings(block_runs), block_seq)
            part = tracker.track(
                block_seq,
                block_runs,
                block_seed(cell.seed, cell.renderings, k),
                cell.start,
                cell.stop,
                on_frame,
                cell.diagnose,
                fit_check=False,  # the study scores by the truth; its loop time stays
            )
            found = part.search_diagnostic(
                tracker.likelihood.settings.sharpness, cell.measure.failure_mm
            )
            blocks.append(part)
            searches.append({} if found is None else found.as_dict())
    finally:
        bar.close()
    missing.report(sequences[0].path)
    return _Tracked(
        join_results(blocks),
        join_search(searches, sizes),
        tracker.particle_filter.n,
        missing.counts,
        blocks,
    )


def _record(cell: Cell, store: ResultsStore, tracked: _Tracked, truth: Any, started: float) -> None:
    """The job's criteria against ``truth`` (the clip's GroundTruth), its TensorBoard log,
    its record and arrays in the store, the table rewritten, and one line printed."""
    result, search = tracked.result, tracked.search
    frames = np.arange(cell.start, cell.start + result.joints.shape[1])
    index = [truth.names.index(n) for n in result.names]
    metrics = study_metrics(result.joints, truth.joints[frames][:, index], cell.measure)
    if cell.tensorboard:
        hparams = {
            "sequence": cell.name,
            "filter": cell.filter_name,
            "budget": cell.budget,
            "runs": cell.runs,
            "dynamics_scale": cell.dynamics_scale,
        }
        errors = joint_errors_mm(result.joints, truth.joints[frames], result.names, truth.names)
        log_tensorboard(
            store.root / "tensorboard" / cell.key, result, metrics, hparams, frames, errors, search
        )
    record = {
        "statistics": STATISTICS_VERSION,
        "renderings": cell.renderings,
        "key": cell.key,
        "sequence": cell.name,
        "filter": cell.filter_name,
        "budget": cell.budget,
        "runs": cell.runs,
        "frames": len(frames),
        "particles": tracked.particles,
        "seed": cell.seed,
        "label": cell.label,
        "study": cell.study,
        "device": str(cell.device),
        "threads": torch.get_num_threads(),
        "code_version": code_version(),
        "fingerprint": cell.stamp,
        "settings": cell.settings,
        "inputs": cell.inputs,
        "metrics": metrics.flat(),
        "search": search,
        "fps": result.fps,
        "track_seconds": float(result.seconds.sum()),
        "seconds": time.time() - started,
        "likelihood_calls_per_frame": float(result.calls.mean()),
        "missing_images": tracked.missing,
        "finished": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "joint_names": list(result.names),
    }
    arrays = {
        "estimates": result.joints.astype(np.float32),
        "frames": frames,
        "ess": result.ess,
        "frame_seconds": result.seconds,
        **_search_arrays(tracked.blocks, result, search),
        **metric_arrays(metrics),
    }
    store.write(record, arrays)
    store.aggregate()
    _print_line(cell.key, metrics, result.fps, search)


def _search_arrays(
    blocks: Sequence[TrackResult], result: TrackResult, search: dict[str, float]
) -> dict[str, Any]:
    """The search diagnostic's scores, when it ran: the truth's (T,) with one rendering,
    (K, T) one row per rendering block otherwise, and the estimates' (R, T)."""
    if not search:
        return {}
    truth_log_l = (
        blocks[0].truth_log_l if len(blocks) == 1 else np.stack([b.truth_log_l for b in blocks])
    )
    return {"truth_log_l": truth_log_l, "estimate_log_l": result.estimate_log_l}


def _print_line(key: str, metrics: StudyMetrics, fps: float, search: dict[str, float]) -> None:
    m = metrics.scalars
    print(
        f"{key}: RMSE {m['rmse_mm'].value:.1f} mm "
        f"[{m['rmse_mm'].lo:.1f}, {m['rmse_mm'].hi:.1f}], "
        f"dispersion {m['dispersion_mm'].value:.1f} mm, failure {m['failure_rate'].value:.1%}, "
        f"bias {m['bias_mm'].value:.1f} mm, {fps:.2f} fps"
        + (
            f", search gap {search['search_gap_nats']:.1f} nats, cue at fault "
            f"{search['cue_fault_share']:.0%}"
            if search
            else ""
        )
    )
