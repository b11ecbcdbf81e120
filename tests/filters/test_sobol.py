"""Randomised Sobol points: an Owen scramble per run, shifted blocks, lower discrepancy than i.i.d.

The discrepancy is Hickernell's centred L2 discrepancy by its closed form (below), itself
checked against the exact expectation for i.i.d. uniforms, E[CD^2] = ((5/4)^d - (13/12)^d) / n
(from E|x - 1/2| = 1/4, E|x - 1/2|^2 = 1/12, E|x - y| = 1/3 per coordinate). Mutants tried:
one scramble shared by every run (seeds not drawn from the generators) fails
``test_runs_get_independent_scrambles``; plain uniforms in ``blocks`` or ``sequence`` fail
the discrepancy tests at every dimension.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch.quasirandom import SobolEngine

from torchhmc.filters.rng import per_run_seeds
from torchhmc.filters.sobol import RandomisedSobol, block_positions


def l2_star_discrepancy(x: np.ndarray) -> float:
    """Warnock's closed form of the L2-star discrepancy of points x (n, d) in [0, 1)^d.

    D^2 = 3^-d - (2^(1-d) / n) sum_i prod_k (1 - x_ik^2)
          + (1 / n^2) sum_i sum_j prod_k (1 - max(x_ik, x_jk)).
    """
    n, d = x.shape
    term1 = 3.0**-d
    term2 = 2.0 ** (1 - d) / n * np.prod(1.0 - x**2, axis=1).sum()
    pair = np.prod(1.0 - np.maximum(x[:, None, :], x[None, :, :]), axis=2)
    return float(np.sqrt(term1 - term2 + pair.sum() / n**2))


def centred_l2_squared(x: np.ndarray) -> float:
    """Hickernell's squared centred L2 discrepancy of points x (n, d) in [0, 1)^d, a = |x - 1/2|:

    CD^2 = (13/12)^d - (2/n) sum_i prod_k (1 + a_ik/2 - a_ik^2/2)
           + (1/n^2) sum_ij prod_k (1 + a_ik/2 + a_jk/2 - |x_ik - x_jk|/2).
    """
    n, d = x.shape
    a = np.abs(x - 0.5)
    single = np.prod(1.0 + 0.5 * a - 0.5 * a**2, axis=1).sum()
    pair = np.prod(
        1.0 + 0.5 * a[:, None] + 0.5 * a[None] - 0.5 * np.abs(x[:, None] - x[None]), axis=2
    ).sum()
    return float((13 / 12) ** d - 2.0 / n * single + pair / n**2)


def iid_centred_l2_squared(n: int, d: int) -> float:
    """E[CD^2] of n i.i.d. uniform points in d dimensions (the module docstring)."""
    return ((5 / 4) ** d - (13 / 12) ** d) / n


def _gens(seed: int, runs: int) -> list[torch.Generator]:
    return [torch.Generator().manual_seed(1000 * seed + r) for r in range(runs)]


def test_block_positions() -> None:
    parents = torch.tensor([[0, 0, 3, 3, 3, 5], [1, 1, 1, 1, 2, 4]])
    want = torch.tensor([[0, 1, 0, 1, 2, 0], [0, 1, 2, 3, 0, 0]])
    assert torch.equal(block_positions(parents), want)


def test_centred_discrepancy_formula_matches_its_iid_expectation() -> None:
    """The hand formula, averaged over 400 i.i.d. sets, within 4 % of the exact expectation,
    at 6 and 22 dims; one point at the centre (a = 0) has CD^2 = (13/12)^d - 2 + 1 exactly."""
    rng = np.random.default_rng(0)
    for d in (6, 22):
        got = np.mean([centred_l2_squared(rng.random((32, d))) for _ in range(400)])
        assert got == pytest.approx(iid_centred_l2_squared(32, d), rel=0.04)
        assert centred_l2_squared(np.full((1, d), 0.5)) == pytest.approx((13 / 12) ** d - 1.0)


def test_each_block_is_a_shifted_prefix_of_its_runs_scramble() -> None:
    sobol = RandomisedSobol(3, seed=5)
    parents = torch.tensor([[0, 0, 0, 2, 2, 3], [1, 1, 1, 1, 1, 1]])
    u = sobol.blocks(parents, _gens(1, 2))
    base = sobol.base(6)  # (R, 6, 3)
    for r, blocks in ((0, ((0, 3), (3, 2), (5, 1))), (1, ((0, 6),))):
        for start, count in blocks:
            shift = torch.remainder(u[r, start] - base[r, 0], 1.0)
            np.testing.assert_allclose(
                u[r, start : start + count], torch.frac(base[r, :count] + shift), atol=1e-6
            )
    assert ((u > 0) & (u < 1)).all()
    assert not torch.allclose(base[0], base[1])  # two runs, two scrambles


def test_runs_get_independent_scrambles() -> None:
    """Run r's prior points are exactly SobolEngine(d, scramble=True, seed=s_r).draw(n), s_r
    the first draw of run r's generator (plus the salt): the runs' scrambles all differ,
    and the same generators give the same scrambles again."""
    runs, n, d = 6, 16, 5
    sobol = RandomisedSobol(d, seed=0)
    u = sobol.sequence(n, _gens(2, runs))
    seeds = per_run_seeds(_gens(2, runs))
    assert sobol.seeds == seeds and len(set(seeds)) == runs
    for r in range(runs):
        want = SobolEngine(d, scramble=True, seed=seeds[r]).draw(n, dtype=torch.float64)
        np.testing.assert_allclose(u[r], want.clamp(1e-7, 1 - 1e-7), atol=0)
    for a in range(runs):
        for b in range(a + 1, runs):
            assert (u[a] != u[b]).any(dim=-1).all()  # no point shared by two runs
    assert torch.equal(RandomisedSobol(d, seed=0).sequence(n, _gens(2, runs)), u)
    salted = RandomisedSobol(d, seed=1).sequence(n, _gens(2, runs))
    assert not torch.equal(salted, u)  # the salt changes every run's scramble


def test_a_new_start_draws_new_scrambles() -> None:
    """Two prior draws from one source (two frames' generators moved on) are two scrambles."""
    sobol, gens = RandomisedSobol(4), _gens(3, 2)
    first = sobol.sequence(8, gens)
    assert not torch.equal(sobol.sequence(8, gens), first)


DIMS = [(6, 0.3, 0.35), (16, 0.75, 0.8), (22, 0.85, 0.9)]


@pytest.mark.parametrize(("d", "prior_bound", "block_bound"), DIMS, ids=["6d", "16d", "22d"])
def test_scrambled_sobol_beats_iid_uniforms(d: int, prior_bound: float, block_bound: float) -> None:
    """Mean squared centred L2 discrepancy over 24 runs of 64 points, as a ratio to the exact
    i.i.d. expectation: the prior sets (Owen scramble alone) and parents' blocks of 64 children
    (scramble + Cranley-Patterson shift). Measured ratios, prior / blocks: 6-D 0.16 / 0.22,
    16-D 0.59 / 0.67, 22-D 0.77 / 0.83; i.i.d. points: 1 (spread of the mean over 24 sets
    about 0.03 at 22-D); the bound sits between."""
    runs, n = 24, 64
    iid = iid_centred_l2_squared(n, d)
    sobol = RandomisedSobol(d)
    gens = _gens(4, runs)
    prior = sobol.sequence(n, gens).numpy()
    parents = torch.arange(3).repeat_interleave(n).expand(runs, -1)  # 3 parents of 64
    blocks = sobol.blocks(parents, gens, 3).numpy().reshape(runs, 3, n, d)
    r_prior = np.mean([centred_l2_squared(x) for x in prior]) / iid
    r_blocks = np.mean([centred_l2_squared(x) for x in blocks.reshape(-1, n, d)]) / iid
    print(f"\n{d}-D, n = {n}: CD^2 / i.i.d., prior {r_prior:.3f}, blocks {r_blocks:.3f}")
    assert r_prior < prior_bound
    assert r_blocks < block_bound


def test_blocks_have_lower_discrepancy_than_iid() -> None:
    """Mean L2-star discrepancy over many blocks, for block sizes 4, 8, 13 and 32, d = 3."""
    sobol = RandomisedSobol(3, seed=0)
    rng = np.random.default_rng(0)
    counts = [4, 8, 13, 32] * 25
    parents = torch.repeat_interleave(torch.arange(len(counts)), torch.tensor(counts))[None]
    u = sobol.blocks(parents, [torch.Generator().manual_seed(2)])[0].numpy()
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    for size in (4, 8, 13, 32):
        qmc = [
            l2_star_discrepancy(u[s : s + c])
            for s, c in zip(starts, counts, strict=True)
            if c == size
        ]
        iid = [l2_star_discrepancy(rng.random((size, 3))) for _ in range(200)]
        ratio = np.mean(qmc) / np.mean(iid)
        print(f"\nL2-star discrepancy, block of {size}: sobol/iid = {ratio:.3f}")
        # A Cranley-Patterson shift costs the anchored discrepancy of tiny blocks
        # some of its edge; from 8 points on the gain must be clear.
        assert ratio < (0.95 if size < 8 else 0.8)
