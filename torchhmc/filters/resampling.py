"""Resampling schemes, batched over runs, with a registry by name.

Each scheme exists twice:

* ``<name>_from_uniforms(log_weights (R, N), u) -> indices (R, n_out)``: a pure
  function of given uniforms (so it can be checked against an independent
  implementation fed the same numbers);
* ``<name>(log_weights (R, N), generators, n_out=None) -> indices (R, n_out)``:
  draws the uniforms for run r from ``generators[r]`` and calls the former.

Uniform shapes: multinomial, stratified and residual take u (R, n_out);
systematic takes u (R, 1). All four are unbiased: the expected number of
copies of particle j is ``n_out * w_j``. Multinomial is the paper's choice
(Table 1 line 5); the others have lower variance. Indices come out sorted
for multinomial (its uniforms are sorted first, which does not change the
multiset's law), systematic and stratified; residual returns the
deterministic copies (sorted) followed by the random ones.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch

from torchhmc.errors import InputError
from torchhmc.filters.rng import per_run_rand

Resampler = Callable[[torch.Tensor, Sequence[torch.Generator], "int | None"], torch.Tensor]


def gather_particles(particles: torch.Tensor, indices: torch.Tensor) -> torch.Tensor:
    """particles (R, N, D) picked by indices (R, M) (e.g. resampled parents) -> (R, M, D)."""
    return torch.gather(particles, 1, indices.unsqueeze(-1).expand(-1, -1, particles.shape[-1]))


def _cdf(log_weights: torch.Tensor) -> torch.Tensor:
    """Cumulative weights (R, N) in float64, last column exactly 1."""
    w = torch.softmax(log_weights.double(), dim=-1)
    c = torch.cumsum(w, dim=-1)
    return c / c[..., -1:]


def _invert(cdf: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """Indices (R, M): the first j with cdf_j > u, so P(j) = cdf_j - cdf_{j-1}."""
    idx = torch.searchsorted(cdf, u.to(cdf.dtype).contiguous(), right=True)
    return idx.clamp_max(cdf.shape[-1] - 1)


def multinomial_from_uniforms(log_weights: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """Multinomial resampling: index i = F^{-1}(u_i), u (R, n_out) i.i.d. uniforms."""
    return _invert(_cdf(log_weights), u)


def stratified_from_uniforms(log_weights: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """Stratified resampling: one point per stratum, (i + u_i) / n_out, u (R, n_out)."""
    n_out = u.shape[-1]
    grid = torch.arange(n_out, device=u.device, dtype=torch.float64)
    return _invert(_cdf(log_weights), (grid + u.double()) / n_out)


def systematic_from_uniforms(
    log_weights: torch.Tensor, u: torch.Tensor, n_out: int
) -> torch.Tensor:
    """Systematic resampling: the comb (i + u) / n_out with one uniform u (R, 1) per run."""
    grid = torch.arange(n_out, device=u.device, dtype=torch.float64)
    return _invert(_cdf(log_weights), (grid + u.double().reshape(-1, 1)) / n_out)


def residual_from_uniforms(log_weights: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """Residual resampling: floor(n_out w_j) copies of j, the rest multinomial on the residuals.

    u (R, n_out): output slot k >= K_r (K_r = deterministic copies of run r)
    is drawn from the residual weights with u[r, k]; slots below K_r ignore u.
    """
    n_out = u.shape[-1]
    w = torch.softmax(log_weights.double(), dim=-1)
    copies = torch.floor(n_out * w)
    cum = torch.cumsum(copies, dim=-1)
    total = cum[..., -1:]
    slots = torch.arange(n_out, device=u.device, dtype=torch.float64).expand(w.shape[0], n_out)
    # Slot k < K belongs to the first j whose cumulative copy count exceeds k.
    det = torch.searchsorted(cum, slots.contiguous(), right=True).clamp_max(w.shape[-1] - 1)
    resid = n_out * w - copies
    mass = resid.sum(dim=-1, keepdim=True)
    # No residual mass (all n_out w_j integers): every slot is deterministic anyway.
    resid = torch.where(mass > 0, resid / mass.clamp_min(1e-300), torch.ones_like(resid))
    rnd = _invert(torch.cumsum(resid, dim=-1) / torch.cumsum(resid, dim=-1)[..., -1:], u)
    return torch.where(slots < total, det, rnd)


def _uniforms(generators: Sequence[torch.Generator], n: int, device: torch.device) -> torch.Tensor:
    return per_run_rand(generators, (n,), device)


def multinomial(
    log_weights: torch.Tensor, generators: Sequence[torch.Generator], n_out: int | None = None
) -> torch.Tensor:
    """Multinomial indices (R, n_out) (default n_out = N), sorted per run."""
    n_out = log_weights.shape[-1] if n_out is None else n_out
    u = _uniforms(generators, n_out, log_weights.device).sort(dim=-1).values
    return multinomial_from_uniforms(log_weights, u)


def stratified(
    log_weights: torch.Tensor, generators: Sequence[torch.Generator], n_out: int | None = None
) -> torch.Tensor:
    """Stratified indices (R, n_out), sorted per run."""
    n_out = log_weights.shape[-1] if n_out is None else n_out
    return stratified_from_uniforms(log_weights, _uniforms(generators, n_out, log_weights.device))


def systematic(
    log_weights: torch.Tensor, generators: Sequence[torch.Generator], n_out: int | None = None
) -> torch.Tensor:
    """Systematic indices (R, n_out), sorted per run."""
    n_out = log_weights.shape[-1] if n_out is None else n_out
    u = _uniforms(generators, 1, log_weights.device)
    return systematic_from_uniforms(log_weights, u, n_out)


def residual(
    log_weights: torch.Tensor, generators: Sequence[torch.Generator], n_out: int | None = None
) -> torch.Tensor:
    """Residual indices (R, n_out)."""
    n_out = log_weights.shape[-1] if n_out is None else n_out
    return residual_from_uniforms(log_weights, _uniforms(generators, n_out, log_weights.device))


RESAMPLERS: dict[str, Resampler] = {
    "multinomial": multinomial,
    "systematic": systematic,
    "stratified": stratified,
    "residual": residual,
}


def get_resampler(name: str) -> Resampler:
    """The resampler called ``name``; an unknown name raises InputError."""
    if name not in RESAMPLERS:
        raise InputError(
            "filter", "resampler", f"got {name!r}, expected one of {', '.join(sorted(RESAMPLERS))}"
        )
    return RESAMPLERS[name]
