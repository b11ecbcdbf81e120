"""Deutscher and Reid's APF: adaptive diffusion, crossover and the survival rate.

Oracles: numpy's ``cov`` for the diffusion's covariance, a hand reading of the
uniforms for the crossover, and the closed-form N -> infinity limit of the toy
model (filter_toy.apf_limit_means with ``adaptive_scale``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
import torch
from filter_toy import (
    PARTITIONS,
    PRIOR_MEAN,
    PRIOR_STD,
    WIDE,
    apf_limit_means,
    dynamics,
    log_likelihood,
    simulate,
)
from filter_toy import generators as make_generators
from filter_toy import track as run_filter

from torchhmc.errors import InputError
from torchhmc.filters import APF, FilterState, RandomWalk, SobolNoise, find_exponent, make_filter
from torchhmc.filters.annealing_moves import (
    adaptive_diffusion,
    covariance_factor,
    cross_over,
    part_membership,
    particle_covariance,
)
from torchhmc.filters.resampling import gather_particles, get_resampler
from torchhmc.filters.state import Diagnostics, normalise_log_weights

#: A strongly correlated 4-D cloud: its covariance is far from any diagonal walk's.
COVARIANCE = np.array(
    [
        [1.00, 0.80, 0.00, -0.30],
        [0.80, 0.90, 0.10, -0.20],
        [0.00, 0.10, 0.25, 0.05],
        [-0.30, -0.20, 0.05, 0.40],
    ]
)


def correlated_cloud(runs: int, n: int, seed: int = 0) -> torch.Tensor:
    """(runs, n, 4) float64 draws of N(0, COVARIANCE)."""
    rng = np.random.default_rng(seed)
    draws = rng.multivariate_normal(np.zeros(4), COVARIANCE, size=(runs, n))
    return torch.tensor(draws)


def flat(particles: torch.Tensor, z: Any, partition: int | None) -> torch.Tensor:
    """A likelihood that says nothing: every particle keeps its share."""
    return torch.zeros(particles.shape[:2], dtype=particles.dtype)


def uniform_state(x: torch.Tensor) -> FilterState:
    n = x.shape[1]
    log_w = torch.full(x.shape[:2], -math.log(n), dtype=x.dtype)
    return FilterState(x, log_w, Diagnostics.empty(x.shape[0], x.device))


def test_the_diffusion_factor_is_scale_times_numpys_covariance() -> None:
    x = correlated_cloud(3, 50, seed=1)
    dofs = torch.tensor([0, 1, 3])
    for r in range(3):
        expected = 0.7 * np.cov(x[r][:, dofs].numpy(), rowvar=False)
        cov = 0.7 * particle_covariance(x[:, :, dofs])
        factor = covariance_factor(cov)[r].numpy()
        np.testing.assert_allclose(factor @ factor.T, expected, atol=1e-12)
    # A singular set (one DOF pinned, fewer particles than DOFs) still has a factor.
    pinned = x[:, :3].clone()
    pinned[..., 2] = 0.4
    cov = particle_covariance(pinned)
    factor = covariance_factor(cov)
    assert torch.isfinite(factor).all()
    np.testing.assert_allclose((factor @ factor.transpose(1, 2)).numpy(), cov.numpy(), atol=1e-12)
    moved = adaptive_diffusion(
        pinned, torch.randn(3, 3, 4, dtype=torch.float64), torch.arange(4), 1.0
    )
    assert torch.allclose(moved[..., 2], pinned[..., 2], atol=1e-12)  # no spread, no move


def test_the_diffusions_noise_follows_the_particle_covariance() -> None:
    """The noise added to a cloud has scale x the cloud's covariance (numpy's cov of
    the noise against numpy's cov of the cloud), DOFs left out do not move."""
    x = correlated_cloud(2, 20_000, seed=2)
    normals = torch.randn(
        2, 20_000, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(3)
    )
    dofs = torch.tensor([0, 1, 3])
    moved = adaptive_diffusion(x, normals, dofs, 0.5)
    assert torch.equal(moved[..., 2], x[..., 2])
    for r in range(2):
        noise = (moved[r] - x[r])[:, dofs].numpy()
        want = 0.5 * np.cov(x[r][:, dofs].numpy(), rowvar=False)
        # Monte Carlo error of a covariance entry from 20 000 draws: about 1 %.
        np.testing.assert_allclose(np.cov(noise, rowvar=False), want, atol=0.03)


