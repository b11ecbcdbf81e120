"""The study's criteria against ground truth, with 95 % confidence intervals over runs.

Every function takes the estimates of R independent runs, ``estimates`` (R, T, J, 3),
and the ground truth ``truth`` (T, J, 3), both in metres with the joints in
the same order, and reports millimetres (or shares in [0, 1]).

- accuracy: RMSE of the joint positions over all runs, frames and joints (the
  paper's Fig. 2a), per joint and per frame too; MPJPE (the mean distance) and
  PCK (the share of joints within a distance) beside it;
- dispersion: the spread of the estimate across runs, per joint and frame the
  sample standard deviation of the runs' positions (sqrt of the trace of their
  covariance, divisor R - 1), then averaged over frames and joints (Fig. 2b);
- failure rate: the share of (run, frame, joint) triples whose error exceeds a
  threshold; and the share of runs that lose track for good (their mean joint
  error stays above a threshold from some frame to the end, for at least a
  minimum number of frames);
- bias: the distance of the estimator's expectation to the truth, root mean
  square over frames and joints, with the noise floor removed (below).

The noise floor of the bias. Per frame and joint, with the runs' mean x̄, the
truth g, the estimator's expectation mu and its covariance Sigma over runs,
E|x̄ - g|^2 = |mu - g|^2 + trace(Sigma) / R: the plain distance of the run
average holds a floor of about dispersion / sqrt(R) even when mu = g (20-34 mm
at 30 runs in the study). trace(Sigma) is estimated without bias by
S^2 = sum_r |x_r - x̄|^2 / (R - 1) (the dispersion squared), so
b^2 = |x̄ - g|^2 - S^2 / R is an unbiased estimate of the squared bias
|mu - g|^2. It is averaged over frames and joints before the square root, which
keeps the mean unbiased (a square root per cell, of a clipped noisy estimate,
would put the floor back) and makes the figures add up: per cell, the runs'
mean squared error sum_r |x_r - g|^2 / R = b^2 + S^2 exactly (as E|x - g|^2 =
|mu - g|^2 + trace(Sigma)). The bias is
sqrt(max(mean b^2, 0)) mm; with R = 1 there is no floor to remove and none is
(dispersion 0, bias the plain distance).

The intervals are percentile bootstrap intervals over runs: runs are drawn
with replacement, each draw a weight vector over runs, so that every criterion,
the across-run ones (dispersion, bias) included, is recomputed from weighted
sums without copying the (R, T, J, 3) array per draw (a draw of R runs is a
sample of R: its dispersion takes the same R - 1 divisor and its bias the same
floor). The interval is the draws' 2.5 and 97.5 percentiles shifted so that
the draws' mean falls on the figure (:func:`bootstrap_interval`): a resample
repeats runs, which shrinks the spread across runs, so the across-run criteria
are biased under resampling; for the means over runs (RMSE, MPJPE, shares)
the shift is negligible. The draws themselves are kept
(:attr:`StudyMetrics.draws`): jobs with the same seed, runs and bootstrap count
draw the same run indices, so the difference of two filters' draws is a paired
bootstrap (torchhmc.evaluate.paired). Coverage is checked by simulation
(tests/evaluate/test_coverage.py, scripts/interval_coverage.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np

from torchhmc.field_checks import check_fields, checked, integer, number

#: The statistics' version, kept in every record: 2 = dispersion with R - 1, the bias with
#: its noise floor removed (RMS over frames and joints), the bootstrap draws kept. A study
#: resumed over records of an older version recomputes their criteria (torchhmc-evaluate).
STATISTICS_VERSION = 2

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

    failure_mm: float = checked(number(above=0), 100.0)
    pck_mm: float = checked(number(above=0), 150.0)
    lost_mm: float = checked(number(above=0), 250.0)
    lost_min_frames: int = checked(integer(minimum=1), 25)
    bootstrap: int = checked(integer(minimum=1), 1000)
    confidence: float = checked(number(above=0, below=1), 0.95)
    seed: int = checked(integer(minimum=0), 0)

    def __post_init__(self) -> None:
        check_fields(self, None, "metrics.")


@dataclass(frozen=True)
class Interval:
    """A figure and its confidence interval [lo, hi]."""

    value: float
    lo: float
    hi: float


def t_quantile(p: float, dof: int) -> float:
    """Student's t quantile by its Cornish-Fisher expansion in 1 / dof (Abramowitz and Stegun
    26.7.5; within 1e-4 of the exact value from 10 degrees of freedom on)."""
    z = NormalDist().inv_cdf(p)
    g1 = (z**3 + z) / 4
    g2 = (5 * z**5 + 16 * z**3 + 3 * z) / 96
    g3 = (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / 384
    g4 = (79 * z**9 + 776 * z**7 + 1482 * z**5 - 1920 * z**3 - 945 * z) / 92160
    return z + g1 / dof + g2 / dof**2 + g3 / dof**3 + g4 / dof**4


def expanded_alpha(confidence: float, runs: int) -> float:
    """The tail share of the expanded percentile interval (Hesterberg 2015) for ``runs``
    resampled units: Phi(-sqrt(n / (n - 1)) t_{n-1}(1 - alpha / 2)). The plain percentile
    interval is a z interval with the divisor-n spread, too narrow at 30 runs (it covers
    about 92 % for a 95 % nominal); this widens it to the t interval's width."""
    alpha = (1.0 - confidence) / 2.0
    if runs < 3:
        return alpha
    t = t_quantile(1.0 - alpha, runs - 1)
    return NormalDist().cdf(-math.sqrt(runs / (runs - 1)) * t)


