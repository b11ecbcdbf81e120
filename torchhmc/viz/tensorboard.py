"""TensorBoard logs of tracking, with one set of tag names for ``torchhmc-track``
runs and ``torchhmc-evaluate`` jobs, so ``tensorboard --logdir outputs`` overlays them.

Per frame (step = the recording's frame index):

- ``joint_error_mm/mean``: mean Euclidean joint error over runs and joints, mm
  (with ground truth);
- ``joint_error_mm/JOINT``: each joint's error, mean over runs, mm;
- ``ess/stageK``: effective sample size of stage K, mean over runs;
- ``likelihood_calls``: likelihood evaluations per run; ``fps``: frames per
  second of that frame, everything included.

Once per run or job: hparams ``filter``, ``budget``, ``sequence``, ``runs``
(and what the app adds), with the metrics ``result/mean_joint_error_mm`` and
``result/fps`` (and what the app adds).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

MEAN_ERROR = "joint_error_mm/mean"
CALLS = "likelihood_calls"
FPS = "fps"
RESULT_ERROR = "result/mean_joint_error_mm"
RESULT_FPS = "result/fps"
#: The hparams both apps log.
HPARAMS = ("filter", "budget", "sequence", "runs")


def joint_error_tag(name: str) -> str:
    """The per-joint error's tag, e.g. ``joint_error_mm/l_wrist``."""
    return f"joint_error_mm/{name}"


def ess_tag(stage: int) -> str:
    return f"ess/stage{stage}"


class TrackingLog:
    """A SummaryWriter in ``folder`` that writes the shared tags."""

    def __init__(self, folder: str | Path) -> None:
        from torch.utils.tensorboard import SummaryWriter

        self.writer = SummaryWriter(str(folder))

    def frame(
        self,
        step: int,
        ess: np.ndarray,
        calls: float,
        seconds: float,
        joint_error_mm: np.ndarray | None = None,
        names: Sequence[str] = (),
    ) -> None:
        """One frame: ess (stages,) mean over runs; calls per run; the frame's
        seconds; joint_error_mm (J,) mean over runs, mm, named by ``names``."""
        if joint_error_mm is not None:
            self.writer.add_scalar(MEAN_ERROR, float(np.mean(joint_error_mm)), step)
            for name, value in zip(names, joint_error_mm, strict=True):
                self.writer.add_scalar(joint_error_tag(name), float(value), step)
        for stage, value in enumerate(np.asarray(ess, np.float64).reshape(-1)):
            self.writer.add_scalar(ess_tag(stage), float(value), step)
        self.writer.add_scalar(CALLS, float(calls), step)
        self.writer.add_scalar(FPS, 1.0 / max(float(seconds), 1e-9), step)

    def scalar(self, tag: str, value: float, step: int) -> None:
        self.writer.add_scalar(tag, float(value), step)

    def hparams(
        self,
        hparams: Mapping[str, Any],
        fps: float,
        mean_joint_error_mm: float | None,
        metrics: Mapping[str, float] | None = None,
    ) -> None:
        """The run's settings (``HPARAMS`` at least) and its results."""
        missing = [k for k in HPARAMS if k not in hparams]
        if missing:
            raise ValueError(f"hparams {missing} missing, every tracking log names {HPARAMS}")
        results = {RESULT_FPS: float(fps), **dict(metrics or {})}
        if mean_joint_error_mm is not None:
            results[RESULT_ERROR] = float(mean_joint_error_mm)
        plain = {
            k: v if isinstance(v, int | float | str | bool) else str(v) for k, v in hparams.items()
        }
        self.writer.add_hparams(plain, results, run_name=".")

    def close(self) -> None:
        self.writer.close()
