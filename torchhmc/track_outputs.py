"""What ``torchhmc-track`` writes to its run folder, frame by frame and at the end.

- estimates.npz: joints (R, T, J, 3) metres, poses (R, T, D), names, dof_names, frames
- estimates.csv: run, frame, joint, x, y, z (metres), the MMSE joints
- diagnostics.npz: ess (T, R, stages), calls (T,), seconds (T,), exponents (APF),
  truth_log_l (T,) and estimate_log_l (R, T) (with ground truth)
- metrics.json: fps, likelihood_calls_per_frame, mean_joint_error_mm (with ground truth),
  the search diagnostic (cue_fault_share, search_gap_nats; torchhmc.pipeline.search), ...
- tensorboard/: per-frame joint error, ESS, likelihood calls, frames per second
- overlay/CAM.mp4: the run-0 estimate drawn over each camera's images
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from torchhmc.atomic import atomic_write
from torchhmc.body.geometry import project_cones, stratified_pattern
from torchhmc.body.model import BodyModel
from torchhmc.camera.rig import Rig
from torchhmc.observe.observation import Observation
from torchhmc.sequence.loader import Frame
from torchhmc.tracking import FrameRecord, TrackResult
from torchhmc.viz.draw import draw_cones


class LiveOutputs:
    """Per-frame outputs: TensorBoard scalars and the overlay videos."""

    def __init__(
        self,
        out: Path,
        model: BodyModel,
        rig: Rig,
        fps: float,
        truth: Any,
        overlay: bool,
        tensorboard: bool,
    ):
        self.out, self.model, self.rig, self.truth = out, model, rig.to("cpu"), truth
        self.cpu_model = BodyModel.from_spec(model.spec)
        self.pattern = stratified_pattern(2, 2)
        self.writer = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(str(out / "tensorboard"))
        self.videos: list[cv2.VideoWriter] = []
        if overlay:
            (out / "overlay").mkdir(parents=True, exist_ok=True)
            for name, (w, h) in zip(rig.names, rig.image_sizes, strict=True):
                video = cv2.VideoWriter(
                    str(out / "overlay" / f"{name}.mp4"),
                    cv2.VideoWriter_fourcc(*"mp4v"),
                    fps,
                    (w, h),
                )
                self.videos.append(video)

    def __call__(self, frame: Frame, obs: Observation, record: FrameRecord) -> None:
        if self.writer is not None:
            step = record.index
            if self.truth is not None:
                names = self.model.spec.evaluation_joint_names
                index = [self.truth.names.index(n) for n in names]
                error = np.linalg.norm(
                    record.joints.numpy() - self.truth.joints[record.index][index], axis=-1
                )
                self.writer.add_scalar("joint_error_mm/mean", float(error.mean() * 1e3), step)
            ess = record.ess.float()
            for stage in range(ess.shape[1]):
                self.writer.add_scalar(f"ess/stage{stage}", float(ess[:, stage].mean()), step)
            self.writer.add_scalar("likelihood_calls", record.calls, step)
            self.writer.add_scalar("fps", 1.0 / max(record.seconds, 1e-9), step)
        if self.videos:
            pose = record.poses[0].float()
            kin = self.cpu_model.forward(pose)
            cones = project_cones(self.cpu_model, kin, self.rig, self.pattern, hidden_parts=False)
            for c, video in enumerate(self.videos):
                video.write(draw_cones(frame.images[c], cones, c, alpha=0.55))

    def close(self) -> None:
        for video in self.videos:
            video.release()
        if self.writer is not None:
            self.writer.close()


def write_results(
    out: Path,
    result: TrackResult,
    model: BodyModel,
    frames: np.ndarray,
    settings: dict[str, Any],
    sharpness: float,
) -> dict[str, Any]:
    """estimates.npz and .csv, diagnostics.npz and metrics.json; returns the metrics.

    sharpness: the likelihood's, reported beside the search gap."""
    out.mkdir(parents=True, exist_ok=True)

    def npz(path: Path, **arrays: Any) -> None:
        def write(tmp: Path) -> None:
            with tmp.open("wb") as handle:
                np.savez_compressed(handle, **arrays)

        atomic_write(path, write)

    npz(
        out / "estimates.npz",
        joints=result.joints.astype(np.float32),
        poses=result.poses.astype(np.float32),
        names=np.array(result.names),
        dof_names=np.array(model.spec.dof_names),
        frames=frames,
    )
    diagnostics = {"ess": result.ess, "calls": result.calls, "seconds": result.seconds}
    if result.exponents is not None:
        diagnostics["exponents"] = result.exponents
    if result.truth_log_l is not None and result.estimate_log_l is not None:
        diagnostics["truth_log_l"] = result.truth_log_l
        diagnostics["estimate_log_l"] = result.estimate_log_l
    npz(out / "diagnostics.npz", **diagnostics)

    def write_csv(tmp: Path) -> None:
        with tmp.open("w", newline="") as handle:
            rows = csv.writer(handle)
            rows.writerow(["run", "frame", "joint", "x", "y", "z"])
            for r in range(result.joints.shape[0]):
                for t, frame in enumerate(frames):
                    for j, name in enumerate(result.names):
                        x, y, z = result.joints[r, t, j]
                        rows.writerow([r, int(frame), name, f"{x:.5f}", f"{y:.5f}", f"{z:.5f}"])

    atomic_write(out / "estimates.csv", write_csv)
    metrics: dict[str, Any] = {
        "fps": round(result.fps, 3),
        "frames": len(frames),
        "runs": int(result.joints.shape[0]),
        "likelihood_calls_per_frame": int(np.median(result.calls)),
        **settings,
    }
    if result.error_mm is not None:
        metrics["mean_joint_error_mm"] = round(float(result.error_mm.mean()), 2)
        metrics["mean_joint_error_mm_per_run"] = np.round(result.error_mm.mean(axis=1), 2).tolist()
    search = result.search_diagnostic(sharpness)
    if search is not None:
        metrics.update(search.as_dict())
    atomic_write(
        out / "metrics.json", lambda tmp: tmp.write_text(json.dumps(metrics, indent=2) + "\n")
    )
    return metrics
