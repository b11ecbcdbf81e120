"""Budgets, determinism, APF's survival rate, dynamics and limits (QMC's variance
reduction, with power: test_qmc_power.py)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import torch
from filter_toy import PARTITIONS, PRIOR_MEAN, PRIOR_STD, dynamics, log_likelihood, simulate
from filter_toy import generators as make_generators
from filter_toy import track as run_filter

from torchhmc.errors import InputError
from torchhmc.filters import FILTERS, RandomWalk, make_filter, particles_for_budget

BUDGET = 120


class CountingLikelihood:
    """Wraps the toy likelihood and counts particle evaluations per run."""

    def __init__(self) -> None:
        self.calls = 0

    def __call__(self, particles: torch.Tensor, z: Any, partition: int | None) -> torch.Tensor:
        self.calls += particles.shape[1]
        return log_likelihood(particles, z, partition)


@pytest.mark.parametrize("name", list(FILTERS))
def test_likelihood_calls_equal_the_budget(name: str) -> None:
    counter = CountingLikelihood()
    flt = make_filter(name, BUDGET, dynamics(), counter, PARTITIONS, runs=3)
    gens = make_generators(0, 3)
    state = flt.init(torch.tensor(PRIOR_MEAN), torch.tensor(PRIOR_STD), gens)
    assert state.diagnostics.likelihood_calls == 0
    for z in simulate(2):
        counter.calls = 0
        state = flt.step(state, torch.tensor(z, dtype=torch.float32), gens)
        assert state.diagnostics.likelihood_calls == BUDGET == counter.calls
    expected_n = {"partitioned": 60, "partitioned_qrs": 60, "apf": 40, "partitioned_annealed": 20}
    expected_n = expected_n.get(name, BUDGET)
    assert state.particles.shape == (3, expected_n, 4)
    assert torch.allclose(torch.logsumexp(state.log_weights, -1), torch.zeros(3), atol=1e-5)
    assert state.mmse().shape == state.best().shape == (3, 4)
    assert state.ess().shape == (3,)


def test_budget_to_particles_and_unknown_names() -> None:
    assert particles_for_budget("condensation", 1000) == 1000
    assert particles_for_budget("partitioned_qrs", 1000, partitions=2) == 500
    assert particles_for_budget("apf", 900, layers=3) == 300
    with pytest.raises(InputError, match="expected one of"):
        make_filter("kalman", 100, dynamics(), log_likelihood)
    with pytest.raises(InputError, match="generators"):
        flt = make_filter("qrs", 10, dynamics(), log_likelihood, runs=2)
        flt.init(torch.zeros(4), torch.ones(4), [torch.Generator()])


@pytest.mark.parametrize("name", list(FILTERS))
def test_same_seed_same_estimates(name: str) -> None:
    zs = simulate(3)

    def make() -> Any:
        return FILTERS[name](dynamics(), log_likelihood, PARTITIONS, "systematic", 50, 4)

    a, b = run_filter(make(), zs, seed=3), run_filter(make(), zs, seed=3)
    c = run_filter(make(), zs, seed=4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_partitioned_annealed_tempers_all_but_the_last_layer_of_each_partition() -> None:
    flt = make_filter("partitioned_annealed", 1200, dynamics(), log_likelihood, PARTITIONS, 5)
    assert flt.n == 1200 // (2 * 3)
    gens = make_generators(0, 5)
    state = flt.init(torch.tensor(PRIOR_MEAN), torch.tensor(PRIOR_STD), gens)
    for z in simulate(3):
        state = flt.step(state, torch.tensor(z, dtype=torch.float32), gens)
        rate = state.diagnostics.ess / flt.n  # (R, M L): layers 0, 1 tempered, 2 not
        assert rate.shape == (5, 6) and state.diagnostics.exponents.shape == (5, 4)
        tempered = rate.reshape(5, 2, 3)[..., :2]
        assert torch.allclose(tempered, torch.full_like(tempered, 0.5), atol=1e-3)
        assert (state.diagnostics.exponents > 0).all()


def test_apf_survival_rate_is_one_half_per_layer() -> None:
    flt = make_filter("apf", 600, dynamics(), log_likelihood, runs=5, layers=3)
    gens = make_generators(0, 5)
    state = flt.init(torch.tensor(PRIOR_MEAN), torch.tensor(PRIOR_STD), gens)
    for z in simulate(3):
        state = flt.step(state, torch.tensor(z, dtype=torch.float32), gens)
        rate = state.diagnostics.ess / flt.n
        assert rate.shape == (5, 3)
        assert torch.allclose(rate, torch.full_like(rate, 0.5), atol=1e-3)
        assert state.diagnostics.exponents.shape == (5, 3)
        assert (state.diagnostics.exponents > 0).all()


def test_random_walk_moves_only_the_given_dofs_and_keeps_limits() -> None:
    walk = RandomWalk(torch.ones(3), torch.tensor([-1.0, -1.0, 0.0]), torch.tensor([1.0, 1.0, 0.5]))
    x = torch.zeros(2, 1000, 3)
    gens = make_generators(0, 2)
    moved = walk.propagate(x, gens, dofs=torch.tensor([0, 2]))
    assert (moved[..., 1] == 0).all() and (moved[..., 0] != 0).any()
    assert (moved >= walk.lower).all() and (moved <= walk.upper).all()
    # u = 0.5 is ndtri 0: no move; u = 0 and 1 are clamped, not infinite.
    u = torch.tensor([0.5, 0.0, 1.0]).expand(2, 1000, 3)
    out = walk.from_uniform(x, u)
    assert torch.isfinite(out).all() and (out[..., 0] == 0).all()
    assert (out[..., 1] == -1).all() and (out[..., 2] == 0.5).all()
    reflect = RandomWalk(torch.ones(1), torch.tensor([-1.0]), torch.tensor([1.0]), "reflect")
    assert torch.allclose(
        reflect.from_uniform(torch.full((1, 1, 1), 0.9), torch.full((1, 1, 1), 0.6)),
        reflect.limit(0.9 + torch.special.ndtri(torch.full((1, 1, 1), 0.6))),
    )


def _flat(particles: torch.Tensor, z: Any, partition: int | None) -> torch.Tensor:
    return torch.zeros(particles.shape[:2])


def test_partitioned_annealed_children_search_at_each_scale() -> None:
    """scales (0.5, 2): children alternate between half and twice the walk's std.
    Flat weights and systematic resampling keep child i on parent i, so the moves show it."""
    flt = FILTERS["partitioned_annealed"](
        dynamics(), _flat, [torch.arange(4)], "systematic", 4000, 1, layers=1, scales=(0.5, 2.0)
    )
    gens = make_generators(0, 1)
    state = flt.init(torch.zeros(4), torch.zeros(4), gens)
    moved = flt.step(state, None, gens).particles[0] - state.particles[0]  # (N, D)
    q = dynamics().std
    torch.testing.assert_close(moved[0::2].std(0) / q, torch.full((4,), 0.5), atol=0.03, rtol=0)
    torch.testing.assert_close(moved[1::2].std(0) / q, torch.full((4,), 2.0), atol=0.12, rtol=0)


def test_partitioned_annealed_refine_stage_moves_its_dofs_and_costs_one_stage() -> None:
    """refine_std on DOF 1 only: N = budget / (M L + 1), the ESS has one more entry, and
    the stage moves DOF 1 alone, by its own std (flat weights keep child i on parent i)."""
    refine = [0.0, 0.5, 0.0, 0.0]
    flt = make_filter(
        "partitioned_annealed",
        1500,
        dynamics(),
        _flat,
        PARTITIONS,
        2,
        "systematic",
        layers=1,
        refine_std=refine,
    )
    assert flt.n == 500 and particles_for_budget("partitioned_annealed", 1500, 2, 1) == 750
    gens = make_generators(0, 2)
    state = flt.init(torch.zeros(4), torch.zeros(4), gens)
    out = flt.step(state, None, gens)
    assert out.diagnostics.ess.shape == (2, 3) and out.diagnostics.likelihood_calls == 1500
    moved = out.particles - state.particles  # partition moves + the refine move, (R, N, D)
    q = dynamics().std
    expected = torch.sqrt(q**2 + torch.tensor(refine) ** 2)
    torch.testing.assert_close(moved.flatten(0, 1).std(0), expected, atol=0.03, rtol=0)


def test_partitioned_annealed_exponent_sharpens_the_final_weights() -> None:
    z = torch.tensor(simulate(1)[0], dtype=torch.float32)
    states = {}
    for exponent in (1.0, 2.0):
        flt = FILTERS["partitioned_annealed"](
            dynamics(), log_likelihood, None, "systematic", 300, 2, layers=1, exponent=exponent
        )
        gens = make_generators(5, 2)
        states[exponent] = flt.step(flt.init(torch.zeros(4), torch.ones(4), gens), z, gens)
    one, two = states[1.0], states[2.0]
    torch.testing.assert_close(one.particles, two.particles)  # the same draws
    # one partition: its likelihood is the toy's partition 0 (the filter asks for partition=0)
    expected = torch.log_softmax(2.0 * log_likelihood(two.particles, z, 0), dim=-1)
    torch.testing.assert_close(two.log_weights, expected, atol=1e-4, rtol=0)
    assert (two.ess() < one.ess()).all()


def _box_walk(std: float) -> RandomWalk:
    """The toy's four DOFs in the box [-1, 3], every std ``std``."""
    return RandomWalk(torch.full((4,), std), torch.full((4,), -1.0), torch.full((4,), 3.0))


