"""The particle set every filter passes from frame to frame, and its diagnostics.

A :class:`FilterState` holds R independent runs at once: particles ``(R, N, D)``
and normalised log-weights ``(R, N)`` (``logsumexp`` over N is 0 for every run).
It is immutable: a filter step returns a new one.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


def normalise_log_weights(log_weights: torch.Tensor) -> torch.Tensor:
    """Log-weights (R, N) shifted so that ``logsumexp`` over N is 0 for each run.

    A run whose weights are all ``-inf`` (every particle impossible) falls back
    to uniform weights rather than NaN, so one bad frame does not poison a run.
    """
    lse = torch.logsumexp(log_weights, dim=-1, keepdim=True)
    out = log_weights - lse
    uniform = torch.full_like(log_weights, -torch.log(torch.tensor(float(log_weights.shape[-1]))))
    return torch.where(torch.isfinite(lse), out, uniform)


def effective_sample_size(log_weights: torch.Tensor) -> torch.Tensor:
    """ESS (R,) = 1 / sum_i w_i^2 of normalised log-weights (R, N)."""
    return torch.exp(-torch.logsumexp(2.0 * log_weights, dim=-1))


@dataclass(frozen=True)
class Diagnostics:
    """What one filter step did, per run.

    ess: (R, stages) effective sample size after each weighting stage
        (1 stage for CONDENSATION and QRS, M for the partitioned filters, L for APF;
        0 stages after ``init``).
    exponents: (R, layers) APF's annealing exponents beta_l; (R, 0) for other filters.
    likelihood_calls: particle evaluations of the likelihood this frame, per run.
    """

    ess: torch.Tensor
    exponents: torch.Tensor
    likelihood_calls: int

    @staticmethod
    def empty(runs: int, device: torch.device | str | None = None) -> Diagnostics:
        """Diagnostics of a state no step has produced yet (after ``init``)."""
        return Diagnostics(
            ess=torch.zeros(runs, 0, device=device),
            exponents=torch.zeros(runs, 0, device=device),
            likelihood_calls=0,
        )


@dataclass(frozen=True)
class FilterState:
    """Weighted particle sets of R runs.

    particles: (R, N, D) poses in the model's DOF order (radians, metres).
    log_weights: (R, N) normalised log-weights (logsumexp over N = 0).
    diagnostics: what the step that made this state did.
    """

    particles: torch.Tensor
    log_weights: torch.Tensor
    diagnostics: Diagnostics

    @property
    def runs(self) -> int:
        """R, the number of independent runs."""
        return self.particles.shape[0]

    @property
    def n(self) -> int:
        """N, particles per run."""
        return self.particles.shape[1]

    def weights(self) -> torch.Tensor:
        """Normalised weights (R, N)."""
        return torch.exp(self.log_weights)

    def mmse(self) -> torch.Tensor:
        """MMSE estimate (R, D) = sum_i w_i x_i (Table 1 line 12)."""
        w = self.weights().to(self.particles.dtype)
        return torch.einsum("rn,rnd->rd", w, self.particles)

    def best(self) -> torch.Tensor:
        """The highest-weight particle of each run (R, D)."""
        idx = self.log_weights.argmax(dim=-1)
        return self.particles[torch.arange(self.runs, device=idx.device), idx]

    def ess(self) -> torch.Tensor:
        """Effective sample size (R,) of the current weights."""
        return effective_sample_size(self.log_weights)