def test_apf_adaptive_layers_diffuse_by_the_resampled_sets_covariance() -> None:
    """One frame of the filter on a likelihood that says nothing: layer 0 barely moves
    (a tiny walk), layer 1 adds scale x Cov of the resampled set, so the final cloud's
    covariance is (1 + scale) Cov(prior cloud). A diffusion that ignores the covariance
    (the walk's diagonal, or the fixed decay) leaves it at Cov(prior cloud)."""
    runs, n, scale = 2, 6000, 1.0
    walk = RandomWalk(
        torch.full((4,), 1e-4, dtype=torch.float64), torch.full((4,), -WIDE), torch.full((4,), WIDE)
    )
    flt = APF(
        walk,
        flat,
        None,
        "systematic",
        n,
        runs,
        layers=2,
        diffusion="adaptive",
        diffusion_scale=scale,
    )
    x0 = correlated_cloud(runs, n, seed=4)
    gens = make_generators(5, runs)
    state = flt.step(uniform_state(x0), None, gens)
    for r in range(runs):
        got = np.cov(state.particles[r].numpy(), rowvar=False)
        want = (1.0 + scale) * np.cov(x0[r].numpy(), rowvar=False)
        np.testing.assert_allclose(got, want, atol=0.08)


def test_cross_over_by_hand() -> None:
    """Each child is itself, or itself with one whole part from the donor the uniforms name."""
    n, dim = 6, 5
    x = (100.0 * torch.arange(n)[:, None] + torch.arange(dim)[None, :]).expand(2, n, dim).clone()
    parts = [torch.tensor([0, 1]), torch.tensor([2]), torch.tensor([3, 4])]
    membership = part_membership(parts, dim)
    u = torch.rand(2, n, 3, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    out = cross_over(x, membership, 0.5, u)
    for r in range(2):
        for i in range(n):
            want = x[r, i].clone()
            if u[r, i, 0] < 0.5:
                part = parts[int(u[r, i, 1] * 3)]
                want[part] = x[r, int(u[r, i, 2] * n), part]
            assert torch.equal(out[r, i], want)
    assert (u[..., 0] < 0.5).any() and (u[..., 0] >= 0.5).any()  # both kinds were checked


def test_apf_crossover_children_are_made_of_exactly_two_parents() -> None:
    """With no diffusion, every child's parts are whole parts of prior particles; a share
    ``crossover`` of them draws on exactly two (a crossover that does nothing gives one)."""
    runs, n, share = 2, 3000, 0.4
    parts = [[0, 1], [2], [3]]
    walk = RandomWalk(
        torch.zeros(4, dtype=torch.float64), torch.full((4,), -1e9), torch.full((4,), 1e9)
    )
    flt = APF(
        walk, flat, None, "multinomial", n, runs, layers=1, crossover=share, crossover_parts=parts
    )
    # Particle i is 10 i + (0, 0.1, 0.2, 0.3): its source is readable from any DOF.
    x0 = (
        (10.0 * torch.arange(n)[:, None] + 0.1 * torch.arange(4)[None, :])
        .double()
        .expand(runs, n, 4)
    )
    state = flt.step(uniform_state(x0.clone()), None, make_generators(0, runs))
    source = torch.round((state.particles - 0.1 * torch.arange(4)) / 10.0)  # (R, N, D)
    assert torch.allclose(source * 10.0 + 0.1 * torch.arange(4), state.particles, atol=1e-6)
    for part in parts:  # a part is never split between parents
        assert (source[..., part] == source[..., part[:1]]).all()
    distinct = torch.tensor([[len(set(row.tolist())) for row in run] for run in source])
    assert distinct.max() == 2
    # Crossing children draw a donor (rarely a copy of their own parent) and a part.
    assert abs(float((distinct == 2).double().mean()) - share) < 0.04


@pytest.mark.parametrize("survival", [0.3, 0.7])
def test_the_annealing_hits_the_target_survival_with_the_new_moves(survival: float) -> None:
    flt = make_filter(
        "apf",
        900,
        dynamics(),
        log_likelihood,
        PARTITIONS,
        runs=4,
        layers=3,
        survival=survival,
        diffusion="adaptive",
        crossover=0.2,
    )
    gens = make_generators(1, 4)
    state = flt.init(torch.tensor(PRIOR_MEAN), torch.tensor(PRIOR_STD), gens)
    for z in simulate(3):
        state = flt.step(state, torch.tensor(z, dtype=torch.float32), gens)
        rate = state.diagnostics.ess / flt.n  # (R, L): the survival rate of each layer
        assert torch.allclose(rate, torch.full_like(rate, survival), atol=2e-3)


def test_adaptive_apf_approaches_its_gaussian_limit() -> None:
    """On the toy model, adaptive diffusion with crossover tends to its own N -> infinity
    limit (filter_toy.apf_limit_means with adaptive_scale) and not to the fixed-decay one."""
    zs = simulate(8)
    exact = apf_limit_means(zs, adaptive_scale=1.0)
    fixed = apf_limit_means(zs)
    errs = {}
    for n in (30, 2000):
        flt = APF(
            dynamics(),
            log_likelihood,
            PARTITIONS,
            "multinomial",
            n,
            16,
            diffusion="adaptive",
            diffusion_scale=1.0,
            crossover=0.3,
        )
        est = run_filter(flt, zs, seed=1)
        errs[n] = float(np.sqrt(np.mean((est - exact[:, None]) ** 2)))
        errs[f"fixed {n}"] = float(np.sqrt(np.mean((est - fixed[:, None]) ** 2)))
    print(f"\nadaptive APF vs its limit: {errs}")
    assert errs[2000] < 0.4 * errs[30] and errs[2000] < 0.03
    assert errs["fixed 2000"] > 2 * errs[2000]


@pytest.mark.parametrize("sobol", [False, True])
def test_the_moves_take_the_noise_sources_normals(sobol: bool) -> None:
    """The adaptive form's layer 0 moves by the walk with the normals it takes from the
    noise source (a unit walk's move of zeros): with one layer it is the fixed form, to
    rounding, for Gaussian and for Sobol noise (its blocks per parent included)."""
    zs = simulate(3)

    def make(diffusion: str) -> APF:
        noise = SobolNoise(0) if sobol else None
        return APF(
            dynamics(),
            log_likelihood,
            PARTITIONS,
            "systematic",
            64,
            3,
            noise=noise,
            layers=1,
            diffusion=diffusion,
        )

    adaptive, fixed = run_filter(make("adaptive"), zs, 4), run_filter(make("fixed"), zs, 4)
    np.testing.assert_allclose(adaptive, fixed, atol=1e-6)
    assert not np.allclose(run_filter(make("fixed"), zs, 5), fixed)  # the seed matters


@pytest.mark.parametrize(
    ("option", "value", "words"),
    [
        ("diffusion", "soft", "diffusion"),
        ("diffusion_scale", 0.0, "> 0"),
        ("diffusion_scale", "big", "> 0"),
        ("crossover", 1.5, "[0, 1]"),
        ("crossover", True, "[0, 1]"),
        ("noise_decay", 0.0, "(0, 1]"),
        ("survival", 1.0, "(0, 1)"),
        ("crossover_parts", [[0, 1], [1, 2]], "disjoint"),
        ("crossover_parts", [[0, 9]], "disjoint"),
        ("crossover_parts", [[]], "non-empty"),
    ],
)
def test_apf_refuses_bad_options(option: str, value: Any, words: str) -> None:
    with pytest.raises(InputError, match=option) as err:
        APF(dynamics(), log_likelihood, None, n=10, **{option: value})
    assert words in str(err.value)
    with pytest.raises(InputError, match="at least 2 parts"):
        APF(dynamics(), log_likelihood, None, n=10, crossover=0.1, crossover_parts=[[0, 1, 2, 3]])


def test_the_default_form_is_bodytracks() -> None:
    """The class defaults keep the fixed sqrt(0.5) decay and no crossover: the loop
    written out from the primitives (resample, walk, bisection) gives the same numbers."""
    runs, n = 3, 50
    flt = APF(dynamics(), log_likelihood, PARTITIONS, "multinomial", n, runs)
    assert (flt.diffusion, flt.crossover, flt.noise_decay) == ("fixed", 0.0, math.sqrt(0.5))
    zs = simulate(3)
    got = run_filter(flt, zs, 2)
    gens = make_generators(2, runs)
    state = flt.init(torch.tensor(PRIOR_MEAN), torch.tensor(PRIOR_STD), gens)
    x, log_w, walk, resample = (
        state.particles,
        state.log_weights,
        dynamics(),
        get_resampler("multinomial"),
    )
    moved = torch.arange(4)
    for t, z in enumerate(zs):
        for layer in range(3):
            parents = resample(log_w, gens, n)
            x = walk.propagate(gather_particles(x, parents), gens, moved, math.sqrt(0.5) ** layer)
            log_l = log_likelihood(x, torch.tensor(z, dtype=torch.float32), None)
            beta = find_exponent(log_l, 0.5)
            log_w = normalise_log_weights((beta.unsqueeze(-1) * log_l.double()).to(log_l.dtype))
        mmse = (torch.softmax(log_w, -1).unsqueeze(-1) * x).sum(1)
        np.testing.assert_allclose(got[t], mmse.double().numpy(), atol=1e-6)


def test_one_full_form_step_on_the_device(device: torch.device, dtype: torch.dtype) -> None:
    """Adaptive diffusion and crossover on --device and --dtype: particles and weights stay
    there, and the final cloud's covariance is (1 + scale) that of the prior cloud."""
    runs, n, scale = 2, 4000, 1.0
    tiny = torch.full((4,), 1e-4, dtype=dtype, device=device)
    walk = RandomWalk(tiny, torch.full_like(tiny, -WIDE), torch.full_like(tiny, WIDE))
    flt = APF(
        walk,
        flat,
        None,
        "systematic",
        n,
        runs,
        layers=2,
        diffusion="adaptive",
        diffusion_scale=scale,
        crossover=0.2,
        crossover_parts=[[0, 1], [2, 3]],
    )
    x0 = correlated_cloud(runs, n, seed=6).to(device=device, dtype=dtype)
    gens = [torch.Generator(device=device).manual_seed(r) for r in range(runs)]
    state = flt.step(uniform_state(x0), None, gens)
    for tensor in (state.particles, state.log_weights):
        assert tensor.device.type == device.type and tensor.dtype == dtype
    for r in range(runs):
        got = np.cov(state.particles[r].cpu().double().numpy(), rowvar=False)
        prior = np.cov(x0[r].cpu().double().numpy(), rowvar=False)
        # Crossover keeps each part's own covariance; the covariance between the two
        # parts shrinks by the share that does not cross, 0.8, in each of the 2 layers.
        block = np.zeros((4, 4), bool)
        block[:2, :2] = block[2:, 2:] = True
        want = (1.0 + scale) * np.where(block, prior, 0.8**2 * prior)
        np.testing.assert_allclose(got, want, atol=0.08)
