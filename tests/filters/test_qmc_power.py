"""QMC against Monte Carlo with statistical power, and QRS children traced to Sobol blocks.

Variance tests: the variance over runs of the MMSE estimate (mean over frames and
DOFs) is measured per group of R runs ("seed": every run has its own generator), on
the linear-Gaussian toy of qmc_toy.py at 4-D and at the body's 6, 16 and 22 DOFs.
Per group, log(var_QMC / var_MC) at equal N; beside it, log(var_MC' / var_MC'') of
two independent MC twins (the spread of the statistic when there is no QMC). The
gap between the two means must clear k = 3 standard errors where QMC genuinely
helps (4-D, 6-D). Where the gain is nil or small (16-D and 22-D with 6/16 partitions:
about 0 % for QRS, 3-4 % at z = -3.5 for PARTITIONED QRS; blocks of one to three
children barely stratify 16 coordinates) the test asserts only "no increase" (gap
below +3 standard errors) and prints the figures. Run with ``-s`` to see them.

Measured (reduction = 1 - var_QMC / var_MC, mean +/- sd over groups; z = gap / stderr):
fast 4-D: QRS 20.0 +/- 7.4 % (z = -6.9), PARTITIONED QRS 19.4 +/- 5.9 % (z = -8.3);
fast 22-D: QRS -2.5 +/- 8.0 % (z = 0.6), PARTITIONED QRS -0.5 +/- 6.7 % (z = -1.4).
Slow, 40 groups x 64 runs, one Owen scramble per run (2026-12-16): QRS 20.3 % (z = -11.0)
4-D, 9.5 % (-4.8) 6-D, 0.4 % (0.2) 16-D, 1.1 % (-1.1) 22-D; PARTITIONED QRS 19.8 % (-13.1),
13.2 % (-7.9), 2.6 % (-2.4), 2.2 % (-2.7). (With one scramble shared by every run: QRS
19.0, 7.5, 0.1, 0.3 %; PARTITIONED QRS 21.8, 12.9, 3.7, 2.9 %.) MC twins: -1.8 to 0.7 %
everywhere. With RandomisedSobol.blocks replaced by i.i.d. uniforms every reduction
test fails (z between -0.7 and 0.6 in 4-D and 6-D; checked again with the per-run
scrambles: both 4-D tests and all four block tests fail) and so does the block test; the
"no increase" tests pass, as they must.

Block test: a likelihood that keeps only particle 0 makes every child of the next
frame a child of one parent, so the children's normalised moves Phi((x - parent) / q)
are one randomised Sobol block of N points: per coordinate their Kuiper statistic
(rotation invariant, so blind to the Cranley-Patterson shift) is far below that of
i.i.d. uniforms, as is the prior draw's.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from qmc_toy import Comparison, Toy, compare, kuiper, wraparound_discrepancy

from torchhmc.filters import FILTERS

PAIRS = [("qrs", "condensation"), ("partitioned_qrs", "partitioned")]
#: Standard errors the QMC gap must clear (one-sided; a t with ~38 df: p ~ 0.002).
K = 3.0


def _report(label: str, c: Comparison) -> None:
    print(f"\n{label}: {c.summary()}")


def _assert_twins_calibrated(c: Comparison) -> None:
    """Two MC twins differ by chance alone: their mean log ratio lies within K stderrs of 0."""
    se = c.twins.std(ddof=1) / np.sqrt(len(c.twins))
    assert abs(c.twins.mean()) < K * se


@pytest.mark.parametrize(("qmc", "mc"), PAIRS)
def test_qmc_lowers_the_variance_in_4d(qmc: str, mc: str) -> None:
    """4-D toy (partitions 2/2), N = 100, 8 frames, 20 groups x 64 runs, two Sobol
    scrambles: the QMC log variance ratio must sit K stderrs below the MC twins'. Four
    other trajectories and scramble pairs gave z = -4.4 to -6.6 (not in the suite)."""
    c = compare(Toy((2, 2)), qmc, mc, n=100, frames=8, groups=10, runs=64, sobol_seeds=(0, 1))
    _report(f"4-D {qmc} vs {mc}", c)
    _assert_twins_calibrated(c)
    assert c.gap < -K * c.stderr


@pytest.mark.parametrize(("qmc", "mc"), PAIRS)
def test_qmc_does_not_raise_the_variance_in_22d(qmc: str, mc: str) -> None:
    """22-D toy with the body's 6/16 partitions, N = 100, 4 frames, 10 groups x 24 runs.
    No reduction is expected here (measured 0-2 +/- 3 % at high power, slow test below),
    so only "no increase" is asserted: the gap stays below +K stderrs."""
    c = compare(Toy((6, 16)), qmc, mc, n=100, frames=4, groups=10, runs=24)
    _report(f"22-D (6/16) {qmc} vs {mc}", c)
    _assert_twins_calibrated(c)
    assert c.gap < K * c.stderr


#: (partition sizes, whether a reduction is asserted): 6-D = the torso (3/3 for the
#: partitioned pair), 16-D = the members (8/8), 22-D = the body (6/16).
BODY = [((2, 2), True), ((3, 3), True), ((8, 8), False), ((6, 16), False)]


@pytest.mark.slow
@pytest.mark.parametrize(("sizes", "reduces"), BODY, ids=["4d", "6d", "16d", "22d"])
@pytest.mark.parametrize(("qmc", "mc"), PAIRS)
def test_qmc_variance_with_power_at_body_dimensions(
    qmc: str, mc: str, sizes: tuple[int, ...], reduces: bool
) -> None:
    """40 groups x 64 runs, N = 100, 8 frames, two scrambles: a reduction K stderrs
    clear of the MC twins in 4-D and 6-D; no increase in 16-D and 22-D."""
    toy = Toy(sizes)
    c = compare(toy, qmc, mc, n=100, frames=8, groups=20, runs=64, sobol_seeds=(0, 1))
    _report(f"{toy.dim}-D {sizes} {qmc} vs {mc}", c)
    _assert_twins_calibrated(c)
    if reduces:
        assert c.gap < -K * c.stderr
    else:
        assert c.gap < K * c.stderr


def _keep_particle_zero(particles: torch.Tensor, z: object, partition: int | None) -> torch.Tensor:
    """log-likelihood (R, N): 0 for particle 0, -1e4 for the others (weight exp(-1e4) = 0).
    Partition m returns (m + 1) times that, so PARTITIONED's incremental ratio l_m / l_{m-1}
    keeps particle 0 too."""
    r, n = particles.shape[:2]
    keep = torch.where(torch.arange(n) == 0, 0.0, -1e4).to(particles.dtype).expand(r, n)
    return keep * (1 if partition is None else partition + 1)


def _normalised_moves(name: str, toy: Toy, n: int, runs: int) -> tuple[np.ndarray, np.ndarray]:
    """(prior uniforms (R, n, D), children's uniforms (R, n, K)) of filter ``name``: the
    prior N(0, 1) draw through Phi, and the second frame's children, all of one parent,
    through Phi((x - parent) / q) on the last partition's K DOFs (all D for QRS)."""
    flt = FILTERS[name](
        toy.dynamics(), _keep_particle_zero, toy.partitions, "multinomial", n, runs, sobol_seed=3
    )
    gens = [torch.Generator().manual_seed(500 + r) for r in range(runs)]
    dim = toy.dim
    state = flt.init(torch.zeros(dim, dtype=torch.float64), torch.ones(dim), gens)
    prior = torch.special.ndtr(state.particles.double())
    state = flt.step(state, None, gens)
    parent = state.particles[:, :1].double()  # (R, 1, D): every next child descends from it
    state = flt.step(state, None, gens)
    dofs = toy.partitions[-1] if name == "partitioned_qrs" else torch.arange(dim)
    q = torch.tensor(toy.q)
    moves = (state.particles.double() - parent) / q
    return prior.numpy(), torch.special.ndtr(moves[..., dofs]).numpy()


@pytest.mark.parametrize("sizes", [(2, 2), (6, 16)], ids=["4d", "22d"])
@pytest.mark.parametrize("name", ["qrs", "partitioned_qrs"])
def test_children_of_one_parent_are_a_sobol_block(name: str, sizes: tuple[int, ...]) -> None:
    """N = 64 children of one parent, 8 runs: mean Kuiper statistic per coordinate of the
    normalised moves (and of the prior draw) below 0.4 x that of i.i.d. uniforms (a
    scrambled Sobol prefix of 2^6 points has one point per 1/64 interval in every
    coordinate, so V is about 2/64 under any shift; i.i.d.: about 0.15). In 4-D the
    wrap-around discrepancy of the moved coordinates (4 for QRS, the last partition's 2
    for PARTITIONED QRS) must also be below 0.8 x that of as many i.i.d. coordinates."""
    toy, n, runs = Toy(sizes), 64, 8
    prior, moves = _normalised_moves(name, toy, n, runs)
    iid = np.random.default_rng(0).random((200, n, toy.dim))
    v_iid = float(kuiper(iid).mean())
    v_prior, v_moves = float(kuiper(prior).mean()), float(kuiper(moves).mean())
    print(
        f"\n{name} {toy.dim}-D, N = {n}: Kuiper V, prior {v_prior:.4f}, children {v_moves:.4f},"
        f" i.i.d. {v_iid:.4f}"
    )
    assert v_prior < 0.4 * v_iid
    assert v_moves < 0.4 * v_iid
    if toy.dim == 4:
        wd = np.mean([wraparound_discrepancy(u) for u in moves])
        wd_iid = np.mean([wraparound_discrepancy(u[:, : moves.shape[-1]]) for u in iid[:50]])
        print(f"wrap-around L2 discrepancy: children {wd:.4f}, i.i.d. {wd_iid:.4f}")
        assert wd < 0.8 * wd_iid
