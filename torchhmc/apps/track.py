"""``torchhmc-track``: track a sequence with a particle filter and write the run folder."""

from __future__ import annotations

import logging
import sys
from dataclasses import fields
from pathlib import Path
from typing import Any

import hydra
import numpy as np
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig
from tqdm import tqdm

from torchhmc.apps.common import (
    INTERRUPTED_STATUS,
    apply_threads,
    config_options,
    frame_range,
    group_node,
    group_source,
    hydra_entry,
    save_config,
    stop_requests,
    user_errors_exit,
)
from torchhmc.apps.pipeline import settings_from_config
from torchhmc.atomic import PARTIAL, StagedFolder
from torchhmc.body.spec import BodySpec, parse_body_spec
from torchhmc.errors import InputError
from torchhmc.initial_pose.choice import warn_unseen
from torchhmc.observe.observation import Observation
from torchhmc.pipeline.fit_check import FitCheck, fit_check, poor_fit_message
from torchhmc.pipeline.outputs import (
    LiveOutputs,
    write_error_plot,
    write_results,
    write_run_exports,
)
from torchhmc.pipeline.settings import TrackerSettings, TrackRun
from torchhmc.pipeline.tracker import Tracker, build_tracker
from torchhmc.pipeline.tracking import FrameRecord, TrackResult
from torchhmc.resources import CONFIG_PACKAGE
from torchhmc.sequence.loader import Frame, MissingImages, SequenceFolder, open_sequence

BUILTIN_DATA = {"default": "walking"}
log = logging.getLogger("torchhmc")


def resolve_data(data: str, spec: BodySpec) -> SequenceFolder:
    """A sequence folder, or a built-in motion's name synthesised once under outputs/sequences/."""
    path = Path(data)
    if path.is_dir() or path.with_name(path.name + PARTIAL).is_dir():
        return open_sequence(path)  # it names an unfinished DIR.partial beside a missing DIR
    from torchhmc.motion.builtin import BUILTIN_MOTIONS

    motion = BUILTIN_DATA.get(data, data)
    if motion not in BUILTIN_MOTIONS:
        raise InputError(
            data,
            "data",
            f"no such folder, and not a built-in sequence ({['default', *BUILTIN_MOTIONS]})",
        )
    from torchhmc.synth.clips import ClipRequest, render_clip

    # 10 s at 25 fps, clean, trinocular, seed 0: rendered once, then reused
    request = ClipRequest(motion, seconds=10.0, fps=25.0, preset="clean", rig="trinocular")
    return render_clip(request, Path("outputs") / "sequences" / data, spec, progress=True)


SOURCE = "track"
#: conf/track.yaml's options that TrackRun takes (the others are TrackerSettings').
RUN_OPTIONS = tuple(f.name for f in fields(TrackRun) if f.name != "origin")


@hydra_entry
@hydra.main(config_path=CONFIG_PACKAGE, config_name="track", version_base="1.3")
@user_errors_exit
def main(cfg: DictConfig) -> None:
    apply_threads(cfg, "track")
    choices = HydraConfig.get().runtime.choices
    # Every option is checked (by the settings themselves), and the run folder claimed,
    # before any work.
    run = TrackRun(**config_options(cfg, TrackRun, RUN_OPTIONS), origin=SOURCE)
    spec = parse_body_spec(group_node(cfg, "body"), group_source("body", choices))
    settings = settings_from_config(cfg, choices, spec, SOURCE)
    StagedFolder.check(Path(run.out), run.overwrite, kind="track")
    seq = resolve_data(run.data, spec)
    span = frame_range(settings.start, run.frames, seq.num_frames, SOURCE, seq.path)
    seq.check_truth_covers(*span)
    tracker = build_tracker(settings, seq)
    warn_unseen(tracker.model, seq.rig, tracker.prior_mean, seq.path)
    with StagedFolder(Path(run.out), "track", run.overwrite) as staged:
        track_into(staged, cfg, seq, tracker, str(choices.get("filter")), span, settings, run)


