"""The linear-Gaussian toy of filter_toy.py at any dimension, and the QMC-vs-MC statistics.

x_k = x_{k-1} + N(0, diag(q^2)), z_k = x_k + N(0, diag(r^2)) over D independent DOFs,
q and r the 4-D toy's values repeated cyclically, so D = 4 is filter_toy's model.
Partitions are consecutive DOF ranges of given sizes (6/16 for the 22-D body's torso
and members). The likelihood factorises over DOFs, as the body's nearly does.

The statistic: S "seeds" (groups of R runs with their own generators, all run in one
filter of S * R runs), per group the variance over its R runs of the MMSE estimate,
averaged over frames and DOFs; then per group log(var_A / var_B) between two filters.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from filter_toy import PRIOR_STD, Q_STD, R_STD, WIDE

from torchhmc.filters import FILTERS, RandomWalk


@dataclass(frozen=True)
class Toy:
    """The D-DOF toy: q (D,), r (D,) and partition sizes summing to D."""

    sizes: tuple[int, ...]

    @property
    def dim(self) -> int:
        return sum(self.sizes)

    @property
    def q(self) -> np.ndarray:
        return np.resize(Q_STD, self.dim)

    @property
    def r(self) -> np.ndarray:
        return np.resize(R_STD, self.dim)

    @property
    def partitions(self) -> list[torch.Tensor]:
        edges = np.cumsum((0, *self.sizes))
        return [torch.arange(a, b) for a, b in itertools.pairwise(edges)]

    def simulate(self, frames: int, seed: int = 7) -> np.ndarray:
        """Observations z_1..z_T (T, D) of one trajectory from x_0 ~ N(0, 0.5^2)."""
        rng = np.random.default_rng(seed)
        x = PRIOR_STD[0] * rng.standard_normal(self.dim)
        zs = []
        for _ in range(frames):
            x = x + self.q * rng.standard_normal(self.dim)
            zs.append(x + self.r * rng.standard_normal(self.dim))
        return np.array(zs)

    def log_likelihood(
        self, particles: torch.Tensor, z: torch.Tensor, partition: int | None
    ) -> torch.Tensor:
        """log N(z; x, diag r^2) (R, N) of particles (R, N, D), over partitions 0..partition."""
        r = torch.as_tensor(self.r, dtype=particles.dtype, device=particles.device)
        terms = -0.5 * ((particles - z) / r) ** 2 - torch.log(r) - 0.5 * math.log(2 * math.pi)
        if partition is not None:
            terms = terms[..., torch.cat(self.partitions[: partition + 1])]
        return terms.sum(dim=-1)

    def dynamics(self) -> RandomWalk:
        """The random walk, limits far outside the reachable range."""
        d = self.dim
        return RandomWalk(
            torch.tensor(self.q, dtype=torch.float32),
            torch.full((d,), -WIDE),
            torch.full((d,), WIDE),
        )


def group_variances(
    toy: Toy,
    name: str,
    zs: np.ndarray,
    n: int,
    groups: int,
    runs: int,
    stream: int,
    **options: object,
) -> np.ndarray:
    """Per group g of ``runs`` runs and DOF d, the variance over the group's runs of the
    MMSE estimate of d, averaged over frames (groups, D). All groups x runs run in one filter; run
    (g, r) has its own generator seeded from (stream, g, r), so streams never overlap."""
    flt = FILTERS[name](
        toy.dynamics(),
        toy.log_likelihood,
        toy.partitions,
        "multinomial",
        n,
        groups * runs,
        **options,
    )
    gens = [
        torch.Generator().manual_seed(1_000_000 * stream + 1000 * g + r)
        for g in range(groups)
        for r in range(runs)
    ]
    mean = torch.zeros(toy.dim, dtype=torch.float64)
    std = torch.full((toy.dim,), PRIOR_STD[0], dtype=torch.float64)
    state = flt.init(mean, std, gens)
    est = []
    for z in zs:
        state = flt.step(state, torch.tensor(z, dtype=torch.float32), gens)
        est.append(state.mmse().double().numpy())
    mmse = np.array(est).reshape(len(zs), groups, runs, toy.dim)  # (T, G, R, D)
    return mmse.var(axis=2, ddof=1).mean(axis=0)


@dataclass(frozen=True)
class Comparison:
    """Per-group log variance ratios: QMC over MC, and two independent MC twins."""

    qmc: np.ndarray  # (G,) log(var_qmc / var_mc)
    twins: np.ndarray  # (G,) log(var_mc' / var_mc'')

    @property
    def gap(self) -> float:
        """Mean QMC log ratio minus mean twin log ratio (negative: QMC reduces)."""
        return float(self.qmc.mean() - self.twins.mean())

    @property
    def stderr(self) -> float:
        """Standard error of ``gap`` (two independent means)."""
        g = len(self.qmc)
        return float(math.sqrt(self.qmc.var(ddof=1) / g + self.twins.var(ddof=1) / g))

    def summary(self) -> str:
        red = 100 * (1 - np.exp(self.qmc))
        twin = 100 * (1 - np.exp(self.twins))
        return (
            f"reduction {red.mean():.1f} +/- {red.std(ddof=1):.1f} % "
            f"(MC twins {twin.mean():.1f} +/- {twin.std(ddof=1):.1f} %), "
            f"log-ratio gap {self.gap:.3f} +/- {self.stderr:.3f} (z = {self.gap / self.stderr:.1f})"
        )


def compare(
    toy: Toy,
    qmc: str,
    mc: str,
    *,
    n: int,
    frames: int,
    groups: int,
    runs: int,
    sobol_seeds: Sequence[int] = (0,),
    dofs: Sequence[int] | None = None,
) -> Comparison:
    """QMC filter ``qmc`` against its Monte Carlo form ``mc`` at equal N, and two
    independent MC twins, over ``groups`` groups per Sobol scramble in ``sobol_seeds``;
    the variances averaged over ``dofs`` (default all)."""
    pick = list(range(toy.dim)) if dofs is None else list(dofs)
    zs = toy.simulate(frames)
    qmc_ratios, twin_ratios = [], []
    for k, sobol_seed in enumerate(sobol_seeds):
        base = 4 * k
        var_q = group_variances(toy, qmc, zs, n, groups, runs, base, sobol_seed=sobol_seed)
        var_q = var_q[:, pick].mean(axis=1)
        var_mc = [
            group_variances(toy, mc, zs, n, groups, runs, base + i)[:, pick].mean(axis=1)
            for i in (1, 2, 3)
        ]
        qmc_ratios.append(np.log(var_q / var_mc[0]))
        twin_ratios.append(np.log(var_mc[1] / var_mc[2]))
    return Comparison(np.concatenate(qmc_ratios), np.concatenate(twin_ratios))


def kuiper(u: np.ndarray) -> np.ndarray:
    """Kuiper's statistic V = D+ + D- of each column's points against U(0, 1), u (..., n, K)
    -> (..., K). V is invariant under a rotation of the circle (a Cranley-Patterson
    shift), about 1.75 / sqrt(n) for i.i.d. points and O(1 / n) for a stratified set."""
    n = u.shape[-2]
    s = np.sort(u, axis=-2)
    i = np.arange(1, n + 1).reshape(-1, 1)
    return (i / n - s).max(axis=-2) + (s - (i - 1) / n).max(axis=-2)


def wraparound_discrepancy(u: np.ndarray) -> float:
    """Hickernell's wrap-around L2 discrepancy of points u (n, d), shift invariant:
    WD^2 = -(4/3)^d + (1/n^2) sum_ij prod_k (3/2 - |u_ik - u_jk| (1 - |u_ik - u_jk|))."""
    n, d = u.shape
    diff = np.abs(u[:, None, :] - u[None, :, :])
    pair = np.prod(1.5 - diff * (1.0 - diff), axis=2)
    return float(np.sqrt(pair.sum() / n**2 - (4.0 / 3.0) ** d))
