"""``torchhmc-evaluate``: the filter comparison study, one Hydra multirun job per cell.

Each job is one (sequence, filter, budget) cell of the study preset's grid. This app
checks the job's options, claims the study folder, opens (or renders) the clip and
turns the config into plain settings (a :class:`torchhmc.evaluate.cell.Cell` and the
tracker's settings per block of runs); :func:`torchhmc.evaluate.cell.run_cell` tracks,
scores and records it, or skips a job done before (the study resumes where it stopped).
"""

from __future__ import annotations

import time
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from torchhmc.apps.common import (
    apply_threads,
    config_options,
    discard_launch_record,
    frame_range,
    group_node,
    group_source,
    hydra_entry,
    plain,
    user_errors_exit,
)
from torchhmc.apps.pipeline import settings_from_config
from torchhmc.atomic import check_name, claim_folder
from torchhmc.body.spec import BodySpec, parse_body_spec
from torchhmc.errors import InputError
from torchhmc.evaluate.cell import run_cell
from torchhmc.evaluate.job_settings import StudyJob
from torchhmc.evaluate.metrics import MetricSettings
from torchhmc.evaluate.progress import job_ended
from torchhmc.evaluate.records import ResultsStore, job_key
from torchhmc.evaluate.sequences import job_inputs, study_sequence
from torchhmc.field_checks import from_mapping
from torchhmc.fingerprint import fingerprint, input_identities
from torchhmc.resources import CONFIG_PACKAGE

SOURCE = "conf/evaluate.yaml"
#: conf/evaluate.yaml's options that StudyJob takes (tracker and metrics are made apart).
JOB_OPTIONS = tuple(
    f.name for f in fields(StudyJob) if f.name not in ("tracker", "metrics", "origin")
)


def study_job(cfg: DictConfig, choices: Any, spec: BodySpec) -> StudyJob:
    """The job's settings from its config, each checked by the settings themselves."""
    options = config_options(cfg, StudyJob, JOB_OPTIONS) | {
        "sequences": plain(cfg.sequences, "sequences")
    }
    tracker = settings_from_config(cfg, choices, spec, SOURCE)
    job = StudyJob(tracker=tracker, **options, origin=SOURCE)
    metrics = plain(cfg.metrics, "metrics")  # the criteria draw from the job's seed
    return replace(
        job, metrics=from_mapping(MetricSettings, metrics, SOURCE, "metrics.", seed=job.seed)
    )


@hydra_entry
@hydra.main(config_path=CONFIG_PACKAGE, config_name="evaluate", version_base="1.3")
@user_errors_exit
def main(cfg: DictConfig) -> None:
    started = time.time()
    choices = HydraConfig.get().runtime.choices
    # Every option is checked (by the settings), and the study folder claimed, before any work.
    apply_threads(cfg, SOURCE)
    spec = parse_body_spec(group_node(cfg, "body"), group_source("body", choices))
    job = study_job(cfg, choices, spec)
    out, data, clips = Path(job.out), job.data, dict(job.sequences)
    filter_cfg = group_node(cfg, "filter")
    filter_name = str(filter_cfg.get("name", choices.get("filter")))
    # the record's file name (a clip or filter name from a user's preset, the label) must
    # stay inside records/: checked before the study folder is claimed
    name = data if data in clips else Path(data).name
    key = job_key(name, filter_name, job.tracker.budget) + (
        "" if job.label is None else f"__{job.label}"
    )
    source = group_source("study", choices)
    check_name(key, source, "job", "a job name")
    # The study folder is used in place and resumed (its jobs add records to it): a new,
    # empty or marked study folder; Hydra's own hydra/ folder for this launch may be there.
    # Checked now; claimed (made and marked) once the job's inputs are checked, or before
    # a clip is rendered into it: a refused job leaves no study marker.
    try:
        claim_folder(out, "study", allowed=("hydra",), check_only=True)
    except InputError:
        discard_launch_record(out)  # what Hydra wrote into a folder not ours
        raise
    mocap = None if job.mocap is None else Path(job.mocap)
    reads = job_inputs(data, clips, mocap, source)  # a clip's entry and files are checked

    def claim() -> ResultsStore:
        return ResultsStore(claim_folder(out, "study", allowed=("hydra",)))

    def rendering(k: int) -> tuple[str, Any, dict[str, Any]]:
        folder = Path(job.sequences_dir)
        return study_sequence(data, clips, folder, spec, source, mocap=mocap, rendering=k)

    store = claim() if data in clips else None  # the clip is rendered inside the study
    _, seq, identity = rendering(0)
    if seq.ground_truth is None:
        raise InputError(seq.path, "ground_truth", "the study needs sequences with ground truth")
    start, stop = frame_range(job.tracker.start, job.frames, seq.num_frames, SOURCE, seq.path)
    seq.check_truth_covers(start, stop)
    store = store or claim()
    groups = {g: group_node(cfg, g) for g in ("filter", "cues", "observe", "body")}
    settings = job.fingerprint_settings(
        identity, {**groups, "metrics": plain(cfg.metrics, "metrics")}, cfg
    )
    # what the job reads, by contents (its settings hold paths): a changed file is refused
    init_file = job.tracker.init_file
    inputs = input_identities(
        {**reads, "init_file": None if init_file is None else Path(init_file)}
    )
    sweep = Path(str(HydraConfig.get().sweep.dir))
    run_cell(
        job.cell(
            (key, name, filter_name),
            (start, stop),
            study=choices.get("study"),
            stamp=fingerprint(settings),
            settings=settings,
            inputs=inputs,
            source=source,
        ),
        store,
        lambda k: seq if k == 0 else rendering(k)[1],
        lambda block_runs: replace(job.tracker, runs=block_runs),
        lambda status: print(
            job_ended(store, sweep, key, status, time.time() - started, job.tensorboard)
        ),
        started,
    )


if __name__ == "__main__":
    main()
