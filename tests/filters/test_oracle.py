"""Every filter against an exact answer on the linear-Gaussian toy model.

CONDENSATION, QRS and the partitioned filters must approach the Kalman mean
as N grows; APF and PARTITIONED ANNEALED target annealed densities instead, so
each must approach its own N -> infinity limit (computed in closed form in
filter_toy.py); with one layer PARTITIONED ANNEALED is the Kalman filter. Run with
``-s`` to see the measured errors.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from filter_toy import (
    PARTITIONS,
    PRIOR_MEAN,
    PRIOR_STD,
    Q_STD,
    R_STD,
    WIDE,
    apf_limit_means,
    dynamics,
    kalman_means,
    log_likelihood,
    partitioned_annealed_limit_means,
    simulate,
)
from filter_toy import track as run_filter

from torchhmc.filters import FILTERS, RandomWalk
from torchhmc.filters.rng import seeded_generators

FRAMES = 8
RUNS = 16
SMALL, LARGE = 30, 2000


def rms(est: np.ndarray, exact: np.ndarray) -> float:
    """RMS over frames, runs and DOFs of est (T, R, D) against exact (T, D)."""
    return float(np.sqrt(np.mean((est - exact[:, None, :]) ** 2)))


@pytest.mark.parametrize("name", list(FILTERS))
def test_mmse_approaches_the_exact_mean(name: str) -> None:
    zs = simulate(FRAMES)
    limits = {"apf": apf_limit_means, "partitioned_annealed": partitioned_annealed_limit_means}
    exact = limits.get(name, kalman_means)(zs)
    errs = {}
    for n in (SMALL, LARGE):
        flt = FILTERS[name](dynamics(), log_likelihood, PARTITIONS, "multinomial", n, RUNS)
        errs[n] = rms(run_filter(flt, zs, seed=1), exact)
    print(
        f"\n{name}: RMS error vs exact mean, "
        f"N={SMALL}: {errs[SMALL]:.4f}, N={LARGE}: {errs[LARGE]:.4f}"
    )
    assert errs[LARGE] < 0.4 * errs[SMALL]
    # The posterior std is about 0.2; N = 2000 leaves a Monte Carlo error near 0.01.
    assert errs[LARGE] < 0.03


@pytest.mark.parametrize("name", ["condensation", "partitioned_qrs"])
def test_one_step_on_the_device(name: str, device: torch.device, dtype: torch.dtype) -> None:
    """One step on --device and --dtype, as the tracker runs it there: generators on the
    device, the particles and weights stay there, the estimate is the Kalman mean."""
    z = simulate(1)  # (1, D)
    exact = kalman_means(z)
    std = torch.tensor(Q_STD, dtype=dtype, device=device)
    walk = RandomWalk(std, torch.full_like(std, -WIDE), torch.full_like(std, WIDE))
    flt = FILTERS[name](walk, log_likelihood, PARTITIONS, "systematic", 4000, RUNS)
    gens = seeded_generators(0, RUNS, device)
    state = flt.init(torch.tensor(PRIOR_MEAN), torch.tensor(PRIOR_STD), gens)
    state = flt.step(state, torch.tensor(z[0], dtype=dtype, device=device), gens)
    for tensor in (state.particles, state.log_weights):
        assert tensor.device.type == device.type and tensor.dtype == dtype
    assert state.particles.shape == (RUNS, 4000, 4)
    est = state.mmse()[None].cpu().double().numpy()  # (1, R, D)
    print(f"\n{name} on {device}, {dtype}: RMS error vs the Kalman mean {rms(est, exact):.4f}")
    assert rms(est, exact) < 0.03  # the posterior std is about 0.2; N = 4000 leaves about 0.01


@pytest.mark.parametrize("name", ["partitioned", "partitioned_qrs"])
def test_cumulative_weighting_converges_to_the_wrong_posterior(name: str) -> None:
    """Table 1 line 9 with cumulative l_m counts partition 0's factor twice.

    Resampled by f_0 and then weighted by f_0 f_1, the cloud follows p f_0^2 f_1:
    a Kalman filter whose partition-0 observation variance is halved. The
    cumulative filter must approach that one, the incremental one the true Kalman.
    """
    zs = simulate(FRAMES)
    doubled = R_STD.copy()
    doubled[PARTITIONS[0].numpy()] /= np.sqrt(2.0)
    true, wrong = kalman_means(zs), kalman_means(zs, doubled)
    est = {}
    for weighting in ("incremental", "cumulative"):
        flt = FILTERS[name](
            dynamics(), log_likelihood, PARTITIONS, "multinomial", 10_000, RUNS, weighting=weighting
        )
        est[weighting] = run_filter(flt, zs, seed=1)
    gap = float(np.sqrt(np.mean((true - wrong) ** 2)))
    inc = {"true": rms(est["incremental"], true), "wrong": rms(est["incremental"], wrong)}
    cum = {"true": rms(est["cumulative"], true), "wrong": rms(est["cumulative"], wrong)}
    print(
        f"\n{name} N=10000: incremental vs Kalman {inc['true']:.4f}"
        f" (vs halved-R {inc['wrong']:.4f});"
        f" cumulative vs halved-R Kalman {cum['wrong']:.4f} (vs Kalman {cum['true']:.4f});"
        f" gap between the two exact means {gap:.4f}"
    )
    assert inc["true"] < 0.5 * inc["wrong"]
    assert cum["wrong"] < 0.5 * cum["true"]


def test_partitioned_annealed_with_one_layer_is_bayesian() -> None:
    """One layer per partition: PARTITIONED's incremental weighting, so the Kalman mean;
    two layers: its own limit, which is not the Kalman mean (the test has power)."""
    zs = simulate(FRAMES)
    flt = FILTERS["partitioned_annealed"](
        dynamics(), log_likelihood, PARTITIONS, "multinomial", LARGE, RUNS, layers=1
    )
    one = rms(run_filter(flt, zs, seed=1), kalman_means(zs))
    gap = rms(partitioned_annealed_limit_means(zs, layers=2)[:, None], kalman_means(zs))
    print(f"\npartitioned_annealed L=1 vs Kalman {one:.4f}; L=2 limit vs Kalman {gap:.4f}")
    assert one < 0.03 and gap > 3 * one


def test_partitioned_annealed_refine_stage_adds_its_diffusion_before_the_update() -> None:
    """The whole-body refine stage, weighted by l(x') / l(x) over its parent, leaves the
    posterior of a Kalman filter whose process noise on the refined DOFs is
    q^2 + refine_std^2 (the parents' l(x) cancels their weight). The plain Kalman mean
    is far from that limit, so a stage that moved nothing, or weighted by l(x') alone,
    would fail. The refined DOFs (one of each partition) are those whose observation
    noise exceeds the predicted spread: elsewhere the ratio weights have infinite
    variance and N = 2000 is far from the limit (a property of the weight, not a bug)."""
    zs = simulate(FRAMES)
    refine = np.array([0.0, 0.3, 0.0, 0.4])
    flt = FILTERS["partitioned_annealed"](
        dynamics(),
        log_likelihood,
        PARTITIONS,
        "multinomial",
        LARGE,
        RUNS,
        layers=1,
        refine_std=torch.tensor(refine, dtype=torch.float32),
    )
    exact = kalman_means(zs, q_std=np.sqrt(Q_STD**2 + refine**2))
    err = rms(run_filter(flt, zs, seed=1), exact)
    gap = rms(kalman_means(zs)[:, None], exact)
    print(
        f"\npartitioned_annealed refine stage vs its Kalman limit {err:.4f}; plain Kalman {gap:.4f}"
    )
    assert err < 0.03 and gap > 3 * err
