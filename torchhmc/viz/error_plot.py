"""The per-run error picture: joint error per frame and per joint (PNG)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from torchhmc.atomic import atomic_write


def plot_errors(
    path: str | Path, error_mm: np.ndarray, frames: np.ndarray, names: Sequence[str], title: str
) -> Path:
    """Write a two-panel PNG of ``error_mm`` (R, T, J), Euclidean joint errors in mm.

    Left: mean over joints per frame, each run thin and their mean bold;
    right: each joint's mean over runs and frames, as bars. Written atomically.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    error_mm = np.asarray(error_mm, np.float64)
    per_frame = error_mm.mean(axis=2)  # (R, T)
    per_joint = error_mm.mean(axis=(0, 1))  # (J,)
    figure, (left, right) = plt.subplots(
        1, 2, figsize=(12, 4.2), gridspec_kw={"width_ratios": [3, 2]}, constrained_layout=True
    )
    for run in per_frame:
        left.plot(frames, run, color="tab:blue", alpha=0.25, linewidth=0.8)
    left.plot(frames, per_frame.mean(axis=0), color="tab:blue", linewidth=2.0, label="mean of runs")
    left.xaxis.set_major_locator(MaxNLocator(integer=True))
    left.set_xlabel("frame")
    left.set_ylabel("mean joint error (mm)")
    left.set_ylim(bottom=0)
    left.grid(alpha=0.3)
    left.legend(loc="upper left")
    left.set_title(f"{title}: {per_frame.mean():.1f} mm over {error_mm.shape[1]} frames")
    order = np.arange(len(names))
    right.barh(order, per_joint, color="tab:orange")
    right.set_yticks(order, labels=list(names))
    right.invert_yaxis()
    right.set_xlabel("mean error (mm)")
    right.grid(axis="x", alpha=0.3)
    right.set_title("per joint")

    def write(tmp: Path) -> None:
        figure.savefig(tmp, dpi=110, format="png")

    try:
        return atomic_write(path, write)
    finally:
        plt.close(figure)
