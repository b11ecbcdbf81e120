"""A linear-Gaussian toy model with exact answers: Kalman means and APF's Gaussian limit.

x_k = x_{k-1} + N(0, diag(q^2)), z_k = x_k + N(0, diag(r^2)), D = 4 independent
DOFs; partitions {0, 1} and {2, 3}. The likelihood factorises over DOFs, so
``partition=m`` (the product of the factors of partitions 0..m) is exact for
the partitioned filters. Everything here is plain numpy, independent of torchhmc.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch

from torchhmc.filters import RandomWalk

D = 4
Q_STD = np.array([0.3, 0.2, 0.4, 0.25])
R_STD = np.array([0.3, 0.4, 0.2, 0.5])
PRIOR_MEAN = np.zeros(D)
PRIOR_STD = np.full(D, 0.5)
PARTITIONS = [torch.tensor([0, 1]), torch.tensor([2, 3])]
WIDE = 50.0


def simulate(frames: int, seed: int = 7) -> np.ndarray:
    """Observations z_1..z_T (T, D) of one simulated trajectory."""
    rng = np.random.default_rng(seed)
    x = PRIOR_MEAN + PRIOR_STD * rng.standard_normal(D)
    zs = []
    for _ in range(frames):
        x = x + Q_STD * rng.standard_normal(D)
        zs.append(x + R_STD * rng.standard_normal(D))
    return np.array(zs)


def kalman_means(zs: np.ndarray, r_std: np.ndarray = R_STD) -> np.ndarray:
    """Exact posterior means E[x_k | z_1..k] (T, D), per DOF scalar Kalman filter.

    r_std: the observation noise std (D,) assumed (R_STD: the model's).
    """
    m, p = PRIOR_MEAN.copy(), PRIOR_STD**2
    out = []
    for z in zs:
        p = p + Q_STD**2
        gain = p / (p + r_std**2)
        m = m + gain * (z - m)
        p = (1.0 - gain) * p
        out.append(m.copy())
    return np.array(out)


def apf_limit_means(zs: np.ndarray, layers: int = 3, target: float = 0.5) -> np.ndarray:
    """APF's means (T, D) as N -> infinity: the cloud stays Gaussian N(mu, diag v).

    Per layer l: v += q^2 0.5^l (the diffusion), beta solves the population
    survival rate (E w)^2 / E w^2 = target for w = prod_d exp(-a_d (x_d - z_d)^2 / 2),
    a_d = beta / r_d^2, and the tempered product gives the new mean and variance.
    """
    mu, v = PRIOR_MEAN.copy(), PRIOR_STD**2
    out = []
    for z in zs:
        for layer in range(layers):
            v = v + Q_STD**2 * 0.5**layer
            delta = mu - z

            def log_rate(beta: float, v: np.ndarray = v, delta: np.ndarray = delta) -> float:
                a = beta / R_STD**2
                av = a * v
                return float(
                    np.sum(
                        0.5 * np.log1p(2 * av)
                        - np.log1p(av)
                        - a * delta**2 / (1 + av)
                        + a * delta**2 / (1 + 2 * av)
                    )
                )

            lo, hi = -25.0, 10.0
            for _ in range(200):
                mid = 0.5 * (lo + hi)
                if log_rate(math.exp(mid)) > math.log(target):
                    lo = mid
                else:
                    hi = mid
            a = math.exp(0.5 * (lo + hi)) / R_STD**2
            mu = mu + (z - mu) * a * v / (1 + a * v)
            v = v / (1 + a * v)
        out.append(mu.copy())
    return np.array(out)


def log_likelihood(particles: torch.Tensor, z: Any, partition: int | None) -> torch.Tensor:
    """log N(z; x, diag r^2) (R, N) of particles (R, N, D), over partitions 0..partition."""
    r = torch.as_tensor(R_STD, dtype=particles.dtype)
    terms = -0.5 * ((particles - z) / r) ** 2 - torch.log(r) - 0.5 * math.log(2 * math.pi)
    if partition is not None:
        dofs = torch.cat(PARTITIONS[: partition + 1])
        terms = terms[..., dofs]
    return terms.sum(dim=-1)


def dynamics() -> RandomWalk:
    """The model's random walk, limits far outside the reachable range."""
    return RandomWalk(
        torch.tensor(Q_STD, dtype=torch.float32),
        torch.full((D,), -WIDE),
        torch.full((D,), WIDE),
    )


def generators(seed: int, runs: int) -> list[torch.Generator]:
    """Run r seeded from (seed, r), as the study does."""
    return [torch.Generator().manual_seed(10_000 * seed + r) for r in range(runs)]


def track(flt: Any, zs: np.ndarray, seed: int) -> np.ndarray:
    """MMSE estimates (T, R, D) of filter ``flt`` over the observations zs (T, D)."""
    gens = generators(seed, flt.runs)
    state = flt.init(torch.tensor(PRIOR_MEAN), torch.tensor(PRIOR_STD), gens)
    out = []
    for z in zs:
        state = flt.step(state, torch.tensor(z, dtype=torch.float32), gens)
        out.append(state.mmse().double().numpy())
    return np.array(out)
