"""Randomised Sobol blocks: one scrambled base sequence, a Cranley-Patterson shift per block.

Table 1 line 7 wants, for every resampled parent j, its C_j children from "a
uniform randomised Sobol QMC sequence". One scrambled ``SobolEngine`` per
parent is far too slow (about 1 s for 1000 parents), so every block is the
*first* C_j points of ONE scrambled base sequence, shifted modulo 1 by a
random vector drawn for that parent (a Cranley-Patterson rotation). Each block
is then a randomised QMC set: every point is uniform on [0, 1)^d and the block
keeps the base's low discrepancy (the torus shift preserves it up to a
constant factor). Batched: with parents sorted, a child's position within its
block is its index minus its block's start, so ``u = frac(base[pos] + shift[parent])``
is two gathers, with no loop over parents.

The base sequence is fixed by ``seed`` and shared by all runs; all randomness
of a run is in its shifts, drawn from that run's generator. Points are clamped
into [eps, 1 - eps] so ``ndtri`` never sees 0 or 1.
"""

from __future__ import annotations

import torch
from torch.quasirandom import SobolEngine

from torchhmc.filters.rng import Generators, per_run_rand

#: Clamp margin: keeps ndtri finite in float32 (1 - EPS is representable there).
EPS = 1e-7


def block_positions(parents: torch.Tensor) -> torch.Tensor:
    """Position (R, N) of each child within its parent's block, parents (R, N) sorted per run.

    Example: parents [0, 0, 3, 3, 3, 5] -> positions [0, 1, 0, 1, 2, 0].
    """
    n = parents.shape[-1]
    idx = torch.arange(n, device=parents.device).expand_as(parents)
    starts = torch.ones_like(parents, dtype=torch.bool)
    starts[..., 1:] = parents[..., 1:] != parents[..., :-1]
    block_start = torch.where(starts, idx, torch.zeros_like(idx)).cummax(dim=-1).values
    return idx - block_start


class RandomisedSobol:
    """Randomised Sobol points of ``dimension`` coordinates in (0, 1).

    dimension: d, at most 21201 (SobolEngine's limit).
    seed: the scramble of the shared base sequence (not a source of per-run randomness).
    """

    def __init__(self, dimension: int, seed: int = 0) -> None:
        self.dimension = dimension
        self._engine = SobolEngine(dimension, scramble=True, seed=seed)
        self._base = torch.empty(0, dimension, dtype=torch.float64)

    def base(self, n: int, device: torch.device | str = "cpu") -> torch.Tensor:
        """The first n points (n, d) of the scrambled base sequence, float64."""
        if self._base.shape[0] < n:
            more = self._engine.draw(n - self._base.shape[0], dtype=torch.float64)
            self._base = torch.cat([self._base, more])
        return self._base[:n].to(device)

    def blocks(
        self, parents: torch.Tensor, generators: Generators, n_parents: int | None = None
    ) -> torch.Tensor:
        """Points (R, N, d): child i gets point pos_i of its parent's shifted block.

        parents: (R, N) parent index of each child, sorted per run (children of a
            parent contiguous), values in 0..n_parents-1 (default N).
        generators: one per run; run r's shifts (n_parents, d) come from generators[r].
        """
        n = parents.shape[-1]
        n_parents = n if n_parents is None else n_parents
        device = parents.device
        shifts = per_run_rand(generators, (n_parents, self.dimension), device)
        pos = block_positions(parents)
        base = self.base(n, device)
        shift = torch.gather(shifts, 1, parents.unsqueeze(-1).expand(-1, -1, self.dimension))
        u = torch.frac(base[pos] + shift)
        return u.clamp(EPS, 1.0 - EPS)

    def sequence(
        self, n: int, generators: Generators, device: torch.device | str = "cpu"
    ) -> torch.Tensor:
        """One shifted block of n points per run (R, n, d) (Table 1 line 1)."""
        parents = torch.zeros(len(generators), n, dtype=torch.long, device=device)
        return self.blocks(parents, generators, n_parents=1)
