"""Resamplers: unbiased offspring counts, and agreement with plain numpy on the same uniforms."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from torchhmc.errors import InputError
from torchhmc.filters import RESAMPLERS, get_resampler
from torchhmc.filters.resampling import (
    multinomial_from_uniforms,
    residual_from_uniforms,
    stratified_from_uniforms,
    systematic_from_uniforms,
)

WEIGHTS = np.array([0.31, 0.002, 0.15, 0.0, 0.2, 0.088, 0.05, 0.2])


def _gens(runs: int, seed: int = 0) -> list[torch.Generator]:
    return [torch.Generator().manual_seed(seed * 100_000 + r) for r in range(runs)]


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("name", list(RESAMPLERS))
def test_expected_offspring_is_n_w(name: str, dtype: torch.dtype) -> None:
    """Mean copies of j over R seeded draws ≈ n_out w_j.

    Tolerance: 5 standard errors. A count's variance is at most the multinomial
    one, n w (1 - w) (residual and stratified are known to reduce it), except
    systematic, whose count is floor or ceil of n w (variance <= 1/4); so
    sqrt(max(n w (1 - w), 1/4) / R) bounds the standard error of every scheme.
    """
    runs, n_out = 4000, 12
    log_w = torch.log(torch.tensor(WEIGHTS, dtype=dtype)).expand(runs, -1)
    idx = get_resampler(name)(log_w, _gens(runs), n_out)
    assert idx.shape == (runs, n_out)
    counts = torch.zeros(runs, len(WEIGHTS), dtype=torch.float64)
    counts.scatter_add_(1, idx, torch.ones_like(idx, dtype=torch.float64))
    mean = counts.mean(dim=0).numpy()
    expected = n_out * WEIGHTS
    se = np.sqrt(np.maximum(expected * (1 - WEIGHTS), 0.25) / runs)
    assert np.all(np.abs(mean - expected) < 5 * se), (mean, expected)
    assert counts[:, 3].sum() == 0  # weight 0 is never drawn


# Plain numpy references, written the textbook way (loops, two pointers).


def np_multinomial(w: np.ndarray, u: np.ndarray) -> np.ndarray:
    cdf = np.cumsum(w)
    cdf /= cdf[-1]
    out = []
    for ui in u:
        j = 0
        while cdf[j] <= ui and j < len(w) - 1:
            j += 1
        out.append(j)
    return np.array(out)


def np_comb(w: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Two-pointer walk of sorted points through the cdf."""
    cdf = np.cumsum(w)
    cdf /= cdf[-1]
    out, j = [], 0
    for p in points:
        while cdf[j] <= p and j < len(w) - 1:
            j += 1
        out.append(j)
    return np.array(out)


def np_residual(w: np.ndarray, u: np.ndarray) -> np.ndarray:
    n = len(u)
    copies = np.floor(n * w).astype(int)
    det = np.repeat(np.arange(len(w)), copies)
    k = len(det)
    resid = n * w - copies
    rest = np_multinomial(resid / resid.sum(), u[k:]) if k < n else np.array([], dtype=int)
    return np.concatenate([det, rest])


def test_same_uniforms_same_indices_as_numpy() -> None:
    rng = np.random.default_rng(3)
    runs, n, n_out = 5, 9, 11
    w = rng.dirichlet(np.ones(n) * 0.7, size=runs)
    log_w = torch.log(torch.tensor(w))
    u = rng.random((runs, n_out))
    u1 = rng.random((runs, 1))
    got = {
        "multinomial": multinomial_from_uniforms(log_w, torch.tensor(u)),
        "stratified": stratified_from_uniforms(log_w, torch.tensor(u)),
        "systematic": systematic_from_uniforms(log_w, torch.tensor(u1), n_out),
        "residual": residual_from_uniforms(log_w, torch.tensor(u)),
    }
    grid = np.arange(n_out)
    for r in range(runs):
        wr = w[r] / w[r].sum()
        want = {
            "multinomial": np_multinomial(wr, u[r]),
            "stratified": np_comb(wr, (grid + u[r]) / n_out),
            "systematic": np_comb(wr, (grid + u1[r, 0]) / n_out),
            "residual": np_residual(wr, u[r]),
        }
        for name, idx in want.items():
            np.testing.assert_array_equal(got[name][r].numpy(), idx, err_msg=name)


def test_runs_are_independent_of_each_other() -> None:
    """Run r's draw depends only on generator r: swapping the other runs changes nothing."""
    log_w = torch.log(torch.tensor(WEIGHTS)).expand(3, -1)
    a = get_resampler("multinomial")(log_w, _gens(3))
    gens = _gens(3)
    b = get_resampler("multinomial")(log_w, [gens[0], torch.Generator().manual_seed(99), gens[2]])
    assert torch.equal(a[0], b[0]) and torch.equal(a[2], b[2])


def test_unknown_resampler_is_an_input_error() -> None:
    with pytest.raises(InputError, match="expected one of"):
        get_resampler("bogus")