def track_into(
    staged: StagedFolder,
    cfg: DictConfig,
    seq: SequenceFolder,
    tracker: Tracker,
    filter_name: str,
    span: tuple[int, int],
    settings: TrackerSettings,
    run: TrackRun,
) -> None:
    """Track frames [span) into the staged run folder and swap it into place; on Ctrl-C
    or SIGTERM, the frames done are kept (metrics.json: partial) and the exit is 130."""
    start, stop = span
    save_config(cfg, staged.path)
    live = LiveOutputs(
        staged.path, tracker.model, seq.rig, seq.fps, seq.ground_truth,
        run.overlay, run.tensorboard, tracker.likelihood.settings,
    )  # fmt: skip
    bar = tqdm(
        total=stop - start, desc=f"track {seq.path.name}", unit="frame", disable=not run.progress
    )
    missing = MissingImages(seq.rig.names)
    # smooth=passes:K tracks the frames again (backwards first), smooth=fit fits them in
    # chunks: a bar of its own, at the frames done
    passes_bar: tqdm | None = None

    def on_pass_frame(done: int, total: int) -> None:
        nonlocal passes_bar
        if passes_bar is None:
            bar.close()  # the forward run is over
            passes_bar = tqdm(
                total=total,
                desc=f"smooth {tracker.smoothing}",
                unit="frame",
                disable=not run.progress,
            )
        passes_bar.update(done - passes_bar.n)

    def on_frame(frame: Frame, obs: Observation, record: FrameRecord) -> None:
        missing.add(frame)
        live(frame, obs, record)
        bar.set_postfix(fps=f"{1.0 / max(record.seconds, 1e-9):.1f}", refresh=False)
        bar.update()

    with stop_requests() as stopped:
        try:
            result = tracker.track(
                seq,
                settings.runs,
                run.seed,
                start,
                stop,
                on_frame,
                run.search_diagnostic,
                should_stop=lambda: bool(stopped),
                on_start=bar.reset,  # the bar's clock and rate start with the first frame
                fit_check=run.fit_check,
                on_pass_frame=on_pass_frame,
            )
        except BaseException:
            live.close(completed=False)  # no overlay of a run that failed
            raise
        finally:
            bar.close()
            if passes_bar is not None:
                passes_bar.close()
        frames = np.arange(start, start + result.joints.shape[1])
        fit, poor = _fit_verdict(result, seq, tracker)
        # a stop asked after the last frame leaves a complete run
        partial = bool(stopped) and len(frames) < stop - start
        record = _run_record(filter_name, settings, run, tracker, seq, partial, missing)
        missing.report(seq.path)
        if stopped:
            record |= {"stopped_by": stopped.name, "frames_asked": stop - start}
        try:
            metrics = _write_outputs(
                staged.path, run.plot, result, frames, record, fit, seq, tracker
            )
            live.finish(
                {
                    "filter": filter_name,
                    "budget": settings.budget,
                    "sequence": seq.path.name,
                    "runs": settings.runs,
                    "seed": run.seed,
                },
                result.fps,
                metrics.get("mean_joint_error_mm"),
            )
        finally:
            live.close()  # the videos end properly, also when the run was stopped early
        out = staged.commit()
    _report(out, frames, stop - start, stopped, metrics, poor, seq)


def _run_record(
    filter_name: str,
    settings: TrackerSettings,
    run: TrackRun,
    tracker: Tracker,
    seq: SequenceFolder,
    partial: bool,
    missing: MissingImages,
) -> dict[str, Any]:
    """What metrics.json records of the run's settings."""
    return {
        "filter": filter_name,
        "budget": settings.budget,
        "particles": tracker.particle_filter.n,
        "sequence": str(seq.path),
        "seed": run.seed,
        "device": str(torch.device(settings.device)),
        "smooth": str(tracker.smoothing),
        "fit_move": tracker.fit_move,
        "fit_move_every": tracker.fit_move_every,
        "partial": partial,
        "missing_images": missing.counts,
    }


