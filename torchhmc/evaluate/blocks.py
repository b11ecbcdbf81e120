"""Repetition blocks: a job's runs split over several renderings of its clip, then joined.

With one rendering per clip every run of a job sees the same images, so the
intervals over runs say nothing about how a filter fares on another rendering
of the same motion (another subject's girth and clothes, other sensor noise).
``renderings: K`` (conf/evaluate.yaml, set by the study preset) splits the R
runs into K contiguous blocks (sizes as even as possible, :func:`block_sizes`);
block k tracks rendering k of the clip (its rendering seed from
:func:`torchhmc.evaluate.sequences.rendering_entry`) with its own generators
(:func:`block_seed`). Every job of the study splits the same way, so run r of
two filters sees the same rendering and starts from the same seed: the paired
statistics (torchhmc.evaluate.paired) stay paired. K = 1 is the plain job.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from torchhmc.pipeline.tracking import TrackResult


def block_sizes(runs: int, renderings: int) -> list[int]:
    """The runs of each of ``renderings`` blocks: R split as evenly as possible, larger first."""
    if not 1 <= renderings <= runs:
        raise ValueError(f"renderings must be in 1..runs={runs}, got {renderings}")
    return [len(b) for b in np.array_split(np.arange(runs), renderings)]


def block_seed(seed: int, renderings: int, block: int) -> int:
    """Block ``block``'s tracking seed: ``seed`` itself with one block, else seed * K + block,
    so that the blocks' generator streams (torchhmc.filters.rng.seeded_generators) differ
    from each other and from those of any other study seed."""
    return seed if renderings == 1 else seed * renderings + block


def join_results(results: Sequence[TrackResult]) -> TrackResult:
    """One job's result from its blocks' (same frames, same joints), runs in block order.

    Per-run arrays are concatenated along the runs; per-frame ones: the likelihood
    calls are averaged over the runs, the seconds summed (the job's wall time); the
    truth's log-likelihood (T,) is block 0's (each block has its own rendering: the
    search diagnostic is made per block, :func:`join_search`).
    """
    if len(results) == 1:
        return results[0]
    first = results[0]
    if any(r.names != first.names or r.joints.shape[1:] != first.joints.shape[1:] for r in results):
        raise ValueError("blocks of one job must track the same frames and joints")
    runs = np.array([r.joints.shape[0] for r in results], dtype=float)

    def cat(name: str, axis: int = 0) -> np.ndarray | None:
        parts = [getattr(r, name) for r in results]
        return None if any(p is None for p in parts) else np.concatenate(parts, axis=axis)

    return TrackResult(
        poses=np.concatenate([r.poses for r in results]),
        joints=np.concatenate([r.joints for r in results]),
        names=first.names,
        ess=np.concatenate([r.ess for r in results], axis=1),
        calls=np.average(np.stack([r.calls for r in results]), axis=0, weights=runs),
        seconds=np.sum([r.seconds for r in results], axis=0),
        error_mm=cat("error_mm"),
        exponents=cat("exponents", axis=1),
        estimate_log_l=cat("estimate_log_l"),
        truth_log_l=first.truth_log_l,
    )


def join_search(values: Sequence[dict[str, float]], runs: Sequence[int]) -> dict[str, float]:
    """The blocks' search diagnostics (each ``SearchDiagnostic.as_dict()``, or {} without one)
    joined: the shares and means weighted by the blocks' runs (frames are the same)."""
    if not values or any(not v for v in values):
        return {}
    weights = np.asarray(runs, dtype=float)
    return {k: float(np.average([v[k] for v in values], weights=weights)) for k in values[0]}