def test_partitioned_annealed_reseed_redraws_limb_dofs_uniformly_within_their_limits() -> None:
    """reseed 0.2, a walk too small to see, flat weights: in the second partition a share
    0.2 of each DOF's values is redrawn, uniform in [-1, 3] (mean 1, variance 16/12), each
    DOF on its own; the first partition (the root's) is never redrawn."""
    flt = FILTERS["partitioned_annealed"](
        _box_walk(1e-6), _flat, PARTITIONS, "systematic", 20000, 2, layers=1, reseed=0.2
    )
    gens = make_generators(0, 2)
    state = flt.init(torch.zeros(4), torch.zeros(4), gens)
    x = flt.step(state, None, gens).particles  # (R, N, 4)
    redrawn = x.abs() > 1e-3
    assert not redrawn[..., :2].any()
    torch.testing.assert_close(
        redrawn[..., 2:].double().mean((0, 1)), torch.full((2,), 0.2, dtype=torch.float64),
        atol=0.01, rtol=0,
    )  # fmt: skip
    both = (redrawn[..., 2] & redrawn[..., 3]).double().mean()
    assert abs(float(both) - 0.04) < 0.005  # independent per DOF, not per particle
    values = x[..., 2:][redrawn[..., 2:]].double()
    assert values.min() >= -1.0 and values.max() <= 3.0
    assert abs(float(values.mean()) - 1.0) < 0.03 and abs(float(values.var()) - 16 / 12) < 0.05