def _write_outputs(
    folder: Path,
    plot: bool,
    result: TrackResult,
    frames: np.ndarray,
    record: dict[str, Any],
    fit: FitCheck | None,
    seq: SequenceFolder,
    tracker: Tracker,
) -> dict[str, Any]:
    """The run's results (metrics.json, with ``record``), its error plot (with ``plot``)
    and its exports, into the staged run folder; returns the metrics."""
    metrics = write_results(
        folder,
        result,
        tracker.model,
        frames,
        record,
        tracker.likelihood.settings.sharpness,
        seq.fps,
        fit,
    )
    if plot:
        title = f"{seq.path.name}, {record['filter']}"
        write_error_plot(folder, result, frames, seq.ground_truth, title)
    write_run_exports(folder, result, tracker.model, frames, seq.fps)
    return metrics


def _fit_verdict(
    result: TrackResult, seq: SequenceFolder, tracker: Tracker
) -> tuple[FitCheck | None, str | None]:
    """The fit check of run 0's estimate (None without one) and, for a poor fit, its
    one-line message (logged as a warning; the exit is then 2)."""
    held = getattr(tracker.observer.background, "person_held", None)
    fit = (
        None
        if result.fit_shares is None
        else fit_check(result.fit_shares, seq.rig.names, person_held=held)
    )
    poor = None
    if fit is not None and fit.poor:
        poor = poor_fit_message(fit, tracker.background_source, tracker.fit_move)
        log.warning("%s: %s", seq.path, poor)
    elif fit is not None:
        log.info(
            "fit check: ok (%.0f%% of the foreground unexplained, %.0f%% of the model outside it)",
            100 * fit.unexplained_share,
            100 * fit.outside_share,
        )
    return fit, poor


def _report(
    out: Path,
    frames: np.ndarray,
    asked: int,
    stopped: Any,
    metrics: dict[str, Any],
    poor: str | None,
    seq: SequenceFolder,
) -> None:
    """The run's last words: exit 130 when a stop came (the run kept, complete or partial),
    exit 2 for a poor fit (the run kept and marked), else one line with the figures."""
    if stopped and len(frames) == asked:
        # a stop during smooth=passes:K's later passes or smooth=fit's fit drops them, not the
        # tracked frames
        unsmoothed = metrics.get("smooth", "none") != "none" and "smoothing_seconds" not in metrics
        print(
            f"interrupted ({stopped.name}) after the last frame: the run is complete in {out}"
            + (f", not smoothed ({metrics['smooth']} was stopped)" if unsmoothed else ""),
            file=sys.stderr,
        )
        sys.exit(INTERRUPTED_STATUS)
    if stopped:
        print(
            f"interrupted ({stopped.name}): kept the {len(frames)} of {asked} frames done "
            f"in {out} (metrics.json says partial)",
            file=sys.stderr,
        )
        sys.exit(INTERRUPTED_STATUS)
    error = metrics.get("mean_joint_error_mm")
    if poor is not None:
        # not a silent wrong result: the run is kept, marked, and the exit is 2
        raise InputError(
            seq.path, "fit", f"{poor.removeprefix('fit: ')}; the run is kept in {out} "
            "(metrics.json: fit_check.verdict poor)",
        )  # fmt: skip
    summary = f", mean joint error {error:.1f} mm" if error is not None else ""
    smoothed = metrics.get("smoothed_mean_joint_error_mm")
    if smoothed is not None:
        summary += f" ({metrics['smooth']} smoothed: {smoothed:.1f} mm)"
    if "cue_fault_share" in metrics:
        summary += (
            f" (search gap {metrics['search_gap_nats']:.1f} nats, "
            f"cue at fault in {metrics['cue_fault_share']:.0%} of frames)"
        )
    print(f"tracked {len(frames)} frames at {metrics['fps']:.1f} fps{summary}; outputs in {out}")


if __name__ == "__main__":
    main()
