"""The annealing moves: the tempering step every annealed search shares, and the moves
of Deutscher and Reid's annealed particle filter beyond a fixed random walk.

- **Tempering** (:func:`temper`): a layer's log-likelihoods (R, N) raised to the
  exponent beta (R,) found by bisection (:func:`find_exponent`) so that a given
  share of the particles survives (:func:`survival_rate`). The one annealing
  step of APF, PARTITIONED ANNEALED (on a partition's likelihood increment) and
  the automatic initialisation (:mod:`torchhmc.initial_pose.auto_search`); their moves
  are the one random walk, :meth:`torchhmc.filters.dynamics.RandomWalk.move`.
- **Adaptive diffusion** ("soft partitioning"): a layer's children are moved by
  Gaussian noise whose covariance is ``scale`` times the covariance of the
  layer's resampled particles, so the DOFs that the images already pin down
  (a narrow spread) move little and the ones they leave open move far, with no
  partition given by hand; correlations between DOFs are kept (a full matrix).
- **Crossover**: a share of the children take the DOFs of one body part (a
  subtree: an arm, a leg) from another resampled particle, exploiting that limbs
  are nearly independent given the torso: a good arm of one particle meets a
  good leg of another.

The last two are pure functions of the particles and of given random numbers; the
filter (:class:`~torchhmc.filters.annealed.APF`) draws those numbers from the
per-run generators.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch

from torchhmc.filters.resampling import gather_particles


def survival_rate(log_weights: torch.Tensor) -> torch.Tensor:
    """(sum w)^2 / (N sum w^2) (...,) of unnormalised log-weights (..., N), in (0, 1]."""
    n = log_weights.shape[-1]
    return torch.exp(
        2.0 * torch.logsumexp(log_weights, dim=-1)
        - torch.logsumexp(2.0 * log_weights, dim=-1)
        - math.log(n)
    )


def find_exponent(
    log_l: torch.Tensor,
    target: float = 0.5,
    log_beta_range: tuple[float, float] = (-25.0, 10.0),
    iterations: int = 50,
) -> torch.Tensor:
    """beta (R,) with survival_rate(beta * log_l) = target, log_l (R, N), by bisection.

    The survival rate falls as beta grows (from 1 at beta = 0), so bisection on
    log beta in ``log_beta_range`` (about 1e-11 .. 2e4) converges; a run whose
    rate stays above target at the top (a flat likelihood) gets the top value.
    The bracket is 35 wide in log, so 50 halvings leave a relative error in
    beta of about 3e-14.
    """
    ll = log_l.double()
    finite = torch.isfinite(ll)
    # Shift by the max so exp never overflows; impossible particles keep weight 0.
    top = torch.where(finite, ll, torch.full_like(ll, -torch.inf)).amax(dim=-1, keepdim=True)
    ll = torch.where(finite, ll - top.clamp_min(-1e300), torch.full_like(ll, -torch.inf))
    lo = torch.full(ll.shape[:-1], log_beta_range[0], dtype=torch.float64, device=ll.device)
    hi = torch.full_like(lo, log_beta_range[1])
    n = ll.shape[-1]
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        # survival_rate of beta * ll without its log-sum-exps: ll <= 0 with a 0 in every
        # run that has a finite value, so the weights lie in [0, 1] with a 1 among them
        # (no overflow, no sum below 1); a third of the operations per halving
        weights = torch.exp(torch.exp(mid).unsqueeze(-1) * ll)
        rate = weights.sum(-1).square() / (n * (weights * weights).sum(-1))
        above = rate > target
        lo = torch.where(above, mid, lo)
        hi = torch.where(above, hi, mid)
    return torch.exp(0.5 * (lo + hi))


def temper(log_l: torch.Tensor, survival: float = 0.5) -> tuple[torch.Tensor, torch.Tensor]:
    """The annealing step: beta (R,) by :func:`find_exponent` and the tempered
    log-weights beta * log_l (R, N), both float64, of log-likelihoods (or their
    increments) log_l (R, N), so that ``survival`` of the particles survive; the
    weights are not normalised (the caller casts and normalises them as it needs)."""
    beta = find_exponent(log_l, survival)
    return beta, beta.unsqueeze(-1) * log_l.double()


def particle_covariance(particles: torch.Tensor) -> torch.Tensor:
    """Sample covariance (R, K, K) float64 of equally weighted particles (R, N, K).

    The unbiased form (divided by N - 1, as numpy's ``cov``); 0 for N = 1.
    """
    x = particles.double()
    centred = x - x.mean(dim=1, keepdim=True)
    return centred.transpose(1, 2) @ centred / max(x.shape[1] - 1, 1)


def covariance_factor(covariance: torch.Tensor) -> torch.Tensor:
    """A factor L (..., K, K) with L L^T = covariance (..., K, K), symmetric PSD.

    From the eigendecomposition, not Cholesky: a resampled set often has fewer
    distinct particles than DOFs, or a DOF pinned at a joint limit, and its
    covariance is then singular; eigenvalues below 0 (rounding) count as 0.
    """
    values, vectors = torch.linalg.eigh(covariance)
    return vectors * values.clamp_min(0.0).sqrt().unsqueeze(-2)


def adaptive_diffusion(
    particles: torch.Tensor, normals: torch.Tensor, dofs: torch.Tensor, scale: float
) -> torch.Tensor:
    """Particles (R, N, D) moved on ``dofs`` (K,) by noise ~ N(0, scale * Cov), unlimited.

    Cov (R, K, K) is :func:`particle_covariance` of the particles' ``dofs``
    themselves (the layer's resampled set, equally weighted); normals (R, N, K)
    are standard normals (from any noise source), mapped through the factor
    of ``scale * Cov``. The caller applies the joint limits.
    """
    factor = covariance_factor(scale * particle_covariance(particles[..., dofs]))
    noise = normals.double() @ factor.transpose(1, 2)  # (R, N, K)
    moved = particles.clone()
    moved[..., dofs] = particles[..., dofs] + noise.to(particles.dtype)
    return moved


def part_membership(parts: Sequence[torch.Tensor], dim: int) -> torch.Tensor:
    """(P, D) bool: DOF d belongs to part p, for ``parts``, P DOF index tensors."""
    member = torch.zeros(len(parts), dim, dtype=torch.bool, device=parts[0].device)
    for p, dofs in enumerate(parts):
        member[p, dofs] = True
    return member


def cross_over(
    particles: torch.Tensor, membership: torch.Tensor, share: float, uniforms: torch.Tensor
) -> torch.Tensor:
    """Children (R, N, D): each of the particles (R, N, D), with probability ``share``,
    takes the DOFs of one part from another particle of the same run.

    membership: (P, D) bool from :func:`part_membership`; uniforms: (R, N, 3) in
    [0, 1): column 0 decides whether particle i crosses over (u < share), column 1
    which part (uniform over the P parts), column 2 the donor (uniform over the N
    particles: of a resampled set, a particle drawn by the weights). A child is
    thus made of exactly two particles where it crosses over (itself and the
    donor, one whole part from the donor), of itself otherwise.
    """
    n, parts = particles.shape[1], membership.shape[0]
    crosses = uniforms[..., 0] < share  # (R, N)
    part = (uniforms[..., 1] * parts).long().clamp(max=parts - 1)
    donor = (uniforms[..., 2] * n).long().clamp(max=n - 1)
    take = crosses.unsqueeze(-1) & membership[part]  # (R, N, D)
    return torch.where(take, gather_particles(particles, donor), particles)