def _bump(particles: torch.Tensor, _z: Any, partition: int | None) -> torch.Tensor:
    """A narrow bump (std 0.2) at (0, 0, 2, 2) on a flat floor: far from it the likelihood
    has no slope (a limb that overlaps nothing of its image), over partitions 0..partition."""
    peak = torch.tensor([0.0, 0.0, 2.0, 2.0], dtype=particles.dtype)
    terms = torch.log(1e-3 + torch.exp(-0.5 * ((particles - peak) / 0.2) ** 2))
    if partition is not None:
        terms = terms[..., torch.cat(PARTITIONS[: partition + 1])]
    return terms.sum(dim=-1)


def test_partitioned_annealed_reseed_finds_a_limb_the_walk_lost() -> None:
    """The limb's DOFs start 3 units from the bump with a walk of std 0.02: the walk alone
    stays lost (no slope to follow), the reseeded filter jumps onto the bump within ten
    frames (the mechanism, not the tuning: reseed 0.05)."""
    start = torch.tensor([0.0, 0.0, -1.0, -1.0])
    means = {}
    for reseed in (0.0, 0.05):
        flt = FILTERS["partitioned_annealed"](
            _box_walk(0.02), _bump, PARTITIONS, "systematic", 400, 2, layers=1, reseed=reseed
        )
        gens = make_generators(3, 2)
        state = flt.init(start, torch.full((4,), 0.02), gens)
        for _ in range(10):
            state = flt.step(state, None, gens)
        means[reseed] = state.mmse()[..., 2:]  # (R, 2)
    assert (means[0.0] < -0.8).all()
    assert ((means[0.05] - 2.0).abs() < 0.2).all()


