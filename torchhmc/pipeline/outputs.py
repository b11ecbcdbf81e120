"""What ``torchhmc-track`` writes to its run folder, frame by frame and at the end.

- estimates.npz: joints (R, T, J, 3) metres, poses (R, T, D), names, dof_names, frames,
  fps, and the subject's body (segment_names, segment_lengths, segment_origins); with
  ``smooth``, smoothed_joints and smoothed_poses beside them (the filtered ones stay)
- estimates.csv: run, frame, joint, x, y, z (metres), the MMSE joints
- diagnostics.npz: ess (T, R, stages), calls (T,), seconds (T,), exponents (APF),
  truth_log_l (T,) and estimate_log_l (R, T) (with ground truth), fit_shares (T, C, 3)
- metrics.json: fps, likelihood_calls_per_frame, mean_joint_error_mm (with ground truth),
  the search diagnostic (cue_fault_share, search_gap_nats; torchhmc.pipeline.search),
  the fit check (fit_check: verdict ok or poor; torchhmc.pipeline.fit_check),
  with ``smooth``: smoothed_mean_joint_error_mm[_per_run], smoothing_ms_per_frame
  (smoothing_likelihood_calls_per_frame for passes:K), ...
- errors.png: joint error per frame and per joint (with ground truth)
- export/: joints.trc, joints.c3d, motion.bvh, joints.json (torchhmc.export); with
  ``smooth``, the same four of the smoothed estimate in export/smoothed/
- tensorboard/: per-frame joint error (mean and per joint), ESS, likelihood calls,
  frames per second, and the run's hparams (torchhmc.viz.tensorboard)
- overlay/CAM.mp4 and overlay/mosaic.mp4: H.264, run 0's estimate and the truth
  drawn over each camera's images, every camera in the mosaic

The per-frame outputs (TensorBoard scalars, overlays) are drawn and encoded on
one thread beside the frame loop (:class:`torchhmc.pipeline.writer.BackgroundWriter`):
in order, a bounded queue, the writer's errors raised as the run's own.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from torchhmc.atomic import atomic_write
from torchhmc.body.geometry import project_cones, stratified_pattern
from torchhmc.body.model import BodyModel
from torchhmc.camera.rig import Rig
from torchhmc.cues.likelihood import CueSettings
from torchhmc.export.run_folder import RunMotion, body_arrays, write_exports
from torchhmc.observe.observation import Observation
from torchhmc.pipeline.fit_check import FitCheck
from torchhmc.pipeline.tracking import FrameRecord, TrackResult, joint_errors_mm
from torchhmc.pipeline.writer import BackgroundWriter
from torchhmc.sequence.format import GroundTruth
from torchhmc.sequence.loader import Frame
from torchhmc.viz.draw import draw_cones
from torchhmc.viz.error_plot import plot_errors
from torchhmc.viz.overlay import (
    ESTIMATE_COLOUR,
    TRUTH_COLOUR,
    caption,
    draw_stick_figure,
    mosaic,
)
from torchhmc.viz.tensorboard import TrackingLog
from torchhmc.viz.video import H264Writer

_WHITE = (255, 255, 255)


#: Frames queued for the overlay writer at most: a few seconds of slack for the
#: writer (a slow frame, a slow disk) without holding many images in memory.
WRITER_DEPTH = 8
#: x264's preset for the overlays: beside the tracker their CPU time is the tracker's
#: loss. On the default walk's mosaic ``ultrafast`` took 4 ms a frame against
#: ``veryfast``'s 15 ms at the same PSNR (43 dB at crf 20), for files 2.7 times as large
#: (17 kB a frame; 2026-12-18, busy 2-core machine).
OVERLAY_PRESET = "ultrafast"


class LiveOutputs:
    """Per-frame outputs: TensorBoard scalars and the overlay videos (H.264), written
    on a thread beside the frame loop (the module docstring).

    truth: the sequence's ground truth or None; its joints are drawn and
    scored where it has the frame. cues: the likelihood's settings, so that the
    cones are drawn as they were scored (their ``placement``). depth: frames
    queued for the writer at most.
    """

    def __init__(
        self,
        out: Path,
        model: BodyModel,
        rig: Rig,
        fps: float,
        truth: GroundTruth | None,
        overlay: bool,
        tensorboard: bool,
        cues: CueSettings,
        depth: int = WRITER_DEPTH,
    ) -> None:
        self.out, self.model, self.rig, self.truth = out, model, rig.to("cpu"), truth
        self.placement = cues.placement
        self.cpu_model = BodyModel.from_spec(model.spec)
        self.names = model.spec.evaluation_joint_names
        self.pattern = stratified_pattern(2, 2)
        self.log = TrackingLog(out / "tensorboard") if tensorboard else None
        self.videos: list[H264Writer] = []
        if overlay:
            names = [*rig.names, "mosaic"]
            self.videos = [
                H264Writer(out / "overlay" / f"{name}.mp4", fps, preset=OVERLAY_PRESET)
                for name in names
            ]
        self._failed = False  # the writer raised its error in finish()
        self._writer: BackgroundWriter[tuple[Frame, FrameRecord]] | None = None
        if self.videos or self.log is not None:
            self._writer = BackgroundWriter(self._write, depth, name="outputs")

    def _truth_joints(self, index: int) -> np.ndarray | None:
        """(J, 3) the truth's evaluation joints at video frame ``index``, or None."""
        truth = self.truth
        if truth is None or index >= len(truth.joints):
            return None
        return truth.joints[index][[truth.names.index(n) for n in self.names]]

    def __call__(self, frame: Frame, obs: Observation, record: FrameRecord) -> None:
        """Hand ``frame``'s outputs to the writer (waits only while its queue is full;
        raises the writer's error if it had one)."""
        if self._writer is not None:
            self._writer.put((frame, record))  # not obs: the writer does not read it

    def _write(self, item: tuple[Frame, FrameRecord]) -> None:
        """The writer's work for one frame: TensorBoard scalars, then the overlays."""
        frame, record = item
        truth = self._truth_joints(record.index)
        errors = None
        if truth is not None:
            errors = joint_errors_mm(
                record.joints.numpy()[:, None], truth[None], self.names, self.names
            )[:, 0]  # (R, J)
        if self.log is not None:
            self.log.frame(
                record.index,
                record.ess.float().mean(dim=0).numpy(),
                record.calls,
                record.seconds,
                None if errors is None else errors.mean(axis=0),
                self.names,
            )
        if self.videos:
            self._draw(frame, record, truth, None if errors is None else float(errors[0].mean()))

    def _draw(
        self, frame: Frame, record: FrameRecord, truth: np.ndarray | None, error: float | None
    ) -> None:
        """Run 0's cones and joints, the truth's stick figure and a caption, per camera."""
        pose = record.poses[0].float()
        kin = self.cpu_model.forward(pose)
        cones = project_cones(
            self.cpu_model,
            kin,
            self.rig,
            self.pattern,
            hidden_parts=False,
            placement=self.placement,
        )
        estimate_px, estimate_depth = self.rig.project(record.joints[0].float())
        truth_px = truth_depth = None
        if truth is not None:
            truth_px, truth_depth = self.rig.project(torch.from_numpy(truth.astype(np.float32)))
        views = []
        for c, (name, (w, h)) in enumerate(zip(self.rig.names, self.rig.image_sizes, strict=True)):
            own = np.ascontiguousarray(frame.images[c, :h, :w])  # the camera's own image
            view = draw_cones(own, cones, c, alpha=0.55)
            lines = [
                (f"{name}  frame {record.index}", _WHITE),
                ("estimate (run 0): cones, red joints", ESTIMATE_COLOUR),
            ]
            if truth_px is not None and truth_depth is not None:
                view = draw_stick_figure(
                    view, truth_px[c].numpy(), truth_depth[c].numpy(), self.names, TRUTH_COLOUR
                )
                lines.append((f"truth: green (error {error:.0f} mm)", TRUTH_COLOUR))
            view = draw_stick_figure(
                view, estimate_px[c].numpy(), estimate_depth[c].numpy(), self.names,
                ESTIMATE_COLOUR, thickness=1,
            )  # fmt: skip
            view = caption(view, lines)
            self.videos[c].write(view)
            views.append(view)
        self.videos[-1].write(mosaic(views))

    def finish(self, hparams: dict[str, Any], fps: float, error_mm: float | None) -> None:
        """Wait for the writer to finish the frames handed over (raising its error, if
        any), then log the run's settings and results as TensorBoard hparams."""
        if self._writer is not None:
            try:
                self._writer.close()
            except BaseException:
                self._failed = True  # close() then drops the videos
                raise
        if self.log is not None:
            self.log.hparams(hparams, fps, error_mm)

    def close(self, completed: bool = True) -> None:
        """Put the videos in place once the writer has written every frame handed over,
        or drop them when the run did not complete (the writer's queue is dropped too).
        The writer's error, if it had one, is raised here and no video is kept."""
        completed = completed and not self._failed
        try:
            if self._writer is not None:
                if completed:
                    self._writer.close()
                else:
                    self._writer.abort()
        except BaseException:
            completed = False
            if self._writer is not None:
                self._writer.abort()  # a second Ctrl-C while waiting: drop the rest
            raise
        finally:
            for video in self.videos:
                if completed:
                    video.close()
                else:
                    video.abort()
            if self.log is not None:
                self.log.close()


