"""``torchhmc-evaluate``: the filter comparison study, one Hydra multirun job per cell.

Each job is one (sequence, filter, budget) cell of the study preset's grid:
its R runs go through the filter as one tensor (or ``renderings`` blocks of
runs, each on its own rendering of the clip: torchhmc.evaluate.blocks), the
criteria are computed against the ground truth, and one record lands in
``out/records``; then the table out/results.csv is rewritten from all records.
A job whose record exists is skipped, so a study started again picks up where
it stopped; a record made by an older version of the statistics
(:data:`torchhmc.evaluate.metrics.STATISTICS_VERSION`) with the same settings
has its criteria recomputed from its stored estimates, without tracking again.
"""

from __future__ import annotations

import time
from dataclasses import asdict
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import hydra
import numpy as np
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig
from tqdm import tqdm

from torchhmc.apps.common import (
    MAX_SEED,
    apply_threads,
    discard_launch_record,
    flag,
    frame_range,
    group_node,
    group_source,
    hydra_entry,
    integer,
    number,
    plain,
    text,
    user_errors_exit,
)
from torchhmc.apps.pipeline import device_from_config, search_knobs, settings_from_config
from torchhmc.atomic import check_name, claim_folder, remove_inside
from torchhmc.body.spec import parse_body_spec
from torchhmc.errors import InputError
from torchhmc.evaluate.blocks import block_seed, block_sizes, join_results, join_search
from torchhmc.evaluate.metrics import (
    STATISTICS_VERSION,
    MetricSettings,
    StudyMetrics,
    study_metrics,
)
from torchhmc.evaluate.progress import job_ended
from torchhmc.evaluate.records import (
    SEARCH_COLUMNS,
    ResultsStore,
    code_version,
    job_key,
)
from torchhmc.evaluate.sequences import job_inputs, study_sequence
from torchhmc.fingerprint import fingerprint, input_identities
from torchhmc.observe.observation import Observation
from torchhmc.pipeline.tracker import build_tracker
from torchhmc.pipeline.tracking import FrameRecord, TrackResult, joint_errors_mm
from torchhmc.resources import CONFIG_PACKAGE
from torchhmc.sequence.loader import Frame, MissingImages
from torchhmc.viz.tensorboard import TrackingLog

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


