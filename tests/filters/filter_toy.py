"""A linear-Gaussian toy model with exact answers: Kalman means, the annealed filters' limits.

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


def kalman_means(
    zs: np.ndarray, r_std: np.ndarray = R_STD, q_std: np.ndarray = Q_STD
) -> np.ndarray:
    """Exact posterior means E[x_k | z_1..k] (T, D), per DOF scalar Kalman filter.

    r_std, q_std: the observation and process noise std (D,) assumed (the model's).
    """
    m, p = PRIOR_MEAN.copy(), PRIOR_STD**2
    out = []
    for z in zs:
        p = p + q_std**2
        gain = p / (p + r_std**2)
        m = m + gain * (z - m)
        p = (1.0 - gain) * p
        out.append(m.copy())
    return np.array(out)


def _tempered_update(
    mu: np.ndarray, v: np.ndarray, z: np.ndarray, dofs: np.ndarray, target: float | None
) -> None:
    """Weight the Gaussian cloud N(mu, diag v) on ``dofs`` by the likelihood factor of those
    DOFs raised to beta, in place: beta solves the population survival rate
    (E w)^2 / E w^2 = target for w = prod_d exp(-a_d (x_d - z_d)^2 / 2), a_d = beta / r_d^2,
    or beta = 1 when target is None."""
    r2, vd, delta = R_STD[dofs] ** 2, v[dofs], mu[dofs] - z[dofs]

    def log_rate(beta: float) -> float:
        a = beta / r2
        av = a * vd
        return float(
            np.sum(
                0.5 * np.log1p(2 * av)
                - np.log1p(av)
                - a * delta**2 / (1 + av)
                + a * delta**2 / (1 + 2 * av)
            )
        )

    beta = 1.0
    if target is not None:
        lo, hi = -25.0, 10.0
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if log_rate(math.exp(mid)) > math.log(target):
                lo = mid
            else:
                hi = mid
        beta = math.exp(0.5 * (lo + hi))
    a = beta / r2
    mu[dofs] = mu[dofs] + (z[dofs] - mu[dofs]) * a * vd / (1 + a * vd)
    v[dofs] = vd / (1 + a * vd)


def apf_limit_means(
    zs: np.ndarray, layers: int = 3, target: float = 0.5, adaptive_scale: float | None = None
) -> np.ndarray:
    """APF's means (T, D) as N -> infinity: the cloud stays Gaussian N(mu, diag v).

    Per layer l: v += q^2 0.5^l (the fixed diffusion), or with ``adaptive_scale`` s
    v += q^2 in layer 0 and v += s v after (the adaptive diffusion: s times the
    resampled cloud's own covariance, diagonal here); then the cloud is weighted by
    the whole likelihood tempered for the survival ``target`` (:func:`_tempered_update`).
    Crossover between parts leaves this limit as it is: the cloud is a product over
    the DOFs, and exchanging a part between two independent draws keeps it so.
    """
    mu, v = PRIOR_MEAN.copy(), PRIOR_STD**2
    every = np.arange(D)
    out = []
    for z in zs:
        for layer in range(layers):
            if adaptive_scale is None:
                v = v + Q_STD**2 * 0.5**layer
            else:
                v = v + (Q_STD**2 if layer == 0 else adaptive_scale * v)
            _tempered_update(mu, v, z, every, target)
        out.append(mu.copy())
    return np.array(out)


def partitioned_annealed_limit_means(
    zs: np.ndarray, layers: int = 2, target: float = 0.5
) -> np.ndarray:
    """PARTITIONED ANNEALED's means (T, D) as N -> infinity, the same way: per partition
    and layer l, partition m's variance grows by q^2 0.5^l, then the cloud is weighted by
    partition m's factor, tempered for ``target`` except in the last layer (beta = 1).
    With one layer this is the Kalman filter."""
    mu, v = PRIOR_MEAN.copy(), PRIOR_STD**2
    out = []
    for z in zs:
        for part in PARTITIONS:
            dofs = part.numpy()
            for layer in range(layers):
                v[dofs] = v[dofs] + Q_STD[dofs] ** 2 * 0.5**layer
                _tempered_update(mu, v, z, dofs, None if layer == layers - 1 else target)
        out.append(mu.copy())
    return np.array(out)


def log_likelihood(particles: torch.Tensor, z: Any, partition: int | None) -> torch.Tensor:
    """log N(z; x, diag r^2) (R, N) of particles (R, N, D), over partitions 0..partition."""
    r = torch.as_tensor(R_STD, dtype=particles.dtype, device=particles.device)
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