def write_results(
    out: Path,
    result: TrackResult,
    model: BodyModel,
    frames: np.ndarray,
    settings: dict[str, Any],
    sharpness: float,
    fps: float,
    fit: FitCheck | None = None,
) -> dict[str, Any]:
    """estimates.npz and .csv, diagnostics.npz and metrics.json; returns the metrics.

    sharpness: the likelihood's, reported beside the search gap; fps: the
    recording's frame rate (kept in estimates.npz for the exports); fit: the fit
    check (metrics.json's ``fit_check``; its per-frame shares in diagnostics.npz)."""
    out.mkdir(parents=True, exist_ok=True)
    smoothed = result.smoothed
    extra_estimates = {}
    if smoothed is not None:
        extra_estimates = {
            "smoothed_joints": smoothed.joints.astype(np.float32),
            "smoothed_poses": smoothed.poses.astype(np.float32),
        }
    _write_npz(
        out / "estimates.npz",
        joints=result.joints.astype(np.float32),
        poses=result.poses.astype(np.float32),
        **extra_estimates,
        names=np.array(result.names),
        dof_names=np.array(model.spec.dof_names),
        frames=frames,
        fps=np.float64(fps),
        **body_arrays(model.spec),
    )
    diagnostics = {"ess": result.ess, "calls": result.calls, "seconds": result.seconds}
    if result.exponents is not None:
        diagnostics["exponents"] = result.exponents
    if result.truth_log_l is not None and result.estimate_log_l is not None:
        diagnostics["truth_log_l"] = result.truth_log_l
        diagnostics["estimate_log_l"] = result.estimate_log_l
    if result.fit_shares is not None:
        diagnostics["fit_shares"] = result.fit_shares
    _write_npz(out / "diagnostics.npz", **diagnostics)
    _write_estimates_csv(out / "estimates.csv", result, frames)
    metrics = _run_metrics(result, frames, settings, sharpness, fit)
    atomic_write(
        out / "metrics.json", lambda tmp: tmp.write_text(json.dumps(metrics, indent=2) + "\n")
    )
    return metrics


