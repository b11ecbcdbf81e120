"""The offline smoother against an exact oracle: a linear-Gaussian random walk, where the
Rauch-Tung-Striebel smoother (the Kalman filter run forward, then backward) gives the
smoothed means and variances exactly. The particle clouds come from the project's own
CONDENSATION filter; the tolerance is one a broken smoother fails. Mutants tried
(2026-12-18, the standardised gap of the runs' mean to the RTS mean, the test's bound
0.1; correct: 0.048 for ffbs, 0.053 for lag:1): forward weights reused 0.62 / 0.52;
the predictive not divided out (the backward kernel not normalised over the previous
frame's particles) 0.19 / 0.17; the density's sign flipped 2.3 / 3.2 (and the
variance ratio 1.40 and 10.8 against the bound |r - 1| < 0.15). Leaving out the final
normalisation changes nothing: the update sums to 1 by construction.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from torchhmc.errors import InputError
from torchhmc.filters.condensation import Condensation
from torchhmc.filters.dynamics import RandomWalk
from torchhmc.filters.partitioned_annealed import PartitionedAnnealed
from torchhmc.filters.rng import seeded_generators
from torchhmc.filters.smoothing import (
    Smoothing,
    Transition,
    filter_transition,
    grid_log_weights,
    parse_smoothing,
    smooth_log_weights,
    weighted_mean,
)

Q = np.array([0.3, 0.5])  # the walk's std per frame
R_OBS = np.array([0.4, 0.6])  # the observation noise's std
FRAMES = 24
PRIOR_STD = np.array([1.0, 1.0])
RUNS, RUN_PARTICLES = 8, 200


def _data(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A walk (T, 2) and its noisy observations (T, 2), x_0 ~ N(0, PRIOR^2 + Q^2)."""
    rng = np.random.default_rng(seed)
    x = np.cumsum(rng.normal(size=(FRAMES, 2)) * Q, axis=0) + rng.normal(size=2) * PRIOR_STD
    return x, x + rng.normal(size=(FRAMES, 2)) * R_OBS


