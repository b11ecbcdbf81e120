"""The study's criteria against ground truth, with 95 % confidence intervals over runs.

Every function takes the estimates of R independent runs, ``estimates`` (R, T, J, 3),
and the ground truth ``truth`` (T, J, 3), both in metres with the joints in
the same order, and reports millimetres (or shares in [0, 1]).

- accuracy: RMSE of the joint positions over all runs, frames and joints (the
  paper's Fig. 2a), per joint and per frame too; MPJPE (the mean distance) and
  PCK (the share of joints within a distance) beside it;
- dispersion: the spread of the estimate across runs, per joint and frame the
  root mean square distance of the runs to their mean, then averaged (Fig. 2b);
- failure rate: the share of (run, frame, joint) triples whose error exceeds a
  threshold; and the share of runs that lose track for good (their mean joint
  error stays above a threshold from some frame to the end, for at least a
  minimum number of frames);
- bias: the distance of the run-averaged joints to the truth, averaged over
  frames and joints.

The intervals are percentile bootstrap intervals over runs: runs are drawn
with replacement, each draw a weight vector over runs, so that every criterion,
the across-run ones (dispersion, bias) included, is recomputed from weighted
sums without copying the (R, T, J, 3) array per draw. The interval is the
draws' 2.5 and 97.5 percentiles shifted so that the draws' mean falls on the
figure: a resample repeats runs, which shrinks the spread across runs and
adds noise to the run average, so the across-run criteria (dispersion, bias)
are biased under resampling; for the means over runs (RMSE, MPJPE, shares)
the shift is negligible.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CRITERIA = ("rmse_mm", "mpjpe_mm", "pck", "dispersion_mm", "failure_rate", "lost_runs", "bias_mm")
SHARES = ("pck", "failure_rate", "lost_runs")


@dataclass(frozen=True)
class MetricSettings:
    """Thresholds and the interval's settings.

    failure_mm: a joint fails when its error exceeds this; pck_mm: a joint is
    correct within this; lost_mm and lost_min_frames: a run is lost for good
    when its mean joint error exceeds lost_mm on every frame from some frame
    to the end, and that stretch is at least lost_min_frames long (or the
    whole sequence, when it is shorter); bootstrap: draws for the intervals;
    confidence: the interval's coverage.
    """

    failure_mm: float = 100.0
    pck_mm: float = 150.0
    lost_mm: float = 250.0
    lost_min_frames: int = 25
    bootstrap: int = 1000
    confidence: float = 0.95
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("failure_mm", "pck_mm", "lost_mm"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0 mm, got {getattr(self, name)}")
        if self.lost_min_frames < 1 or self.bootstrap < 1:
            raise ValueError("lost_min_frames and bootstrap must be >= 1")
        if not 0 < self.confidence < 1:
            raise ValueError(f"confidence must be in (0, 1), got {self.confidence}")


@dataclass(frozen=True)
class Interval:
    """A figure and its confidence interval [lo, hi]."""

    value: float
    lo: float
    hi: float


@dataclass(frozen=True)
class StudyMetrics:
    """The criteria of one (sequence, filter, budget) cell.

    scalars: criterion -> :class:`Interval` (names in :data:`CRITERIA`);
    per_joint: name -> (J,) array (rmse_mm, dispersion_mm, bias_mm,
    failure_rate); per_frame: name -> (T,) array (rmse_mm, dispersion_mm,
    bias_mm, mean_error_mm); per_run: name -> (R,) array (rmse_mm,
    mpjpe_mm, failure_rate, lost).
    """

    scalars: dict[str, Interval]
    per_joint: dict[str, np.ndarray]
    per_frame: dict[str, np.ndarray]
    per_run: dict[str, np.ndarray]

    def flat(self) -> dict[str, float]:
        """``{criterion: value, criterion_lo: lo, criterion_hi: hi}`` for tables."""
        row: dict[str, float] = {}
        for name, interval in self.scalars.items():
            row[name] = interval.value
            row[f"{name}_lo"] = interval.lo
            row[f"{name}_hi"] = interval.hi
        return row


def lost_for_good(frame_error_mm: np.ndarray, lost_mm: float, min_frames: int) -> np.ndarray:
    """Which runs lose track for good: (R, T) mean joint error per frame -> (R,) bool.

    A run is lost when its error exceeds ``lost_mm`` on every frame from some
    frame to the end and that final stretch lasts at least ``min_frames``
    frames (all T frames when the sequence is shorter).
    """
    failing = frame_error_mm > lost_mm
    # Length of the failing stretch that ends at the last frame.
    tail = np.cumprod(failing[:, ::-1], axis=1).sum(axis=1)
    return tail >= min(min_frames, frame_error_mm.shape[1])


def study_metrics(
    estimates: np.ndarray, truth: np.ndarray, settings: MetricSettings
) -> StudyMetrics:
    """All criteria of R runs against the truth.

    estimates: (R, T, J, 3) metres; truth: (T, J, 3) metres, same joint order.
    """
    _check_shapes(estimates, truth)
    est = np.asarray(estimates, np.float64) * 1e3
    gt = np.asarray(truth, np.float64) * 1e3
    runs = est.shape[0]
    error = np.linalg.norm(est - gt[None], axis=-1)  # (R, T, J)
    frame_error = error.mean(axis=2)  # (R, T)
    lost = lost_for_good(frame_error, settings.lost_mm, settings.lost_min_frames)

    # Per-run sufficient statistics: every criterion is a function of weighted
    # means of these over runs, which is what the bootstrap reweights.
    per_run_sq = (error**2).mean(axis=(1, 2))  # (R,)
    per_run_abs = error.mean(axis=(1, 2))
    per_run_pck = (error <= settings.pck_mm).mean(axis=(1, 2))
    per_run_fail = (error > settings.failure_mm).mean(axis=(1, 2))
    flat_est = est.reshape(runs, -1)  # (R, T*J*3)
    flat_sq = (est**2).sum(axis=-1).reshape(runs, -1)  # (R, T*J)

    weights = np.vstack([np.full((1, runs), 1.0 / runs), _bootstrap_weights(runs, settings)])

    def across_runs(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Dispersion and bias per (draw, frame, joint) for run weights w (B, R)."""
        mean = (w @ flat_est).reshape(len(w), *gt.shape)  # (B, T, J, 3)
        spread = (w @ flat_sq).reshape(len(w), *gt.shape[:2]) - (mean**2).sum(-1)
        return np.sqrt(np.clip(spread, 0.0, None)), np.linalg.norm(mean - gt[None], axis=-1)

    columns = {
        "rmse_mm": np.sqrt(weights @ per_run_sq),
        "mpjpe_mm": weights @ per_run_abs,
        "pck": weights @ per_run_pck,
        "failure_rate": weights @ per_run_fail,
        "lost_runs": weights @ lost.astype(np.float64),
    }
    # Row 0 (the figure itself) per frame and joint, then the draws in chunks.
    point_dispersion, point_bias = (a[0] for a in across_runs(weights[:1]))  # (T, J)
    dispersion, bias = [point_dispersion.mean()[None]], [point_bias.mean()[None]]
    draws = weights[1:]
    for chunk in np.array_split(draws, max(1, len(draws) // 64)):
        d, b = across_runs(chunk)
        dispersion.append(d.mean(axis=(1, 2)))
        bias.append(b.mean(axis=(1, 2)))
    columns["dispersion_mm"] = np.concatenate(dispersion)
    columns["bias_mm"] = np.concatenate(bias)

    alpha = (1.0 - settings.confidence) / 2.0
    scalars = {}
    for name in CRITERIA:
        values = columns[name]
        # Re-centred on the figure: see the module's docstring.
        shift = values[0] - values[1:].mean()
        lo, hi = np.quantile(values[1:], [alpha, 1.0 - alpha]) + shift
        top = 1.0 if name in SHARES else np.inf
        scalars[name] = Interval(
            float(values[0]), float(np.clip(lo, 0, top)), float(np.clip(hi, 0, top))
        )

    return StudyMetrics(
        scalars=scalars,
        per_joint={
            "rmse_mm": np.sqrt((error**2).mean(axis=(0, 1))),
            "dispersion_mm": point_dispersion.mean(axis=0),
            "bias_mm": point_bias.mean(axis=0),
            "failure_rate": (error > settings.failure_mm).mean(axis=(0, 1)),
        },
        per_frame={
            "rmse_mm": np.sqrt((error**2).mean(axis=(0, 2))),
            "dispersion_mm": point_dispersion.mean(axis=1),
            "bias_mm": point_bias.mean(axis=1),
            "mean_error_mm": frame_error.mean(axis=0),
        },
        per_run={
            "rmse_mm": np.sqrt(per_run_sq),
            "mpjpe_mm": per_run_abs,
            "failure_rate": per_run_fail,
            "lost": lost,
        },
    )


def _bootstrap_weights(runs: int, settings: MetricSettings) -> np.ndarray:
    """(B, R) weights: how often each run was drawn in each resample, over R."""
    rng = np.random.default_rng(settings.seed)
    counts = rng.multinomial(runs, np.full(runs, 1.0 / runs), size=settings.bootstrap)
    return counts / runs


def _check_shapes(estimates: np.ndarray, truth: np.ndarray) -> None:
    if estimates.ndim != 4 or estimates.shape[-1] != 3:
        raise ValueError(f"estimates must be (R, T, J, 3), got {estimates.shape}")
    if truth.shape != estimates.shape[1:]:
        raise ValueError(f"truth must be (T, J, 3) = {estimates.shape[1:]}, got {truth.shape}")