def _write_npz(path: Path, **arrays: Any) -> None:
    """``arrays`` into a compressed .npz at ``path``, written whole or not at all."""

    def write(tmp: Path) -> None:
        with tmp.open("wb") as handle:
            np.savez_compressed(handle, **arrays)

    atomic_write(path, write)


def _write_estimates_csv(path: Path, result: TrackResult, frames: np.ndarray) -> None:
    """run, frame, joint, x, y, z (metres) per estimated joint, written whole or not at all."""

    def write(tmp: Path) -> None:
        with tmp.open("w", newline="") as handle:
            rows = csv.writer(handle)
            rows.writerow(["run", "frame", "joint", "x", "y", "z"])
            for r in range(result.joints.shape[0]):
                for t, frame in enumerate(frames):
                    for j, name in enumerate(result.names):
                        x, y, z = result.joints[r, t, j]
                        rows.writerow([r, int(frame), name, f"{x:.5f}", f"{y:.5f}", f"{z:.5f}"])

    atomic_write(path, write)


def _run_metrics(
    result: TrackResult,
    frames: np.ndarray,
    settings: dict[str, Any],
    sharpness: float,
    fit: FitCheck | None,
) -> dict[str, Any]:
    """metrics.json's contents: speed, the settings, the error with ground truth, the fit
    check, the smoothed estimate's figures and the search diagnostic."""
    metrics: dict[str, Any] = {
        "fps": round(result.fps, 3),
        "frames": len(frames),
        "runs": int(result.joints.shape[0]),
        "likelihood_calls_per_frame": int(np.median(result.calls)),
        "loop_seconds": round(result.loop_seconds, 3),
        "warmup_seconds": round(result.warmup_seconds, 3),
        **settings,
    }
    if result.moved is not None:  # fit_move: the share of frames whose cloud it moved
        metrics["fit_move_share_per_run"] = np.round(result.moved.mean(axis=1), 3).tolist()
    if result.error_mm is not None:
        metrics["mean_joint_error_mm"] = round(float(result.error_mm.mean()), 2)
        metrics["mean_joint_error_mm_per_run"] = np.round(result.error_mm.mean(axis=1), 2).tolist()
    if fit is not None:
        metrics["fit_check"] = fit.as_dict()
    smoothed = result.smoothed
    if smoothed is not None:  # beside the filtered estimate, which stays the criterion
        metrics["smooth"] = smoothed.method
        if smoothed.error_mm is not None:
            metrics["smoothed_mean_joint_error_mm"] = round(float(smoothed.error_mm.mean()), 2)
            metrics["smoothed_mean_joint_error_mm_per_run"] = np.round(
                smoothed.error_mm.mean(axis=1, dtype=np.float64), 2
            ).tolist()
        metrics["smoothing_seconds"] = round(smoothed.seconds, 3)
        metrics["smoothing_ms_per_frame"] = round(1e3 * smoothed.seconds / len(frames), 3)
        if smoothed.silhouette_px is not None:  # fit: its cost, filtered and fitted
            filtered_px, fitted_px = np.round(smoothed.silhouette_px, 2).T.tolist()
            metrics["fit_silhouette_px_per_run"] = {"filtered": filtered_px, "fitted": fitted_px}
        if smoothed.likelihood_calls_per_frame:  # passes:K tracks the frames again
            metrics["smoothing_likelihood_calls_per_frame"] = round(
                smoothed.likelihood_calls_per_frame, 1
            )
    search = result.search_diagnostic(sharpness)
    if search is not None:
        metrics.update(search.as_dict())
    return metrics


