"""Per-run random draws: run r's numbers come from generator r only.

The only loop is over the R generators (R is small, ~30) and does nothing but
fill an ``(R, ...)`` tensor; everything downstream is batched over runs. A
generator draws on its own device and the numbers are moved to the target
device, so CPU generators can drive a CUDA filter. The global RNG is never used.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch

from torchhmc.errors import InputError

Generators = Sequence[torch.Generator]


def check_generators(generators: Generators, runs: int) -> list[torch.Generator]:
    """The generators as a list of exactly ``runs`` torch.Generator objects (None is an error)."""
    if generators is None or isinstance(generators, torch.Generator):
        raise InputError(
            None, "generators", f"expected a list of {runs} torch.Generator, one per run"
        )
    gens = list(generators)
    if len(gens) != runs or not all(isinstance(g, torch.Generator) for g in gens):
        raise InputError(
            None,
            "generators",
            f"got {len(gens)} items, expected {runs} torch.Generator, one per run",
        )
    return gens


def seeded_generators(
    seed: int, runs: int, device: torch.device | str = "cpu"
) -> list[torch.Generator]:
    """R generators, run r seeded with ``seed * 1_000_003 + r`` (a convenience for callers)."""
    return [torch.Generator(device=device).manual_seed(seed * 1_000_003 + r) for r in range(runs)]


def per_run_rand(
    generators: Generators,
    shape: tuple[int, ...],
    device: torch.device | str,
    dtype: torch.dtype = torch.float64,
) -> torch.Tensor:
    """Uniforms in [0, 1) of shape (R, *shape), row r drawn from generator r."""
    return _per_run(torch.rand, generators, shape, device, dtype)


def per_run_randn(
    generators: Generators,
    shape: tuple[int, ...],
    device: torch.device | str,
    dtype: torch.dtype = torch.float32,
) -> torch.Tensor:
    """Standard normals of shape (R, *shape), row r drawn from generator r."""
    return _per_run(torch.randn, generators, shape, device, dtype)


def _per_run(
    draw: Callable[..., torch.Tensor],
    generators: Generators,
    shape: tuple[int, ...],
    device: torch.device | str,
    dtype: torch.dtype,
) -> torch.Tensor:
    """``draw`` (torch.rand, torch.randn) of shape (R, *shape): row r drawn by generator r
    on its own device, the rows stacked and moved to ``device``."""
    rows = [draw(shape, generator=g, device=g.device, dtype=dtype) for g in generators]
    return torch.stack(rows).to(device)


def per_run_seeds(generators: Generators, high: int = 2**62) -> list[int]:
    """One integer seed in [0, high) per run, seed r drawn from generator r (e.g. run r's
    Sobol scramble: :mod:`torchhmc.filters.sobol`)."""
    return [
        int(torch.randint(0, high, (1,), generator=g, device=g.device).item()) for g in generators
    ]