def bootstrap_interval(
    value: float,
    draws: np.ndarray,
    confidence: float,
    bounds: tuple[float, float] | None = (0.0, np.inf),
    runs: int = 0,
) -> Interval:
    """The percentile interval of ``draws`` (B,), re-centred so their mean falls on ``value``
    (see the module docstring), clipped to ``bounds`` (None: a difference, unbounded);
    expanded for ``runs`` resampled runs (:func:`expanded_alpha`; 0: not expanded)."""
    alpha = expanded_alpha(confidence, runs) if runs else (1.0 - confidence) / 2.0
    shift = value - draws.mean()
    lo, hi = np.quantile(draws, [alpha, 1.0 - alpha]) + shift
    if bounds is not None:
        lo, hi = np.clip([lo, hi], *bounds)
    return Interval(float(value), float(lo), float(hi))


@dataclass(frozen=True)
class PValue:
    """A two-sided p-value; ``normal_tail``: fewer than :data:`TAIL_DRAWS` draws fell beyond
    0, and the tail share came from a normal fit to the draws (their mean and spread)."""

    value: float
    normal_tail: bool = False

    def __str__(self) -> str:
        if self.normal_tail:  # below 1e-8 the normal cdf's doubles no longer resolve the tail
            return (
                "p < 1e-08 (normal tail)"
                if self.value < 1e-8
                else f"p ≈ {self.value:.2g} (normal tail)"
            )
        return f"p = {self.value:.3g}"


#: Below this many draws beyond 0 the empirical tail share is too coarse (1000 draws
#: resolve p down to about 0.005, while Holm over 60 claims needs 0.0008).
TAIL_DRAWS = 5


