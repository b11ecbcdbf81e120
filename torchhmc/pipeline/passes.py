"""More tracking passes for the ``passes:K`` smoother: after the forward run, the same
filter tracks the frames again backwards in time (and forwards again, in turn, K - 1
passes in all), each pass started from the previous one's cloud at its last frame.
Every pass's final cloud of every frame is scored with the full likelihood; the union
of the passes' clouds is the support torchhmc.filters.smoothing smooths over
(``grid_log_weights``), so a pose the later pass found where the forward run had lost
the body can carry the estimate.

Why backwards: a random walk is its own reverse, so the same filter serves both
directions; a limb the forward run lost at frame t is often held by a pass that comes
to t from the other side, where it was still clear.

Cost per pass and frame, per run: the filter's own budget (its step) and N calls that
score its cloud, but on its first frame, where its cloud is the previous pass's, scored
already; the first backward pass also scores the forward run's cloud, N calls a frame.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import torch

from torchhmc.filters.rng import seeded_generators
from torchhmc.filters.state import Diagnostics, FilterState
from torchhmc.pipeline.fit_move import fit_move, move_targets
from torchhmc.pipeline.tracking import LoopSettings
from torchhmc.sequence.loader import SequenceFolder


@dataclass(frozen=True)
class PassClouds:
    """The clouds of every pass, frame by frame.

    particles: (T, R, K N, D) float32 CPU, radians and metres: frame t's final cloud
    of pass 0 (the forward run), then pass 1's, ...; log_likelihood: (T, R, K N)
    float64, each point's full log-likelihood in frame t; likelihood_calls_per_frame:
    per run, the passes after the first (their steps and the scoring); seconds: their
    wall time.
    """

    particles: torch.Tensor
    log_likelihood: torch.Tensor
    likelihood_calls_per_frame: float
    seconds: float


def more_passes(
    sequence: SequenceFolder,
    loop: LoopSettings,
    clouds: tuple[torch.Tensor, torch.Tensor],
    passes: int,
    should_stop: Callable[[], bool] | None = None,
    on_frame: Callable[[int, int], None] | None = None,
) -> PassClouds | None:
    """Track frames [loop.start, loop.start + T) ``passes - 1`` more times, backwards
    first, after the forward run whose clouds are ``clouds``: particles (T, R, N, D)
    and log-weights (T, R, N). Pass k's generators are seeded ``loop.seed + k``.
    ``on_frame(done, total)`` after every frame; ``should_stop`` asked after every
    frame: True drops the passes (None is returned; the forward run stands)."""
    if passes < 2:
        raise ValueError(f"passes {passes}, expected >= 2")
    began = time.perf_counter()
    forward, forward_log_w = clouds
    frames, runs, n = forward.shape[:3]
    first, stop = loop.start, loop.start + frames
    std = loop.particle_filter.dynamics.std
    masks = loop.observer.reads_masks
    supports, scores = [forward], [torch.empty(frames, runs, n, dtype=torch.float64)]
    last, last_log_w = forward, forward_log_w
    calls, done, total = 0, 0, (passes - 1) * frames
    for k in range(1, passes):
        backwards = k % 2 == 1
        begin = frames - 1 if backwards else 0  # the previous pass's last frame
        generators = seeded_generators(loop.seed + k, runs, std.device)
        state = FilterState(
            last[begin].to(std.device, std.dtype),
            last_log_w[begin].to(std.device, std.dtype),
            Diagnostics.empty(runs, std.device),
        )
        particles, log_w = torch.empty_like(forward), torch.empty_like(forward_log_w)
        score = torch.empty(frames, runs, n, dtype=torch.float64)
        order = (
            sequence.frames_backwards(first, stop, masks=masks)
            if backwards
            else sequence.frames(first, stop, masks=masks)
        )
        for frame in order:
            t = frame.index - first
            observation = loop.observer.observe(frame)
            with torch.inference_mode():
                prepared = loop.likelihood.prepare(observation)
                if k == 1:  # the forward run's cloud, in the same prepared frame
                    scores[0][t] = (
                        loop.likelihood(forward[t].to(std.device, std.dtype), prepared)
                        .double()
                        .cpu()
                    )
                    calls += n
                if t == begin:  # the previous pass's cloud there, scored already
                    score[t] = scores[-1][t]
                else:
                    state = loop.particle_filter.step(state, prepared, generators)
                    if loop.moves(t):  # every pass tracks as the forward run did
                        state, _ = fit_move(
                            loop.model,
                            loop.likelihood,
                            loop.fit_move,
                            state,
                            move_targets(observation.silhouette),
                            prepared,
                        )
                    calls += state.diagnostics.likelihood_calls
                    score[t] = loop.likelihood(state.particles, prepared).double().cpu()
                    calls += n
                particles[t] = state.particles.float().cpu()
                log_w[t] = state.log_weights.float().cpu()
            done += 1
            if on_frame is not None:
                on_frame(done, total)
            if should_stop is not None and should_stop():
                return None
        supports.append(particles)
        scores.append(score)
        last, last_log_w = particles, log_w
    return PassClouds(
        torch.cat(supports, dim=2),
        torch.cat(scores, dim=2),
        calls / frames,
        time.perf_counter() - began,
    )