def write_error_plot(
    out: Path, result: TrackResult, frames: np.ndarray, truth: GroundTruth | None, title: str
) -> Path | None:
    """errors.png: joint error per frame and per joint, when there is ground truth."""
    if truth is None or frames.max() >= len(truth.joints):
        return None
    errors = joint_errors_mm(result.joints, truth.joints[frames], result.names, truth.names)
    return plot_errors(out / "errors.png", errors, frames, result.names, title)


def write_run_exports(
    out: Path, result: TrackResult, model: BodyModel, frames: np.ndarray, fps: float
) -> list[Path]:
    """export/: run 0's estimate as TRC, C3D, BVH and JSON (torchhmc.export); with a
    smoothed estimate, its run 0 in export/smoothed/ as the same four files."""

    def motion(poses: np.ndarray, joints: np.ndarray) -> RunMotion:
        return RunMotion(
            spec=model.spec,
            poses=poses[0].astype(np.float64),
            joints=joints[0].astype(np.float64),
            names=tuple(result.names),
            frames=frames,
            fps=fps,
            run=0,
        )

    written = write_exports(out / "export", motion(result.poses, result.joints))
    if result.smoothed is not None:
        smoothed = result.smoothed
        written += write_exports(
            out / "export" / "smoothed", motion(smoothed.poses, smoothed.joints)
        )
    return written