def bootstrap_p_value(value: float, draws: np.ndarray, runs: int = 0) -> PValue:
    """The two-sided p-value of ``value`` = 0 that inverts :func:`bootstrap_interval`.

    The interval at confidence c excludes 0 exactly when p < 1 - c (up to one draw): with
    the draws re-centred on ``value`` as there, s is the share on the far side of 0, and p
    is the 1 - c whose tail share (:func:`expanded_alpha`, for ``runs``; 0: not expanded,
    p = 2 s) equals s. Where fewer than :data:`TAIL_DRAWS` draws lie beyond 0, s is the
    normal tail Phi(-|value| / sd(draws)) where that is below TAIL_DRAWS / B (for normal
    draws the same s; with the expansion p is then the t-test's), else TAIL_DRAWS / B.
    ``draws`` (B,): the paired draws of a difference.
    """
    centred = draws - draws.mean() + value
    beyond = int(np.sum(centred <= 0.0)) if value >= 0.0 else int(np.sum(centred >= 0.0))
    share, normal = beyond / draws.size, False
    if beyond < TAIL_DRAWS:
        # Past the draws' resolution: the normal fit's tail where it is smaller, never
        # more than the TAIL_DRAWS / B the draws show (skewed draws keep their bound).
        spread = float(draws.std())
        fit = NormalDist().cdf(-abs(value) / spread) if spread > 0 else 0.0
        share, normal = min(fit, TAIL_DRAWS / draws.size), fit < TAIL_DRAWS / draws.size
    if share >= 0.5:
        return PValue(1.0, normal)
    if runs < 3:
        return PValue(min(1.0, 2.0 * share), normal)
    # expanded_alpha falls from 0.5 (c = 0) towards 0 (c = 1): bisect c for the tail share.
    lo, hi = 0.0, 1.0 - 1e-12
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if expanded_alpha(mid, runs) > share else (lo, mid)
    return PValue(1.0 - 0.5 * (lo + hi), normal)


@dataclass(frozen=True)
class StudyMetrics:
    """The criteria of one (sequence, filter, budget) cell.

    scalars: criterion -> :class:`Interval` (names in :data:`CRITERIA`);
    draws: criterion -> (B,) its bootstrap draws, in the unit of the scalar;
    per_joint: name -> (J,) array (rmse_mm, dispersion_mm, bias_mm,
    failure_rate); per_frame: name -> (T,) array (rmse_mm, dispersion_mm,
    bias_mm, mean_error_mm); per_run: name -> (R,) array (rmse_mm,
    mpjpe_mm, failure_rate, lost).
    """

    scalars: dict[str, Interval]
    draws: dict[str, np.ndarray]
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
    weights = np.vstack([np.full((1, runs), 1.0 / runs), bootstrap_weights(runs, settings)])
    columns = {
        "rmse_mm": np.sqrt(weights @ per_run_sq),
        "mpjpe_mm": weights @ per_run_abs,
        "pck": weights @ per_run_pck,
        "failure_rate": weights @ per_run_fail,
        "lost_runs": weights @ lost.astype(np.float64),
    }
    point_dispersion, point_b2, columns["dispersion_mm"], b2 = _across_runs(est, gt, weights)
    # The bias is bootstrapped on the squared scale, where its estimate is unbiased and the
    # re-centring removes what a resample adds (a resample's b^2 is centred on the plain
    # |x̄ - g|^2 of the sample: its own floor correction is for its repeated runs), then
    # the square root of the draws (a monotone map: their percentiles map too).
    b2_draws = b2[1:] + (b2[0] - b2[1:].mean())
    columns["bias_mm"] = np.sqrt(np.clip(np.concatenate([b2[:1], b2_draws]), 0.0, None))
    scalars = _intervals(columns, float(b2[0]), b2_draws, settings, runs)

    return StudyMetrics(
        scalars=scalars,
        draws={name: columns[name][1:] for name in CRITERIA},
        per_joint={
            "rmse_mm": np.sqrt((error**2).mean(axis=(0, 1))),
            "dispersion_mm": point_dispersion.mean(axis=0),
            "bias_mm": root_mean(point_b2, axis=0),
            "failure_rate": (error > settings.failure_mm).mean(axis=(0, 1)),
        },
        per_frame={
            "rmse_mm": np.sqrt((error**2).mean(axis=(0, 2))),
            "dispersion_mm": point_dispersion.mean(axis=1),
            "bias_mm": root_mean(point_b2, axis=1),
            "mean_error_mm": frame_error.mean(axis=0),
        },
        per_run={
            "rmse_mm": np.sqrt(per_run_sq),
            "mpjpe_mm": per_run_abs,
            "failure_rate": per_run_fail,
            "lost": lost,
        },
    )