#: Two poses of the toy whose second partition (DOFs 2, 3) the reseed may take.
TOY_POSES = torch.tensor([[0.0, 0.0, 2.0, 2.0], [0.0, 0.0, -0.5, 1.0]])


def test_partitioned_annealed_reseed_from_poses_sets_the_whole_limb() -> None:
    """reseed 0.2 from two poses, a walk too small to see, flat weights: in the second
    partition a share 0.2 of the children take one of the poses' values for both of its
    DOFs at once (not each on its own), each pose about half of them; the first partition
    (the root's) is never redrawn."""
    flt = FILTERS["partitioned_annealed"](
        _box_walk(1e-6), _flat, PARTITIONS, "systematic", 20000, 2, layers=1, reseed=0.2,
        reseed_poses=TOY_POSES,
    )  # fmt: skip
    gens = make_generators(0, 2)
    state = flt.init(torch.zeros(4), torch.zeros(4), gens)
    x = flt.step(state, None, gens).particles  # (R, N, 4)
    redrawn = x.abs() > 1e-3
    assert not redrawn[..., :2].any()
    assert torch.equal(redrawn[..., 2], redrawn[..., 3])  # the limb as one
    assert abs(float(redrawn[..., 2].double().mean()) - 0.2) < 0.01
    limb = x[..., 2:][redrawn[..., 2]]  # (J, 2)
    near = (limb[:, None, :] - TOY_POSES[None, :, 2:]).abs().amax(-1) < 1e-3  # (J, 2)
    assert bool(near.any(-1).all())
    assert abs(float(near[:, 0].double().mean()) - 0.5) < 0.03


def test_partitioned_annealed_reseed_from_poses_finds_a_limb_at_a_pose() -> None:
    """The bump test's lost limb (3 units off, walk std 0.02), reseed 0.02 from poses: with
    a pose near the bump among them the filter is on the bump within ten frames; with only
    the other pose it stays off (the draw goes to the poses, not anywhere in the limits)."""
    start = torch.tensor([0.0, 0.0, -1.0, -1.0])
    means = {}
    for name, poses in (("near", TOY_POSES + torch.tensor([0.0, 0.0, 0.1, -0.1])),
                        ("other", TOY_POSES[1:])):  # fmt: skip
        flt = FILTERS["partitioned_annealed"](
            _box_walk(0.02), _bump, PARTITIONS, "systematic", 400, 2, layers=1, reseed=0.02,
            reseed_poses=poses,
        )  # fmt: skip
        gens = make_generators(3, 2)
        state = flt.init(start, torch.full((4,), 0.02), gens)
        for _ in range(10):
            state = flt.step(state, None, gens)
        means[name] = state.mmse()[..., 2:]  # (R, 2)
    assert ((means["near"] - 2.0).abs() < 0.2).all()
    assert ((means["other"] - 2.0).abs() > 1.0).all()


@pytest.mark.parametrize(
    ("option", "value", "words"),
    [
        ("reseed", 1.0, "expected a number in \\[0, 1\\)"),
        ("reseed", -0.1, "expected a number in"),
        ("scales", (0.5, -1.0), "expected a list of numbers > 0"),
        ("scales", "wide", "expected a list"),
        ("exponent", 0.0, "expected a number > 0"),
        ("survival", "half", "expected a number in"),
        ("layers", 1.5, "expected an integer"),
        ("refine_std", [0.1, -0.1, 0.0, 0.0], "refine_std: got"),
        ("refine_std", [0.1, 0.1], "expected 4 finite numbers"),
        ("refine_std", "wide", "expected numbers"),
        ("reseed_poses", torch.zeros(3), "reseed_poses: got shape \\(3,\\), expected \\(K, 4\\)"),
        ("reseed_poses", torch.zeros(0, 4), "expected \\(K, 4\\) poses, K >= 1"),
    ],
)
def test_partitioned_annealed_refuses_bad_options(option: str, value: Any, words: str) -> None:
    with pytest.raises(InputError, match=words):
        FILTERS["partitioned_annealed"](dynamics(), log_likelihood, None, n=10, **{option: value})