@hydra_entry
@hydra.main(config_path=CONFIG_PACKAGE, config_name="evaluate", version_base="1.3")
@user_errors_exit
def main(cfg: DictConfig) -> None:
    started = time.time()
    choices = HydraConfig.get().runtime.choices
    # Every option is checked, and the study folder claimed, before any work.
    out = text(cfg, "out", SOURCE, "FOLDER for the results")
    if cfg.data is None:
        raise InputError(SOURCE, "data", "no sequence: pick a study= preset or pass data=NAME|DIR")
    apply_threads(cfg, SOURCE)
    data = text(cfg, "data", SOURCE, "a clip's name or a sequence folder")
    budget = integer(cfg, "budget", SOURCE, minimum=1)
    runs = integer(cfg, "runs", SOURCE, minimum=1)
    seed = integer(cfg, "seed", SOURCE, minimum=0, maximum=MAX_SEED)
    renderings = integer(cfg, "renderings", SOURCE, minimum=1)
    if renderings > runs:
        raise InputError(SOURCE, "renderings", f"got {renderings}, expected at most runs={runs}")
    if block_seed(seed, renderings, renderings - 1) > MAX_SEED:
        raise InputError(
            SOURCE,
            "seed",
            f"got {seed} with renderings={renderings}, expected seed * renderings "
            f"<= {MAX_SEED - renderings + 1} (each rendering's runs take seed * renderings + k)",
        )
    start = integer(cfg, "start", SOURCE, minimum=0)
    count = integer(cfg, "frames", SOURCE, minimum=1, optional=True)
    number(cfg, "init_noise", SOURCE, minimum=0.0)
    knobs = search_knobs(cfg, SOURCE)
    dynamics_scale = number(cfg, "dynamics_scale", SOURCE, above=0.0)
    tensorboard, progress, diagnose = (
        flag(cfg, k, SOURCE) for k in ("tensorboard", "progress", "search_diagnostic")
    )
    label = None
    if cfg.get("label") is not None:
        label = check_name(text(cfg, "label", SOURCE, "a name suffix"), SOURCE, "label")
    device = device_from_config(cfg, SOURCE)
    clips = plain(cfg.sequences, "sequences")
    filter_cfg = group_node(cfg, "filter")
    filter_name = str(filter_cfg.get("name", choices.get("filter")))
    # the record's file name (a clip or filter name from a user's preset, the label) must
    # stay inside records/: checked before the study folder is claimed
    name = data if data in clips else Path(data).name
    key = job_key(name, filter_name, budget) + ("" if label is None else f"__{label}")
    check_name(key, group_source("study", choices), "job", "a job name")
    # The study folder is used in place and resumed (its jobs add records to it): a new,
    # empty or marked study folder; Hydra's own hydra/ folder for this launch may be there.
    # Checked now; claimed (made and marked) once the job's inputs are checked, or before
    # a clip is rendered into it: a refused job leaves no study marker.
    try:
        claim_folder(Path(out), "study", allowed=("hydra",), check_only=True)
    except InputError:
        discard_launch_record(Path(out))  # what Hydra wrote into a folder not ours
        raise
    spec = parse_body_spec(group_node(cfg, "body"), group_source("body", choices))
    measure = metric_settings(plain(cfg.metrics, "metrics"), seed)
    mocap = None if cfg.get("mocap") is None else Path(str(cfg.mocap))
    # a clip's entry and recording files are checked here
    reads = job_inputs(data, clips, mocap, group_source("study", choices))

    def claim() -> ResultsStore:
        return ResultsStore(claim_folder(Path(out), "study", allowed=("hydra",)))

    def rendering(k: int) -> tuple[str, Any, dict[str, Any]]:
        return study_sequence(
            data,
            clips,
            Path(str(cfg.sequences_dir)),
            spec,
            group_source("study", choices),
            mocap=mocap,
            rendering=k,
        )

    store = claim() if data in clips else None  # the clip is rendered inside the study
    _, seq, identity = rendering(0)
    if seq.ground_truth is None:
        raise InputError(seq.path, "ground_truth", "the study needs sequences with ground truth")
    start, stop = frame_range(start, count, seq.num_frames, SOURCE, seq.path)
    seq.check_truth_covers(start, stop)
    store = store or claim()
    settings = {
        "sequence": identity,
        "filter": filter_cfg,
        "cues": group_node(cfg, "cues"),
        "observe": group_node(cfg, "observe"),
        "body": group_node(cfg, "body"),
        "metrics": plain(cfg.metrics, "metrics"),
        **{
            k: cfg.get(k)
            for k in ("budget", "runs", "seed", "start", "frames", "init", "init_noise")
        },
        "init_file": None if cfg.init_file is None else str(cfg.init_file),
        "dynamics_scale": dynamics_scale,
        # Only when set: the fingerprints of studies made before renderings stay the same.
        **({"renderings": renderings} if renderings > 1 else {}),
        # Only with init=auto (the one start they change): other studies' fingerprints stay.
        **({"auto_init": asdict(knobs)} if cfg.init == "auto" else {}),
    }
    stamp = fingerprint(settings)
    # what the job reads, by contents (its settings hold paths): a changed file is refused
    inputs = input_identities(
        {**reads, "init_file": None if cfg.init_file is None else Path(str(cfg.init_file))}
    )
    sweep = Path(str(HydraConfig.get().sweep.dir))

    def ended(status: str) -> None:
        print(job_ended(store, sweep, key, status, time.time() - started, tensorboard))

    # one process per job at a time, on any host sharing the folder (records.py)
    with store.job_claim(key, lambda who: print(f"{key}: held by {who}; waiting for it")):
        truth = seq.ground_truth
        if store.is_done(key, stamp, settings, inputs):
            upgraded = (store.read(key) or {}).get("statistics") != STATISTICS_VERSION
            if upgraded:
                upgrade_statistics(store, key, truth.joints, list(truth.names), measure)
                print(f"{key}: done before, its statistics recomputed (v{STATISTICS_VERSION})")
            else:
                print(f"{key}: done before, skipped")
            store.aggregate()
            ended("recomputed" if upgraded else "skipped")
            return
        sizes = block_sizes(runs, renderings)
        # Every rendering first: a clip whose motion changes with the seed is refused before
        # any tracking (each block is scored against the one truth).
        sequences = [seq, *(rendering(k)[1] for k in range(1, renderings))]
        if any(not np.array_equal(s.ground_truth.joints, truth.joints) for s in sequences[1:]):
            raise InputError(
                group_source("study", choices),
                "renderings",
                f"clip {name!r} moves differently in each rendering (a built-in motion drawn "
                "from the seed): expected renderings=1 for it",
            )
        bar = tqdm(total=(stop - start) * renderings, desc=key, unit="frame", disable=not progress)

        missing = MissingImages(seq.rig.names)

        def on_frame(frame: Frame, obs: Observation, record: FrameRecord) -> None:
            missing.add(frame)
            bar.update()

        blocks, searches = [], []
        try:
            for k, (block_runs, block_seq) in enumerate(zip(sizes, sequences, strict=True)):
                tracker = build_tracker(
                    settings_from_config(cfg, choices, spec, budget, block_runs, start, device),
                    block_seq,
                )
                part = tracker.track(
                    block_seq,
                    block_runs,
                    block_seed(seed, renderings, k),
                    start,
                    stop,
                    on_frame,
                    diagnose,
                    fit_check=False,  # the study scores by the truth; its loop time stays
                )
                found = part.search_diagnostic(
                    tracker.likelihood.settings.sharpness, measure.failure_mm
                )
                blocks.append(part)
                searches.append({} if found is None else found.as_dict())
        finally:
            bar.close()
        missing.report(seq.path)
        result = join_results(blocks)
        frames = np.arange(start, start + result.joints.shape[1])
        index = [truth.names.index(n) for n in result.names]
        metrics = study_metrics(result.joints, truth.joints[frames][:, index], measure)
        search_values = join_search(searches, sizes)
        hparams = {
            "sequence": name,
            "filter": filter_name,
            "budget": budget,
            "runs": runs,
            "dynamics_scale": dynamics_scale,
        }
        if tensorboard:
            errors = joint_errors_mm(result.joints, truth.joints[frames], result.names, truth.names)
            log_tensorboard(
                store.root / "tensorboard" / key,
                result,
                metrics,
                hparams,
                frames,
                errors,
                search_values,
            )
        record = {
            "statistics": STATISTICS_VERSION,
            "renderings": renderings,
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
            "inputs": inputs,
            "metrics": metrics.flat(),
            "search": search_values,
            "fps": result.fps,
            "track_seconds": float(result.seconds.sum()),
            "seconds": time.time() - started,
            "likelihood_calls_per_frame": float(result.calls.mean()),
            "missing_images": missing.counts,
            "finished": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "joint_names": list(result.names),
        }
        arrays = {
            "estimates": result.joints.astype(np.float32),
            "frames": frames,
            "ess": result.ess,
            "frame_seconds": result.seconds,
            **(
                {
                    # (T,) with one rendering, (K, T) one row per rendering block otherwise
                    "truth_log_l": blocks[0].truth_log_l
                    if len(blocks) == 1
                    else np.stack([b.truth_log_l for b in blocks]),
                    "estimate_log_l": result.estimate_log_l,
                }
                if search_values
                else {}
            ),
            **metric_arrays(metrics),
        }
        store.write(record, arrays)
        store.aggregate()
        m = metrics.scalars
        print(
            f"{key}: RMSE {m['rmse_mm'].value:.1f} mm "
            f"[{m['rmse_mm'].lo:.1f}, {m['rmse_mm'].hi:.1f}], "
            f"dispersion {m['dispersion_mm'].value:.1f} mm, failure {m['failure_rate'].value:.1%}, "
            f"bias {m['bias_mm'].value:.1f} mm, {result.fps:.2f} fps"
            + (
                f", search gap {search_values['search_gap_nats']:.1f} nats, cue at fault "
                f"{search_values['cue_fault_share']:.0%}"
                if search_values
                else ""
            )
        )
        ended("tracked")


if __name__ == "__main__":
    main()