def _across_runs(
    est: np.ndarray, gt: np.ndarray, weights: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Dispersion and squared bias across runs, mm and mm^2.

    est: (R, T, J, 3) mm; gt: (T, J, 3) mm; weights: (1 + B, R) run weights, row 0 the
    plain mean, then the bootstrap draws. Returns row 0's dispersion and b^2 per frame
    and joint (T, J) each, and per row the dispersion (1 + B,) and b^2 (1 + B,) averaged
    over frames and joints (b^2 with the noise floor removed).
    """
    runs = est.shape[0]
    flat_est = est.reshape(runs, -1)  # (R, T*J*3)
    flat_sq = (est**2).sum(axis=-1).reshape(runs, -1)  # (R, T*J)
    # A resample of R runs is a sample of R: the same unbiased divisor and floor.
    unbiased = runs / (runs - 1) if runs > 1 else 0.0

    def spread(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Dispersion and b^2 per (draw, frame, joint) for run weights w (B, R)."""
        mean = (w @ flat_est).reshape(len(w), *gt.shape)  # (B, T, J, 3)
        second = (w @ flat_sq).reshape(len(w), *gt.shape[:2]) - (mean**2).sum(-1)
        var = np.clip(second, 0.0, None) * unbiased  # S^2, divisor R - 1
        b2 = ((mean - gt[None]) ** 2).sum(-1) - var / runs
        return np.sqrt(var), b2

    # Row 0 (the figure itself) per frame and joint, then the draws in chunks.
    point_dispersion, point_b2 = (a[0] for a in spread(weights[:1]))  # (T, J)
    dispersion, sq_bias = [point_dispersion.mean()[None]], [point_b2.mean()[None]]
    draws = weights[1:]
    for chunk in np.array_split(draws, max(1, len(draws) // 64)):
        d, b2 = spread(chunk)
        dispersion.append(d.mean(axis=(1, 2)))
        sq_bias.append(b2.mean(axis=(1, 2)))
    return point_dispersion, point_b2, np.concatenate(dispersion), np.concatenate(sq_bias)


def _intervals(
    columns: dict[str, np.ndarray],
    b2: float,
    b2_draws: np.ndarray,
    settings: MetricSettings,
    runs: int,
) -> dict[str, Interval]:
    """Each criterion's figure (column row 0) with its bootstrap interval over the draws;
    the bias's from the interval of b^2 (its draws re-centred), then its root."""
    scalars = {}
    for name in CRITERIA:
        if name == "bias_mm":
            sq = bootstrap_interval(b2, b2_draws, settings.confidence, None, runs)
            lo, hi = (math.sqrt(max(v, 0.0)) for v in (sq.lo, sq.hi))
            scalars[name] = Interval(float(columns[name][0]), lo, hi)
            continue
        top = 1.0 if name in SHARES else np.inf
        values = columns[name]
        scalars[name] = bootstrap_interval(
            float(values[0]), values[1:], settings.confidence, (0.0, top), runs
        )
    return scalars


def root_mean(b2: np.ndarray, axis: int | tuple[int, ...] | None = None) -> np.ndarray:
    """sqrt(max(mean b^2, 0)): the bias from squared-bias estimates b^2 (module docstring)."""
    return np.sqrt(np.clip(np.mean(b2, axis=axis), 0.0, None))


def bootstrap_weights(runs: int, settings: MetricSettings) -> np.ndarray:
    """(B, R) weights: how often each run was drawn in each resample, over R. The same
    settings (seed, bootstrap) and R give the same weights: paired draws across jobs."""
    rng = np.random.default_rng(settings.seed)
    counts = rng.multinomial(runs, np.full(runs, 1.0 / runs), size=settings.bootstrap)
    return counts / runs


def _check_shapes(estimates: np.ndarray, truth: np.ndarray) -> None:
    if estimates.ndim != 4 or estimates.shape[-1] != 3:
        raise ValueError(f"estimates must be (R, T, J, 3), got {estimates.shape}")
    if truth.shape != estimates.shape[1:]:
        raise ValueError(f"truth must be (T, J, 3) = {estimates.shape[1:]}, got {truth.shape}")
