"""Record every filter's particles and weights, or check them against a record bit for bit.

For a refactor of torchhmc/filters that must not change any result: run
``record`` before it and ``compare`` after it. Each of the six filters (with
its options varied: weighting, sobol_seed, resampler, layers, the refine
stage) runs a few frames with fixed seeds on the linear-Gaussian toy model
(tests/filters/filter_toy.py) and on a rendered scene scored by the real
likelihood; the record holds the particles (R, N, D) and log-weights (R, N)
after init and after every step. ``compare`` requires torch.equal on every one.

    OMP_NUM_THREADS=1 .venv/bin/python scripts/filter_identity.py record /tmp/before.pt
    OMP_NUM_THREADS=1 .venv/bin/python scripts/filter_identity.py compare /tmp/before.pt
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "filters"))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # tests/scenes.py

from filter_toy import PARTITIONS, PRIOR_MEAN, PRIOR_STD, log_likelihood, simulate
from filter_toy import dynamics as toy_dynamics
from scenes import rendered_scene

from torchhmc.cues.likelihood import CueSettings, Likelihood
from torchhmc.filters import FILTERS, make_filter
from torchhmc.filters.rng import seeded_generators
from torchhmc.pipeline.filter_config import dynamics_from_config

RATES = {"translation_m_per_s": 0.75, "root_rotation_deg_per_s": 120.0, "rotation_deg_per_s": 240.0}

#: (label, filter name, make_filter keywords): every filter, and its options varied.
CASES: list[tuple[str, str, dict[str, Any]]] = [
    ("condensation", "condensation", {}),
    ("condensation-systematic", "condensation", {"resampler": "systematic"}),
    ("qrs", "qrs", {}),
    ("qrs-seed5-residual", "qrs", {"sobol_seed": 5, "resampler": "residual"}),
    ("partitioned", "partitioned", {}),
    ("partitioned-cumulative", "partitioned", {"weighting": "cumulative"}),
    ("partitioned_qrs", "partitioned_qrs", {}),
    (
        "partitioned_qrs-cumulative-seed3-stratified",
        "partitioned_qrs",
        {"weighting": "cumulative", "sobol_seed": 3, "resampler": "stratified"},
    ),
    ("apf", "apf", {}),
    ("apf-2layers", "apf", {"layers": 2, "survival": 0.4, "noise_decay": 0.8}),
    ("partitioned_annealed", "partitioned_annealed", {"resampler": "systematic", "layers": 2}),
    (
        "partitioned_annealed-tuned",
        "partitioned_annealed",
        {"resampler": "systematic", "layers": 1, "scales": [0.7, 2.0], "exponent": 2.5},
    ),
]


def run_case(
    name: str,
    options: dict[str, Any],
    walk: Any,
    likelihood: Callable[..., torch.Tensor],
    partitions: list[torch.Tensor],
    observations: list[Any],
    prior: tuple[torch.Tensor, torch.Tensor],
    budget: int,
    runs: int,
    seed: int,
) -> Iterator[tuple[torch.Tensor, torch.Tensor]]:
    """(particles, log-weights) after init and after every frame."""
    flt = make_filter(name, budget, walk, likelihood, partitions, runs=runs, **options)
    gens = seeded_generators(seed, runs)
    state = flt.init(prior[0], prior[1], gens)
    yield state.particles, state.log_weights
    for z in observations:
        with torch.inference_mode():
            state = flt.step(state, z, gens)
        yield state.particles, state.log_weights


def record() -> dict[str, torch.Tensor]:
    """Every case's tensors by key ``world/case/seed/step/{particles,log_weights}``."""
    out: dict[str, torch.Tensor] = {}
    toy_z = [torch.tensor(z, dtype=torch.float32) for z in simulate(4)]
    toy_prior = (torch.tensor(PRIOR_MEAN), torch.tensor(PRIOR_STD))
    with tempfile.TemporaryDirectory() as tmp:
        scene = rendered_scene(
            Path(tmp), "pointing", 1.0, 0.2, seed=1, observe={"num_samples": 300}
        )
        lik = Likelihood(scene.model, scene.rig, CueSettings())
        prepared = [lik.prepare(o) for o in scene.observations[1:4]]
        walk = dynamics_from_config(RATES, scene.model, "identity", fps=25.0)
        real_prior = (scene.poses[0], walk.std * 0.5)
        real_parts = [torch.tensor(dofs) for _, dofs in scene.model.spec.partitions]
        # PARTITIONED ANNEALED's refine stage: the heading, as conf/filter has it.
        refine = torch.zeros_like(walk.std)
        refine[scene.model.spec.dof_index("root_rz")] = 0.17
        cases = [*CASES, ("partitioned_annealed-refine", "partitioned_annealed", {})]
        for label, name, options in cases:
            for seed in (0, 7):
                toy_options = dict(options)
                real_options = dict(options)
                if label.endswith("refine"):
                    toy_options["refine_std"] = [0.0, 0.3, 0.0, 0.4]
                    real_options["refine_std"] = refine
                worlds = (
                    ("toy", toy_dynamics(), log_likelihood, PARTITIONS, toy_z, toy_prior, 120, 3),
                    ("real", walk, lik, real_parts, prepared, real_prior, 96, 2),
                )
                for world, w, like, parts, zs, prior, budget, runs in worlds:
                    opts = toy_options if world == "toy" else real_options
                    steps = run_case(name, opts, w, like, parts, zs, prior, budget, runs, seed)
                    for step, (x, log_w) in enumerate(steps):
                        key = f"{world}/{label}/{seed}/{step}"
                        out[f"{key}/particles"] = x.clone()
                        out[f"{key}/log_weights"] = log_w.clone()
    # The classes called directly, positionally, as the tests call them.
    for name in FILTERS:
        flt = FILTERS[name](toy_dynamics(), log_likelihood, PARTITIONS, "multinomial", 40, 2)
        gens = seeded_generators(2, 2)
        state = flt.init(*toy_prior, gens)
        for z in toy_z:
            state = flt.step(state, z, gens)
        out[f"direct/{name}/particles"] = state.particles.clone()
        out[f"direct/{name}/log_weights"] = state.log_weights.clone()
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mode", choices=("record", "compare"))
    parser.add_argument("path", type=Path)
    args = parser.parse_args()
    now = record()
    if args.mode == "record":
        torch.save(now, args.path)
        print(f"recorded {len(now)} tensors to {args.path}")
        return 0
    before = torch.load(args.path)
    missing = sorted(set(before) ^ set(now))
    differ = [k for k in before if k in now and not torch.equal(before[k], now[k])]
    for key in missing:
        print(f"missing on one side: {key}")
    for key in differ:
        print(f"differs: {key}")
    same = len(before) - len(differ) - len(set(before) - set(now))
    print(f"{same} of {len(before)} tensors identical (torch.equal)")
    return 1 if missing or differ else 0


if __name__ == "__main__":
    raise SystemExit(main())
