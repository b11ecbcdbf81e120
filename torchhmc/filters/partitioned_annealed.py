"""PARTITIONED ANNEALED: torchhmc's own filter, beyond the paper.

Partitioned sampling along the kinematic tree, with annealing inside each
partition. The partitions are the body's ``limbs`` set by default (torso and
head, then the legs, then each arm: see conf/body/cones22.yaml), so a limb is
resampled by its own fit, not by the fit of the whole body, and a leg that
fits well is not thrown away because an arm of the same particle does not.

Per frame, for each partition m in order and each layer l = 0 .. L-1:

1. resample by the current weights (the first layer of partition 0 by the
   previous frame's final weights);
2. move partition m's DOFs by the random walk, its std scaled by
   ``noise_decay ** l`` (the search narrows layer by layer, as in an APF) and
   by the child's entry of ``scales``: child i uses ``scales[i % S]``, so the
   children of one parent search near it (a small scale refines a pose that
   is nearly right) and far from it (a large one follows a fast limb or finds
   a lost one) in the same stage;
3. evaluate the intermediate likelihood l_m (the segments partitions 0..m
   place) and take its increment over the parent's l_{m-1}, the factor that
   partition m adds (MacCormick & Isard's weighting, as PARTITIONED's
   ``incremental`` mode; no extra call, partition m's move leaves l_{m-1} as it was);
4. weight by that increment raised to beta_l, where beta_l is found by
   bisection so that the survival rate ``(sum w)^2 / (N sum w^2)`` is
   ``survival`` (Deutscher & Reid), except in the last layer of a partition,
   which weights by the increment times ``exponent`` (a fixed tempering: 1
   keeps the partition's own likelihood factor, 2 squares it, sharpening the
   selection where the cue's peak is shallow).

Then, with ``refine_std`` (D,) set, one refine stage over the whole body:

5. resample by the last weights, move the DOFs whose ``refine_std`` is > 0 by a
   random walk of that std (per frame; times the child's scale), score the whole
   body and weight by the increment l(x') / l(x) over the parent, untempered.
   It is there for the heading: the torso stage scores the torso and head, two
   cones that look nearly the same from every side, so it cannot see the body
   turn; the whole body can (legs, arms, the face's skin blob). On the toy
   linear-Gaussian model the stage's limit is the Kalman filter whose process
   noise on the refined DOFs is q^2 + refine_std^2: the parents' l(x) cancels
   their own weight, so the stage acts as more diffusion before the update.

N evaluations per layer and partition, and N in the refine stage, so
N = budget / (M L + 1) with the refine stage, budget / (M L) without. The
estimate is the weighted mean of the final set (FilterState.mmse), as for the
paper's filters.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import torch

from torchhmc.errors import InputError
from torchhmc.field_checks import check, integer, number, numbers
from torchhmc.filters.annealing_moves import temper
from torchhmc.filters.base import LogLikelihoodFn, ParticleFilter
from torchhmc.filters.dynamics import RandomWalk
from torchhmc.filters.noise import NoiseSource
from torchhmc.filters.partitioned import incremental_log_weights
from torchhmc.filters.rng import Generators, check_generators, per_run_rand
from torchhmc.filters.state import (
    Diagnostics,
    FilterState,
    effective_sample_size,
    normalise_log_weights,
)


class PartitionedAnnealed(ParticleFilter):
    """Partitioned annealed filter; arguments as :class:`ParticleFilter` plus
    ``layers`` (L per partition), ``survival`` (the target rate of the tempered
    layers), ``noise_decay`` (std factor per layer), ``scales`` (the children's
    std factors, in turn), ``exponent`` (the last layer's tempering) and
    ``refine_std`` ((D,) per-frame std of the whole-body refine stage, radians
    and metres, 0 for a DOF it leaves; None: no such stage); see the module
    docstring. The defaults are the plain annealed form; conf/filter holds the
    tuned settings."""

    def __init__(
        self,
        dynamics: RandomWalk,
        likelihood: LogLikelihoodFn,
        partitions: Sequence[torch.Tensor] | None = None,
        resampler: str = "systematic",
        n: int = 100,
        runs: int = 1,
        *,
        noise: NoiseSource | None = None,
        layers: int = 2,
        survival: float = 0.5,
        noise_decay: float = math.sqrt(0.5),
        scales: Sequence[float] = (1.0,),
        exponent: float = 1.0,
        refine_std: Sequence[float] | torch.Tensor | None = None,
        reseed: float = 0.0,
        reseed_poses: torch.Tensor | None = None,
    ) -> None:
        super().__init__(dynamics, likelihood, partitions, resampler, n, runs, noise=noise)
        for key, rule, value in (
            ("layers", integer(minimum=1, expected="an integer >= 1"), integer().coerce(layers)),
            ("survival", number(above=0, below=1), survival),
            ("noise_decay", number(above=0, maximum=1), noise_decay),
            ("exponent", number(above=0), exponent),
            ("reseed", number(0, below=1), reseed),
            ("scales", numbers(positive=True), scales),
        ):
            check(rule, value, "filter", key)
        self.layers = int(layers)
        self.survival = float(survival)
        self.noise_decay = float(noise_decay)
        self.exponent = float(exponent)
        self.reseed = float(reseed)
        self.reseed_poses: torch.Tensor | None = None
        if reseed_poses is not None:
            like = dynamics.std
            poses = torch.as_tensor(reseed_poses, dtype=like.dtype, device=like.device)
            if poses.ndim != 2 or poses.shape[-1] != dynamics.dim or poses.shape[0] < 1:
                raise InputError(
                    "filter",
                    "reseed_poses",
                    f"got shape {tuple(poses.shape)}, expected (K, {dynamics.dim}) poses, K >= 1",
                )
            self.reseed_poses = poses
        # each partition's distinct configurations of the reseed's poses (K_m, |dofs|),
        # found once (torch.unique waits for the device)
        self._reseed_targets = (
            None
            if self.reseed_poses is None
            else [torch.unique(self.reseed_poses[:, d], dim=0) for d in self.partitions]
        )
        # Child i moves with std x scales[i % S]: parents' children are contiguous after
        # resampling, so a parent with several children searches near and far at once.
        pattern = torch.tensor(
            [float(v) for v in scales], dtype=dynamics.std.dtype, device=dynamics.std.device
        )
        self.child_scale = pattern.repeat(n // len(scales) + 1)[:n].unsqueeze(-1)  # (N, 1)
        self.refine_walk: RandomWalk | None = None
        self.refine_dofs: torch.Tensor | None = None
        if refine_stage_wanted(refine_std):
            std = torch.as_tensor(refine_std, dtype=dynamics.std.dtype, device=dynamics.std.device)
            if std.shape != dynamics.std.shape or not bool(torch.isfinite(std).all()):
                raise InputError(
                    "filter",
                    "refine_std",
                    f"got shape {tuple(std.shape)}, expected {dynamics.dim} finite numbers >= 0",
                )
            self.refine_walk = RandomWalk(std, dynamics.lower, dynamics.upper, dynamics.limit_mode)
            self.refine_dofs = torch.nonzero(std > 0).flatten()

    @classmethod
    def stages_per_frame(cls, partitions: int, layers: int, **options: Any) -> int:
        refine = refine_stage_wanted(options.get("refine_std"))
        return partitions * layers + int(refine)

    def step(self, state: FilterState, observation: Any, generators: Generators) -> FilterState:
        """One frame: L layers in each partition, then the refine stage if any;
        diagnostics hold the ESS of every stage (R, M L [+ 1]) and the tempered
        layers' exponents (R, M (L - 1))."""
        gens = check_generators(generators, self.runs)
        x, log_w = state.particles, state.log_weights
        base: torch.Tensor | None = None  # (R, N) log l_{m-1} of each particle
        ess, betas = [], []
        for m, dofs in enumerate(self.partitions):
            for layer in range(self.layers):
                parents = self._parents(log_w, gens)
                scale = self.child_scale * self.noise_decay**layer
                moved = self._children(x, parents, dofs, gens, scale)
                if m > 0 and layer == 0 and self.reseed > 0:
                    if self.reseed_poses is None:
                        moved = self._reseed(moved, dofs, gens)
                    else:
                        moved = self._reseed_from_poses(moved, x, parents, m, gens)
                x = moved
                if base is not None:
                    base = torch.gather(base, 1, parents)
                log_l = self._evaluate(x, observation, m)
                increment = log_l if base is None else incremental_log_weights(log_l, base)
                if layer < self.layers - 1:
                    beta, tempered = temper(increment, self.survival)
                    increment = tempered.to(log_l.dtype)
                    betas.append(beta.to(log_l.dtype))
                elif self.exponent != 1.0:
                    increment = self.exponent * increment
                log_w = normalise_log_weights(increment)
                ess.append(effective_sample_size(log_w))
            base = log_l
        if self.refine_walk is not None and base is not None:
            parents = self._parents(log_w, gens)
            x = self._children(
                x, parents, self.refine_dofs, gens, self.child_scale, dynamics=self.refine_walk
            )
            # The last partition's l_m is the whole body's, so the parents' scores serve.
            log_l = self._evaluate(x, observation, None)
            log_w = normalise_log_weights(
                incremental_log_weights(log_l, torch.gather(base, 1, parents))
            )
            ess.append(effective_sample_size(log_w))
        diag = Diagnostics(
            ess=torch.stack(ess, dim=-1),
            exponents=(
                torch.stack(betas, dim=-1) if betas else torch.zeros(self.runs, 0, device=x.device)
            ),
            likelihood_calls=self.n * len(ess),
        )
        return FilterState(x, log_w, diag)

    def _reseed(self, x: torch.Tensor, dofs: torch.Tensor, gens: Generators) -> torch.Tensor:
        """x (R, N, D) with each of ``dofs``' values redrawn, with probability ``reseed``
        and independently, uniformly within the DOF's limits: a jump that the random walk
        cannot make (a shin folded up behind the thigh comes back in one frame)."""
        shape = (self.n, len(dofs))
        redraw = per_run_rand(gens, shape, x.device, x.dtype) < self.reseed
        lower, upper = self.dynamics.lower[dofs], self.dynamics.upper[dofs]
        fresh = lower + per_run_rand(gens, shape, x.device, x.dtype) * (upper - lower)
        x = x.clone()
        x[..., dofs] = torch.where(redraw, fresh, x[..., dofs])
        return x

    def _reseed_from_poses(
        self,
        moved: torch.Tensor,
        previous: torch.Tensor,
        parents: torch.Tensor,
        m: int,
        gens: Generators,
    ) -> torch.Tensor:
        """moved (R, N, D) with, for a share ``reseed`` of the children (each on its own),
        partition m's DOFs set to one of the distinct configurations that
        ``reseed_poses`` give them (drawn uniformly) plus the child's own walk step (its
        value minus its parent's, in ``previous`` (R, N_prev, D) by ``parents`` (R, N)),
        within the limits: a jump of the whole limb to a pose people take (an arm raised,
        a leg straight), near which the walk then searches."""
        assert self._reseed_targets is not None
        dofs, targets = self.partitions[m], self._reseed_targets[m]  # targets (K, |dofs|)
        shape = (self.n, 1)
        redraw = per_run_rand(gens, shape, moved.device, moved.dtype) < self.reseed  # (R, N, 1)
        pick = per_run_rand(gens, shape, moved.device, moved.dtype) * targets.shape[0]
        chosen = targets[pick.long().clamp(max=targets.shape[0] - 1).squeeze(-1)]  # (R, N, |dofs|)
        index = parents.unsqueeze(-1).expand(-1, -1, len(dofs))
        step = moved[..., dofs] - torch.gather(previous[..., dofs], 1, index)
        lower, upper = self.dynamics.lower[dofs], self.dynamics.upper[dofs]
        fresh = torch.minimum(torch.maximum(chosen + step, lower), upper)
        moved = moved.clone()
        moved[..., dofs] = torch.where(redraw, fresh, moved[..., dofs])
        return moved


def refine_stage_wanted(refine_std: Sequence[float] | torch.Tensor | None) -> bool:
    """Whether ``refine_std`` asks for the refine stage: some DOF's std is > 0.

    A negative or non-numeric entry is refused (InputError naming ``refine_std``)."""
    if refine_std is None:
        return False
    try:
        std = torch.as_tensor(refine_std, dtype=torch.float64)
    except (TypeError, ValueError, RuntimeError):
        raise InputError(
            "filter", "refine_std", f"got {refine_std!r}, expected numbers >= 0"
        ) from None
    if std.ndim != 1 or bool((std < 0).any()) or bool(torch.isnan(std).any()):
        raise InputError("filter", "refine_std", f"got {refine_std!r}, expected (D,) numbers >= 0")
    return bool((std > 0).any())
