"""Randomised Sobol points: an Owen-scrambled Sobol sequence per run, shifted per parent block.

Table 1 line 7 wants, for every resampled parent j, its C_j children from "a
uniform randomised Sobol QMC sequence", and line 1 the prior from one such
sequence of N points. Two layers of randomisation make that cheap and sound:

- **Per run, an Owen scramble.** Run r gets its own ``SobolEngine(d,
  scramble=True, seed=s_r)`` (a random linear matrix scramble plus a digital
  shift, SciPy's and PyTorch's form of Owen scrambling), its seed s_r drawn from
  run r's generator when the run starts (:meth:`RandomisedSobol.scramble`, called
  by :meth:`RandomisedSobol.sequence`). Runs are therefore independent
  randomised QMC replicates: what the study's intervals over runs need, and a
  scrambled net keeps its low discrepancy exactly. ``seed`` only salts s_r.
- **Per parent block, a Cranley-Patterson shift, because one scramble serves the
  whole run.** Scrambling afresh for every parent and stage would cost an engine
  per parent (about 0.5 ms each: 1 s for 1000 parents), so parent j's block is the
  *first* C_j points of its run's scrambled sequence, shifted modulo 1 by a vector
  drawn for j from the run's generator. Without the shift every parent of a run
  (and every stage and frame) would reuse the same C_j points; the shift makes
  each block an independent randomisation while the torus shift keeps the
  block's discrepancy within a constant factor. The prior draw is the run's
  scrambled first N points with no shift: it is the sequence's first use in the
  run, so the scramble alone randomises it.

Batched: with parents sorted, a child's position within its block is its index
minus its block's start, so ``u = frac(base_r[pos] + shift[parent])`` is two
gathers, with no loop over parents. Points are clamped into [eps, 1 - eps] so
``ndtri`` never sees 0 or 1.
"""

from __future__ import annotations

import torch
from torch.quasirandom import SobolEngine

from torchhmc.filters.rng import Generators, per_run_rand, per_run_seeds

#: Clamp margin: keeps ndtri finite in float32 (1 - EPS is representable there).
EPS = 1e-7
#: Scramble seeds are drawn below this (SobolEngine seeds a torch.Generator: 63 bits fit).
_SEED_RANGE = 2**62
#: Odd multiplier that spreads the salt ``seed`` over the seed range (the golden ratio's bits).
_SALT = 0x9E3779B97F4A7C15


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


def scramble_seeds(generators: Generators, salt: int = 0) -> list[int]:
    """The runs' Owen scramble seeds in [0, 2^62): one draw from each run's generator, salted."""
    return [(s + salt * _SALT) % _SEED_RANGE for s in per_run_seeds(generators, _SEED_RANGE)]


class RandomisedSobol:
    """Randomised Sobol points of ``dimension`` coordinates in (0, 1), one scramble per run.

    dimension: d, at most 21201 (SobolEngine's limit).
    seed: a salt mixed into every run's scramble seed (``sobol_seed`` in conf/filter);
        the scrambles differ per run because their seeds come from the runs' generators.
    """

    def __init__(self, dimension: int, seed: int = 0) -> None:
        self.dimension = dimension
        self.seed = seed
        self._generators: list[torch.Generator] = []
        self._engines: list[SobolEngine] = []
        self._base = torch.empty(0, 0, dimension, dtype=torch.float64)

    @property
    def seeds(self) -> list[int]:
        """The current runs' scramble seeds (empty before the first scramble)."""
        return [int(e.seed) for e in self._engines]

    def scramble(self, generators: Generators) -> None:
        """Draw a new Owen scramble per run, seed from generators[r] (a run's start)."""
        self._generators = list(generators)
        self._engines = [
            SobolEngine(self.dimension, scramble=True, seed=s)
            for s in scramble_seeds(self._generators, self.seed)
        ]
        self._base = torch.empty(len(self._engines), 0, self.dimension, dtype=torch.float64)

    def _ensure(self, generators: Generators) -> None:
        # The same generator objects: the same runs, keep their scrambles; others (a
        # filter reused for new runs without a prior draw) get their own.
        same = len(generators) == len(self._generators) and all(
            a is b for a, b in zip(generators, self._generators, strict=True)
        )
        if not same:
            self.scramble(generators)

    def base(self, n: int, device: torch.device | str = "cpu") -> torch.Tensor:
        """The first n points (R, n, d) of each run's scrambled sequence, float64."""
        have = self._base.shape[1]
        if have < n:
            more = [e.draw(n - have, dtype=torch.float64) for e in self._engines]
            self._base = torch.cat([self._base, torch.stack(more)], dim=1)
        return self._base[:, :n].to(device)

    def blocks(
        self, parents: torch.Tensor, generators: Generators, n_parents: int | None = None
    ) -> torch.Tensor:
        """Points (R, N, d): child i gets point pos_i of its parent's shifted block.

        parents: (R, N) parent index of each child, sorted per run (children of a
            parent contiguous), values in 0..n_parents-1 (default N).
        generators: one per run; run r's shifts (n_parents, d) come from generators[r],
            its scramble is the one drawn at the run's start (drawn now if none).
        """
        self._ensure(generators)
        n = parents.shape[-1]
        n_parents = n if n_parents is None else n_parents
        device = parents.device
        shifts = per_run_rand(generators, (n_parents, self.dimension), device)
        pos = block_positions(parents).unsqueeze(-1).expand(-1, -1, self.dimension)
        base = torch.gather(self.base(n, device), 1, pos)
        shift = torch.gather(shifts, 1, parents.unsqueeze(-1).expand(-1, -1, self.dimension))
        u = torch.frac(base + shift)
        return u.clamp(EPS, 1.0 - EPS)

    def sequence(
        self, n: int, generators: Generators, device: torch.device | str = "cpu"
    ) -> torch.Tensor:
        """A fresh scramble per run and its first n points (R, n, d), unshifted (Table 1 line 1)."""
        self.scramble(generators)
        return self.base(n, device).clamp(EPS, 1.0 - EPS)
