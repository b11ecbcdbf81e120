"""Filters from parts: a scheme with a noise source gives exactly the draws of its recipe.

The references below are the QRS and PARTITIONED QRS loops written out from the
primitives (a resampler, a RandomisedSobol of the walk's D coordinates, the
walk's from_uniform), as the paper's Table 1 reads; the composed filters must
give the same tensors bit for bit (torch.equal), prior and steps, so the
composition changes no result. The Gaussian schemes get the same check against
RandomWalk.propagate.
"""

from __future__ import annotations

import math

import pytest
import torch
from filter_toy import PARTITIONS, PRIOR_MEAN, PRIOR_STD, dynamics, log_likelihood, simulate
from filter_toy import generators as make_generators

from torchhmc.errors import InputError
from torchhmc.filters import (
    APF,
    FILTERS,
    Condensation,
    GaussianNoise,
    Partitioned,
    RandomisedSobol,
    SobolNoise,
    get_resampler,
)
from torchhmc.filters.partitioned import incremental_log_weights
from torchhmc.filters.rng import per_run_randn
from torchhmc.filters.state import normalise_log_weights
from torchhmc.pipeline.filter_config import filter_options

N, RUNS, FRAMES, SEED = 24, 3, 3, 5
ZS = [torch.tensor(z, dtype=torch.float32) for z in simulate(FRAMES)]


def gather(x: torch.Tensor, parents: torch.Tensor) -> torch.Tensor:
    return x[torch.arange(x.shape[0])[:, None], parents]  # (R, N, D), by advanced indexing


def reference(
    partitions: list[torch.Tensor], sobol_seed: int | None, partitioned: bool, resampler: str
) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """(particles, log-weights) after the prior and each frame, written out by hand:
    Sobol noise when ``sobol_seed`` is set (parents sorted, one shifted block per
    parent of the D-dimensional base, its first K coordinates), Gaussian otherwise."""
    walk, gens = dynamics(), make_generators(SEED, RUNS)
    resample = get_resampler(resampler)
    sobol = None if sobol_seed is None else RandomisedSobol(walk.dim, seed=sobol_seed)
    mean = torch.tensor(PRIOR_MEAN, dtype=torch.float32)
    std = torch.tensor(PRIOR_STD, dtype=torch.float32)
    if sobol is None:
        normals = per_run_randn(gens, (N, walk.dim), "cpu", torch.float32)
    else:
        normals = torch.special.ndtri(sobol.sequence(N, gens)).float()
    x = walk.limit(mean + std * normals)
    log_w = torch.full((RUNS, N), -math.log(N))
    out = [(x, log_w)]
    moved = torch.cat(partitions).sort().values  # the union, in DOF order
    stages = list(enumerate(partitions)) if partitioned else [(None, moved)]
    for z in ZS:
        prev = None
        for m, dofs in stages:
            parents = resample(log_w, gens, N)
            if sobol is None:
                x = walk.propagate(gather(x, parents), gens, dofs)
            else:
                parents = parents.sort(dim=-1).values
                u = sobol.blocks(parents, gens, x.shape[1])[..., : dofs.numel()]
                x = walk.from_uniform(gather(x, parents), u.float(), dofs)
            log_l = log_likelihood(x, z, m)
            w = log_l if prev is None else incremental_log_weights(log_l, prev.gather(1, parents))
            log_w, prev = normalise_log_weights(w), log_l
        out.append((x, log_w))
    return out


def composed(flt: Condensation | Partitioned) -> list[tuple[torch.Tensor, torch.Tensor]]:
    gens = make_generators(SEED, RUNS)
    state = flt.init(torch.tensor(PRIOR_MEAN), torch.tensor(PRIOR_STD), gens)
    out = [(state.particles, state.log_weights)]
    for z in ZS:
        state = flt.step(state, z, gens)
        out.append((state.particles, state.log_weights))
    return out


@pytest.mark.parametrize(
    ("name", "partitioned", "sobol_seed", "resampler"),
    [
        ("condensation", False, None, "multinomial"),
        ("qrs", False, 0, "multinomial"),
        # residual resampling puts the random copies after the deterministic ones: the
        # Sobol source must sort them into blocks (multinomial's come out sorted)
        ("qrs", False, 9, "residual"),
        ("partitioned", True, None, "residual"),
        ("partitioned_qrs", True, 0, "multinomial"),
        ("partitioned_qrs", True, 4, "residual"),
    ],
)
def test_the_composed_filter_draws_what_the_written_out_loop_draws(
    name: str, partitioned: bool, sobol_seed: int | None, resampler: str
) -> None:
    # DOF 1 is in no partition: it never moves, and the Sobol blocks' slices skip it.
    parts = [torch.tensor([0, 3]), torch.tensor([2])]
    options = {} if sobol_seed is None else {"sobol_seed": sobol_seed}
    flt = FILTERS[name](dynamics(), log_likelihood, parts, resampler, N, RUNS, **options)
    expected = reference(parts, sobol_seed, partitioned, resampler)
    for step, ((x, log_w), (ex, elog_w)) in enumerate(zip(composed(flt), expected, strict=True)):
        assert torch.equal(x, ex), f"{name}: particles differ at step {step}"
        assert torch.equal(log_w, elog_w), f"{name}: log-weights differ at step {step}"


def test_a_name_is_a_scheme_with_a_noise_source() -> None:
    kinds = {
        name: (type(flt), type(flt.noise))
        for name in FILTERS
        for flt in [FILTERS[name](dynamics(), log_likelihood, PARTITIONS, n=8)]
    }
    assert kinds["condensation"] == (Condensation, GaussianNoise)
    assert kinds["qrs"] == (Condensation, SobolNoise)
    assert kinds["partitioned"] == (Partitioned, GaussianNoise)
    assert kinds["partitioned_qrs"] == (Partitioned, SobolNoise)
    assert kinds["apf"] == (APF, GaussianNoise)
    qrs = FILTERS["qrs"](dynamics(), log_likelihood, sobol_seed=3)
    assert isinstance(qrs.noise, SobolNoise) and qrs.noise.seed == 3
    assert FILTERS["partitioned_qrs"].options == ("weighting", "sobol_seed")
    assert FILTERS["qrs"].options == ("sobol_seed",) and FILTERS["condensation"].options == ()


def test_sobol_seed_is_an_option_where_the_noise_is_sobol_only() -> None:
    assert filter_options({"name": "qrs", "sobol_seed": 3}, "f.yaml") == {"sobol_seed": 3}
    raw = {"name": "partitioned_qrs", "sobol_seed": 2, "weighting": "cumulative"}
    assert filter_options(raw, "f.yaml") == {"weighting": "cumulative", "sobol_seed": 2}
    for name in ("condensation", "apf", "partitioned_annealed"):
        with pytest.raises(InputError, match=rf"filter\.sobol_seed: unknown option of {name}"):
            filter_options({"name": name, "sobol_seed": 3}, "f.yaml")
    with pytest.raises(InputError, match=r"filter\.weighting: unknown option of qrs"):
        filter_options({"name": "qrs", "weighting": "cumulative"}, "f.yaml")
    for bad in ("one", 1.5, -1, True):
        with pytest.raises(InputError, match="sobol_seed: got"):
            FILTERS["qrs"](dynamics(), log_likelihood, sobol_seed=bad)