def _kalman(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Filtered means and variances (T, 2) of the diagonal model (each DOF on its own)."""
    m, p = np.zeros(2), PRIOR_STD**2
    means, variances = [], []
    for zt in z:
        p = p + Q**2  # the filter's step moves first, then weighs
        gain = p / (p + R_OBS**2)
        m, p = m + gain * (zt - m), (1.0 - gain) * p
        means.append(m)
        variances.append(p)
    return np.array(means), np.array(variances)


def _rts(mf: np.ndarray, pf: np.ndarray, end: int) -> tuple[np.ndarray, np.ndarray]:
    """RTS smoothed means and variances (end + 1, 2) given frames 0..end."""
    ms, ps = mf[: end + 1].copy(), pf[: end + 1].copy()
    for t in range(end - 1, -1, -1):
        pred = pf[t] + Q**2
        gain = pf[t] / pred
        ms[t] = mf[t] + gain * (ms[t + 1] - mf[t])
        ps[t] = pf[t] + gain**2 * (ps[t + 1] - pred)
    return ms, ps


def _clouds(z: np.ndarray, n: int, runs: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    """CONDENSATION's clouds (T, R, N, 2) and log-weights (T, R, N) on the observations."""
    big = torch.full((2,), 1e3, dtype=torch.float64)
    walk = RandomWalk(torch.tensor(Q), -big, big)
    obs = torch.tensor(z)
    r = torch.tensor(R_OBS)

    def likelihood(particles: torch.Tensor, t: int, partition: int | None) -> torch.Tensor:
        return (-0.5 * ((particles - obs[t]) / r) ** 2).sum(-1)

    pf = Condensation(walk, likelihood, n=n, runs=runs)
    gens = seeded_generators(seed, runs, torch.device("cpu"))
    state = pf.init(torch.zeros(2, dtype=torch.float64), torch.tensor(PRIOR_STD), gens)
    xs, ws = [], []
    for t in range(len(z)):
        state = pf.step(state, t, gens)
        xs.append(state.particles)
        ws.append(state.log_weights)
    return torch.stack(xs), torch.stack(ws)


def _transition() -> Transition:
    big = torch.full((2,), 1e3, dtype=torch.float64)
    return Transition(torch.tensor(Q), -big, big, "clamp")


def _standardised_gap(mean: torch.Tensor, oracle_mean: np.ndarray, oracle_var: np.ndarray) -> float:
    """RMS over frames and DOFs of (the runs' mean of the particle means - oracle mean) /
    oracle std; mean (T, R, 2). The runs' mean shrinks the Monte Carlo error by sqrt(R),
    not a bias: a wrong smoother stands out the more."""
    gap = (mean.numpy().mean(axis=1) - oracle_mean) / np.sqrt(oracle_var)
    return float(np.sqrt((gap**2).mean()))


@pytest.fixture(scope="module")
def toy() -> dict:
    _, z = _data()
    x, log_w = _clouds(z, n=RUN_PARTICLES, runs=RUNS, seed=1)
    mf, pf = _kalman(z)
    return {"z": z, "x": x, "log_w": log_w, "mf": mf, "pf": pf}


def test_ffbs_matches_the_rts_smoother(toy: dict) -> None:
    x, log_w = toy["x"], toy["log_w"]
    ms, ps = _rts(toy["mf"], toy["pf"], FRAMES - 1)
    smoothed = smooth_log_weights(x, log_w, _transition(), Smoothing("ffbs"))
    mean = weighted_mean(x, smoothed)
    var = weighted_mean(x**2, smoothed) - mean**2
    gap = _standardised_gap(mean, ms, ps)
    # the filtered means are far from the smoothed truth: the test can tell them apart
    assert _standardised_gap(weighted_mean(x, log_w), ms, ps) > 0.45
    assert gap < 0.1, gap
    # the spread too: the smoothed variance, averaged over runs and frames, within 15 %
    ratio = var.mean(dim=1).numpy() / ps
    assert abs(float(ratio.mean()) - 1.0) < 0.15, ratio.mean()
    # the weights are normalised
    sums = torch.logsumexp(smoothed, -1)
    assert torch.allclose(sums, torch.zeros(FRAMES, RUNS, dtype=torch.float64))


def test_fixed_lag_matches_the_rts_smoother_on_the_window(toy: dict) -> None:
    x, log_w = toy["x"], toy["log_w"]
    lag = 1
    smoothed = smooth_log_weights(x, log_w, _transition(), Smoothing("lag", lag))
    mean = weighted_mean(x, smoothed)
    oracle_m, oracle_p = np.zeros((FRAMES, 2)), np.zeros((FRAMES, 2))
    for t in range(FRAMES):
        end = min(t + lag, FRAMES - 1)
        ms, ps = _rts(toy["mf"], toy["pf"], end)
        oracle_m[t], oracle_p[t] = ms[t], ps[t]
    assert _standardised_gap(mean, oracle_m, oracle_p) < 0.1
    # the filtered means fail this oracle: the test can tell them apart
    assert _standardised_gap(weighted_mean(x, log_w), oracle_m, oracle_p) > 0.4
    # the last frame is the filtered one
    assert torch.equal(smoothed[-1], log_w[-1].double())


def test_none_returns_the_filtered_weights(toy: dict) -> None:
    out = smooth_log_weights(toy["x"], toy["log_w"], _transition(), Smoothing())
    assert torch.equal(out, toy["log_w"].double())


@pytest.mark.parametrize("mode", ["clamp", "reflect"])
def test_the_transition_density_integrates_to_one_inside_the_limits(mode: str) -> None:
    """1-D: the density over a fine grid of [lower, upper] plus, for clamp, the two
    point masses at the limits, is 1 for starting points near and far from them; and it
    matches a histogram of the filter's own moves (RandomWalk)."""
    std, lower, upper = 0.3, -0.5, 0.7
    transition = Transition(
        torch.tensor([std]),
        torch.tensor([lower]),
        torch.tensor([upper]),
        mode,  # type: ignore[arg-type]
    )
    grid = torch.linspace(lower, upper, 20001, dtype=torch.float64)[1:-1]
    step = float(grid[1] - grid[0])
    starts = torch.tensor([[-0.45], [0.1], [0.65]], dtype=torch.float64)
    dens = transition.log_density(grid[None, :, None], starts[None])[0].exp()  # (G, 3)
    total = dens.sum(0) * step
    if mode == "clamp":
        ends = torch.tensor([[lower], [upper]], dtype=torch.float64)
        total = total + transition.log_density(ends[None], starts[None])[0].exp().sum(0)
    assert torch.allclose(total, torch.ones(3, dtype=torch.float64), atol=2e-3), total
    walk = RandomWalk(torch.tensor([std]), torch.tensor([lower]), torch.tensor([upper]), mode)  # type: ignore[arg-type]
    gens = seeded_generators(0, 1, torch.device("cpu"))
    moved = walk.propagate(torch.full((1, 200_000, 1), 0.55), gens)[0, :, 0].double()
    edges = torch.linspace(lower + 0.05, upper - 0.05, 12, dtype=torch.float64)
    counts = torch.histc(moved, bins=11, min=float(edges[0]), max=float(edges[-1]))
    centres = (edges[1:] + edges[:-1]) / 2
    expected = transition.log_density(centres[None, :, None], torch.tensor([[[0.55]]]))[0, :, 0]
    observed = counts / moved.numel() / float(edges[1] - edges[0])
    assert torch.allclose(observed, expected.exp(), rtol=0.03, atol=0.02), observed


def test_the_smoothers_walk_follows_the_written_rule() -> None:
    """PARTITIONED ANNEALED, 1 layer, scales [0.7, 2.0], a refine stage on DOF 1: the
    variance is sigma^2 mean(s^2) (+ refine^2 mean(s^2)); DOF 3, outside every
    partition, does not move."""
    std = torch.tensor([0.1, 0.2, 0.3, 0.4])
    big = torch.full((4,), 10.0)
    walk = RandomWalk(std, -big, big)
    pf = PartitionedAnnealed(
        walk,
        lambda x, z, m: x.sum(-1),
        partitions=[torch.tensor([0, 1]), torch.tensor([2])],
        n=10,
        layers=1,
        scales=(0.7, 2.0),
        refine_std=torch.tensor([0.0, 0.5, 0.0, 0.0]),
    )
    got = filter_transition(pf).std
    ms = (0.49 + 4.0) / 2  # the mean square of the children's factors over N = 10 children
    want = torch.tensor(
        [0.1 * math.sqrt(ms), math.sqrt((0.04 + 0.25) * ms), 0.3 * math.sqrt(ms), 0.0]
    )
    assert torch.allclose(got, want, atol=1e-6)
    plain = Condensation(walk, lambda x, z, m: x.sum(-1), n=10)
    assert torch.allclose(filter_transition(plain).std, std)


@pytest.mark.parametrize(
    ("value", "want"),
    [
        ("none", "none"),
        ("ffbs", "ffbs"),
        ("lag:5", "lag:5"),
        ("LAG:12", "lag:12"),
        (None, "none"),
        ("passes:2", "passes:2"),
        ("Passes:3", "passes:3"),
        ("fit", "fit:30:0"),
        ("fit:10", "fit:10:0"),
        ("FIT:12:0.5", "fit:12:0.5"),
    ],
)
def test_smooth_values_are_read(value: object, want: str) -> None:
    assert str(parse_smoothing(value, "track")) == want


@pytest.mark.parametrize(
    "value",
    [
        *("lag:0", "lag:", "lag:2.5", "fixed", "ffbs ", 3, True, "lag:-1", "passes:1"),
        *("passes:two", "fit:0", "fit:", "fit:x", "fit:5:-1", "fit:5:nan", "fit:5:1:2"),
    ],
)
def test_bad_smooth_values_are_one_line_errors(value: object) -> None:
    if value == "ffbs ":  # surrounding blanks are forgiven
        assert str(parse_smoothing(value, "track")) == "ffbs"
        return
    with pytest.raises(InputError) as caught:
        parse_smoothing(value, "track")
    message = str(caught.value)
    assert message.startswith("track: smooth: got") and "lag:N" in message and "\n" not in message
    assert "passes:K" in message and "fit[:S[:W]]" in message


def test_the_fast_backward_sum_is_the_exact_one(toy: dict, monkeypatch: pytest.MonkeyPatch) -> None:
    """The matrix-product path against the plain log-sum-exp (FAST_PATH_FLOOR = inf)."""
    import torchhmc.filters.smoothing as smoothing

    frames = slice(0, 8)
    x, log_w = toy["x"][frames], toy["log_w"][frames]
    fast = smooth_log_weights(x, log_w, _transition(), Smoothing("ffbs"))
    monkeypatch.setattr(smoothing, "FAST_PATH_FLOOR", float("inf"))
    exact = smooth_log_weights(x, log_w, _transition(), Smoothing("ffbs"))
    assert torch.allclose(fast.exp(), exact.exp(), atol=1e-12)


def _path_marginals(
    x: np.ndarray, log_l: np.ndarray, q: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The oracle of the passes' smoother: every path through the points x (T, M, D) of
    one run enumerated, its probability prod_t p(y_t | x_t) prod_t N(x_t; x_{t-1}, q^2)
    (the first frame's points equally likely before their likelihood), and the marginals
    (T, M) of the points and the filtering ones (given frames up to t) summed from them."""
    frames, m = log_l.shape
    paths = np.array(np.meshgrid(*[np.arange(m)] * frames, indexing="ij")).reshape(frames, -1).T
    log_p = np.zeros(len(paths))
    for t in range(frames):
        log_p += log_l[t, paths[:, t]]
        if t > 0:
            step = x[t, paths[:, t]] - x[t - 1, paths[:, t - 1]]  # (P, D)
            log_p += (-0.5 * (step / q) ** 2 - np.log(q * math.sqrt(2 * math.pi))).sum(-1)
    smoothed, filtered = np.zeros((frames, m)), np.zeros((frames, m))
    for t in range(frames):
        # given frames up to t: the paths' prefix probabilities, summed over the rest
        prefix = np.zeros(len(paths))
        for u in range(t + 1):
            prefix += log_l[u, paths[:, u]]
            if u > 0:
                step = x[u, paths[:, u]] - x[u - 1, paths[:, u - 1]]
                prefix += (-0.5 * (step / q) ** 2 - np.log(q * math.sqrt(2 * math.pi))).sum(-1)
        # each prefix appears m ** (frames - t - 1) times among the paths: the same factor
        for i in range(m):
            smoothed[t, i] = np.exp(log_p[paths[:, t] == i] - log_p.max()).sum()
            filtered[t, i] = np.exp(prefix[paths[:, t] == i] - prefix.max()).sum()
    return filtered / filtered.sum(1, keepdims=True), smoothed / smoothed.sum(1, keepdims=True)


def test_the_passes_smoother_is_the_point_models_forward_backward_pass() -> None:
    """grid_log_weights and the backward recursion (passes:K) against every path of a
    small hidden Markov model on the passes' points summed by hand: 5 frames, 4 points,
    2 runs, 2 DOFs. Mutants tried (2026-12-25; the largest gap in a marginal): the
    emission left out of the forward recursion 0.72, the previous frame's weights left
    out of it 0.39, passes:K left out of the backward recursion (the grid's filtering
    weights returned) 0.53; correct: below 1e-12."""
    rng = np.random.default_rng(4)
    frames, m, runs = 5, 4, 2
    q = np.array([0.3, 0.5])
    x = np.cumsum(rng.normal(size=(frames, runs, m, 2)) * 0.4, axis=0)
    log_l = rng.normal(size=(frames, runs, m)) * 2.0
    big = torch.full((2,), 1e3, dtype=torch.float64)
    transition = Transition(torch.tensor(q), -big, big, "clamp")
    support, emission = torch.tensor(x), torch.tensor(log_l)
    filtered = grid_log_weights(support, emission, transition)
    smoothed = smooth_log_weights(support, filtered, transition, Smoothing("passes", passes=2))
    for r in range(runs):
        want_filtered, want_smoothed = _path_marginals(x[:, r], log_l[:, r], q)
        np.testing.assert_allclose(filtered[:, r].exp().numpy(), want_filtered, atol=1e-12)
        np.testing.assert_allclose(smoothed[:, r].exp().numpy(), want_smoothed, atol=1e-12)
