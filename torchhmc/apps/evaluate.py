"""``torchhmc-evaluate``: the filter comparison study, one Hydra multirun job per cell.

Each job is one (sequence, filter, budget) cell of the study preset's grid. This app
checks the job's options, claims the study folder, opens (or renders) the clip and
turns the config into plain settings (a :class:`torchhmc.evaluate.cell.Cell` and the
tracker's settings per block of runs); :func:`torchhmc.evaluate.cell.run_cell` tracks,
scores and records it, or skips a job done before (the study resumes where it stopped).
"""

from __future__ import annotations

import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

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
from torchhmc.atomic import check_name, claim_folder
from torchhmc.body.spec import parse_body_spec
from torchhmc.errors import InputError
from torchhmc.evaluate.blocks import block_seed
from torchhmc.evaluate.cell import Cell, run_cell
from torchhmc.evaluate.metrics import (
    MetricSettings,
)
from torchhmc.evaluate.progress import job_ended
from torchhmc.evaluate.records import (
    ResultsStore,
    job_key,
)
from torchhmc.evaluate.sequences import job_inputs, study_sequence
from torchhmc.fingerprint import fingerprint, input_identities
from torchhmc.resources import CONFIG_PACKAGE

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
    cell = Cell(
        key=key,
        name=name,
        filter_name=filter_name,
        budget=budget,
        runs=runs,
        seed=seed,
        renderings=renderings,
        start=start,
        stop=stop,
        dynamics_scale=dynamics_scale,
        label=cfg.label,
        study=choices.get("study"),
        device=device,
        diagnose=diagnose,
        tensorboard=tensorboard,
        progress=progress,
        measure=measure,
        stamp=stamp,
        settings=settings,
        inputs=inputs,
        source=group_source("study", choices),
    )
    run_cell(
        cell,
        store,
        lambda k: seq if k == 0 else rendering(k)[1],
        lambda block_runs: settings_from_config(
            cfg, choices, spec, budget, block_runs, start, device
        ),
        lambda status: print(
            job_ended(store, sweep, key, status, time.time() - started, tensorboard)
        ),
        started,
    )


if __name__ == "__main__":
    main()
