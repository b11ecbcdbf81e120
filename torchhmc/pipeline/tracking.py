"""The tracker: the one place that joins a sequence, the observer, the likelihood
and a particle filter, frame by frame.

:func:`track` streams the sequence, observes each frame, runs R independent
filter runs as one tensor, and returns the MMSE estimates (poses and joints),
the diagnostics and the speed. Writing outputs (files, TensorBoard, overlay
video) is done by :mod:`torchhmc.pipeline.outputs`, so that the study runner can
call :func:`track` without any of it.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from torchhmc.body.model import BodyModel
from torchhmc.body.spec import BodySpec
from torchhmc.cues.likelihood import Likelihood, PreparedObservation, ScoringInterrupted
from torchhmc.filters.base import ParticleFilter
from torchhmc.filters.rng import seeded_generators
from torchhmc.filters.state import FilterState
from torchhmc.initial_pose.truth_fit import TruthFits
from torchhmc.observe.observation import Observation, Observer
from torchhmc.pipeline.fit_check import FitMeter
from torchhmc.pipeline.fit_move import fit_move, move_targets
from torchhmc.pipeline.search import SearchDiagnostic, search_diagnostic
from torchhmc.pipeline.smoothing import SmoothedTrack
from torchhmc.sequence.format import GroundTruth
from torchhmc.sequence.loader import Frame, SequenceFolder

#: Seconds a frame runs before a stop request drops it (a normal frame is finished).
LONG_FRAME_S = 2.0
#: One thread, made on the first use, that makes the fit move's distance maps while the
#: filter steps (OpenCV's transform lets the filter's threads run; its own pool's size
#: is the process's: torchhmc.threads).
_MOVE_MAPS = ThreadPoolExecutor(max_workers=1, thread_name_prefix="torchhmc-move-maps")


@dataclass
class FrameRecord:
    """One frame of tracking: MMSE poses (R, D), joints (R, J, 3) metres,
    ESS per stage (R, stages), likelihood evaluations per run, seconds spent; moved:
    (R,) bool the runs whose cloud the fit move shifted (None without it)."""

    index: int
    poses: torch.Tensor
    joints: torch.Tensor
    ess: torch.Tensor
    calls: int
    seconds: float
    exponents: torch.Tensor | None = None
    estimate_log_l: torch.Tensor | None = None
    truth_log_l: float | None = None
    moved: torch.Tensor | None = None


@dataclass
class TrackResult:
    """Everything :func:`track` measured.

    poses: (R, T, D) MMSE poses, radians and metres; joints: (R, T, J, 3)
    metres (evaluation joints, ``names``); ess: (T, R, stages); calls: (T,)
    likelihood evaluations per frame and run; seconds: (T,) wall time per
    frame, everything included (decoding, observing, filtering); error_mm:
    (R, T) mean joint error per run and frame when ground truth exists;
    estimate_log_l: (R, T) and truth_log_l: (T,) the full log-likelihood of the
    estimate and of the truth's pose under each frame's observation, when the
    truth's poses were given (the search diagnostic, torchhmc.pipeline.search);
    loop_seconds: wall time of the frame loop, everything in it (the frames, the
    diagnostic's scoring, ``on_frame``), less warmup_seconds: the kernel's first
    call, made before the first frame's step (start-up, not tracking);
    fit_shares: (T', C, 3) run 0's estimate against the silhouettes of every
    ``fit_meter.every``-th frame, the first included (the
    foreground's share of the image, the share of it unexplained, the share of the
    model outside it: torchhmc.pipeline.fit_check), when a fit meter was given. clouds: with
    ``keep_clouds``, every frame's final particles (T, R, N, D) and log-weights
    (T, R, N), CPU float32; smoothed: the smoothed estimate, when one was asked for
    (torchhmc.pipeline.smoothing); moved: (R, T) bool, the frames whose cloud the fit
    move shifted, with ``LoopSettings.fit_move`` (torchhmc.pipeline.fit_move).
    """

    poses: np.ndarray
    joints: np.ndarray
    names: tuple[str, ...]
    ess: np.ndarray
    calls: np.ndarray
    seconds: np.ndarray
    error_mm: np.ndarray | None = None
    exponents: np.ndarray | None = None
    estimate_log_l: np.ndarray | None = None
    truth_log_l: np.ndarray | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    loop_seconds: float = 0.0
    warmup_seconds: float = 0.0
    fit_shares: np.ndarray | None = None
    clouds: tuple[torch.Tensor, torch.Tensor] | None = None
    smoothed: SmoothedTrack | None = None
    moved: np.ndarray | None = None

    @property
    def fps(self) -> float:
        """Frames per second over the whole run, everything included."""
        return float(len(self.seconds) / max(self.seconds.sum(), 1e-9))

    @property
    def mean_joint_error_mm(self) -> float | None:
        return None if self.error_mm is None else float(self.error_mm.mean())

    def search_diagnostic(
        self, sharpness: float, fault_mm: float = 100.0
    ) -> SearchDiagnostic | None:
        """Cue or search at fault (torchhmc.pipeline.search); None without the truth's poses."""
        if self.truth_log_l is None or self.estimate_log_l is None or self.error_mm is None:
            return None
        return search_diagnostic(
            self.truth_log_l, self.estimate_log_l, self.error_mm, sharpness, fault_mm
        )


@dataclass(frozen=True)
class LoopSettings:
    """What the frame loop tracks with, and how.

    model, likelihood, particle_filter, observer: the tracker's parts;
    prior_mean: (D,) the initial pose (radians, metres), prior_std: (D,) the
    spread of the initial particles around it; runs: R independent runs, their
    generators seeded from ``seed`` (torchhmc.filters.rng.seeded_generators);
    start, stop: the video frames [start, stop) tracked (stop None: to the end).
    truth_poses: (F, D) the body model's fit to the ground truth, row f for
    video frame f (see :func:`truth_poses`): each frame then also scores the
    truth's pose and the estimates (two calls of R + 1 poses, outside the
    budget and the frame's time) for the search diagnostic. long_frame_s: once a
    frame has run this many seconds, a stop request (LoopHooks.should_stop) drops
    it at once. fit_meter: measures run 0's estimate against the silhouettes of
    every ``fit_meter.every``-th frame (outside the frame's time;
    TrackResult.fit_shares). keep_clouds: keep every frame's final cloud (CPU,
    float32) in the result, for an offline smoother (torchhmc.pipeline.smoothing).
    fit_move: after a frame's step, the runs' estimates take this many steps down
    the frame's silhouette cost and their clouds follow where the cues agree
    (torchhmc.pipeline.fit_move; in the frame's time and likelihood calls); 0: off.
    fit_move_every: the move after every this-many-th frame's step (:meth:`moves`).
    """

    model: BodyModel
    likelihood: Likelihood
    particle_filter: ParticleFilter
    observer: Observer
    prior_mean: torch.Tensor
    prior_std: torch.Tensor
    runs: int
    seed: int
    start: int = 0
    stop: int | None = None
    truth_poses: torch.Tensor | None = None
    long_frame_s: float = LONG_FRAME_S
    fit_meter: FitMeter | None = None
    keep_clouds: bool = False
    fit_move: int = 0
    fit_move_every: int = 1

    def moves(self, position: int) -> bool:
        """Whether the fit move follows the step of the ``position``-th frame tracked
        (0 the first): the 0th, the fit_move_every-th, twice that... where it is on."""
        return self.fit_move > 0 and position % self.fit_move_every == 0


@dataclass(frozen=True)
class LoopHooks:
    """What the frame loop calls out to.

    on_frame: sees every frame, its observation and the estimates (for outputs
    and progress bars), outside the frame's time. should_stop: asked after every
    frame (and its ``on_frame``); True ends the loop there and the result holds
    the frames done (an interrupted run's work). It is also asked between blocks
    of likelihood evaluations once a frame has run for
    ``LoopSettings.long_frame_s`` seconds: a frame that long (100 000 runs, say)
    is then dropped and the loop ends at once, rather than after all of it.
    on_start: called once all start-up is done, just before the first frame's
    step is timed (a progress bar restarts its clock there, so that its rate is
    the loop's).
    """

    on_frame: Callable[[Frame, Observation, FrameRecord], None] | None = None
    should_stop: Callable[[], bool] | None = None
    on_start: Callable[[], None] | None = None


@dataclass
class _Run:
    """The loop's running state: the filter's state and generators, the frames done
    (their records, fit shares and clouds), and the clocks (perf_counter seconds:
    the loop's start, the current frame's start; the kernel's warm-up)."""

    state: FilterState
    generators: list[torch.Generator]
    began: float
    clock: float
    warmup: float = 0.0
    records: list[FrameRecord] = field(default_factory=list)
    shares: list[np.ndarray] = field(default_factory=list)
    clouds: list[tuple[torch.Tensor, torch.Tensor]] = field(default_factory=list)


def track(
    sequence: SequenceFolder, loop: LoopSettings, hooks: LoopHooks | None = None
) -> TrackResult:
    """Track ``sequence``'s frames [loop.start, loop.stop) with ``loop.runs``
    independent runs (:class:`LoopSettings`; the callbacks: :class:`LoopHooks`).

    The first frame's time leaves out one likelihood call made before its step:
    the kernel's first call compiles it (numba's JIT on a cold cache, torch.compile),
    start-up rather than tracking. A stop inside the first frame raises
    KeyboardInterrupt (nothing was done); no frame in the range, ValueError.
    """
    hooks = hooks or LoopHooks()
    device = loop.model.device
    generators = seeded_generators(loop.seed, loop.runs, device)
    state = loop.particle_filter.init(
        loop.prior_mean.to(device), loop.prior_std.to(device), generators
    )
    truth = sequence.ground_truth
    began = time.perf_counter()
    run = _Run(state, generators, began, began)
    # the shipped masks only where the observer reads them (segmentation: given)
    masks = loop.observer.reads_masks
    for frame in sequence.frames(loop.start, loop.stop, masks=masks):
        if not _track_frame(loop, hooks, run, frame):
            break
    loop_seconds = time.perf_counter() - run.began - run.warmup
    if not run.records:
        raise ValueError(f"no frames between {loop.start} and {loop.stop} in {sequence.path}")
    return _result(
        run.records,
        loop.model,
        truth,
        loop.truth_poses is not None,
        loop_seconds,
        run.warmup,
        run.shares if loop.fit_meter is not None else None,
        run.clouds if loop.keep_clouds else None,
    )


def _track_frame(loop: LoopSettings, hooks: LoopHooks, run: _Run, frame: Frame) -> bool:
    """Observe ``frame``, step the filter, record the estimates into ``run`` and call
    the hooks; whether the loop goes on (False: a stop, the frame kept unless it was
    interrupted)."""
    obs = loop.observer.observe(frame)
    moving = loop.moves(len(run.records))
    # the move's distance maps (OpenCV, which lets the filter's threads run) beside the step
    targets = _MOVE_MAPS.submit(move_targets, obs.silhouette) if moving else None
    with torch.inference_mode():
        prepared = loop.likelihood.prepare(obs)
        if not _step(loop, hooks, run, prepared):
            return False  # this frame is dropped; the frames done are the result
        moved = None
        if loop.fit_move > 0:
            moved = torch.zeros(run.state.particles.shape[0], dtype=torch.bool)
        if targets is not None:
            run.state, moved = fit_move(
                loop.model, loop.likelihood, loop.fit_move, run.state, targets.result(), prepared
            )
        poses = run.state.mmse()  # (R, D)
        joints = loop.model.joints(poses)  # (R, J, 3)
        if loop.keep_clouds:
            run.clouds.append(
                (run.state.particles.float().cpu(), run.state.log_weights.float().cpu())
            )
    seconds = time.perf_counter() - run.clock
    scores = _truth_scores(loop, frame.index, poses, prepared)
    record = _record(run.state, frame.index, poses, joints, seconds, scores, moved)
    if loop.fit_meter is not None and len(run.records) % loop.fit_meter.every == 0:
        run.shares.append(loop.fit_meter(record.poses[0], obs))
    run.clock = time.perf_counter()
    run.records.append(record)
    if hooks.on_frame is not None:
        hooks.on_frame(frame, obs, record)
        run.clock = time.perf_counter()  # outputs are not the tracker's time
    return not (hooks.should_stop is not None and hooks.should_stop())


def _step(loop: LoopSettings, hooks: LoopHooks, run: _Run, prepared: PreparedObservation) -> bool:
    """The filter's step on ``prepared`` into ``run.state`` (the first frame's preceded by
    the kernel's warm-up call and ``on_start``); False where a stop interrupted it."""
    stepped = prepared  # the filter's step may give way to a stop; the diagnostic's never
    should_stop = hooks.should_stop
    if should_stop is not None:

        def interrupt() -> bool:  # a long frame gives way to a stop request
            return time.perf_counter() - run.clock > loop.long_frame_s and bool(should_stop())

        stepped = dataclasses.replace(prepared, interrupt=interrupt)
    if not run.records:  # compile the kernel outside the first frame's time
        warm = time.perf_counter()
        loop.likelihood(run.state.particles[:1, :1], prepared)
        if hooks.on_start is not None:
            hooks.on_start()
        run.warmup = time.perf_counter() - warm
        run.clock += run.warmup
    try:
        run.state = loop.particle_filter.step(run.state, stepped, run.generators)
    except ScoringInterrupted:
        if not run.records:  # stopped inside the first frame: nothing was done
            raise KeyboardInterrupt("stopped during the first frame") from None
        return False
    return True


def _truth_scores(
    loop: LoopSettings, index: int, poses: torch.Tensor, prepared: PreparedObservation
) -> tuple[torch.Tensor | None, float | None]:
    """The log-likelihood of the estimates poses (R, D) (R,) and of the truth's pose of
    video frame ``index`` under ``prepared``, for the search diagnostic; (None, None)
    without ``loop.truth_poses``."""
    if loop.truth_poses is None:
        return None, None
    with torch.inference_mode():
        both = torch.cat([poses, loop.truth_poses[index].to(poses)[None]])  # (R + 1, D)
        scores = loop.likelihood(both[None], prepared)[0].cpu()
    return scores[:-1], float(scores[-1])


def _record(
    state: FilterState,
    index: int,
    poses: torch.Tensor,
    joints: torch.Tensor,
    seconds: float,
    scores: tuple[torch.Tensor | None, float | None],
    moved: torch.Tensor | None = None,
) -> FrameRecord:
    """Video frame ``index``'s record: the MMSE poses (R, D) and joints (R, J, 3), the
    filter ``state``'s diagnostics, the frame's ``seconds``, :func:`_truth_scores` and
    the fit move's ``moved`` (R,) runs."""
    diagnostics = state.diagnostics
    exponents = getattr(diagnostics, "exponents", None)
    return FrameRecord(
        index,
        poses.cpu(),
        joints.cpu(),
        diagnostics.ess.cpu(),
        int(diagnostics.likelihood_calls),
        seconds,
        None if exponents is None or exponents.numel() == 0 else exponents.cpu(),
        *scores,
        None if moved is None else moved.cpu(),
    )


def _result(
    records: list[FrameRecord],
    model: BodyModel,
    truth: GroundTruth | None,
    scored: bool,
    loop_seconds: float,
    warmup: float,
    shares: list[np.ndarray] | None,
    clouds: list[tuple[torch.Tensor, torch.Tensor]] | None,
) -> TrackResult:
    """The frames' records stacked into a :class:`TrackResult` (the error against
    ``truth`` where there is one; the search diagnostic's scores when ``scored``)."""
    joints = np.stack([r.joints.numpy() for r in records], axis=1)
    error = None
    if truth is not None:
        frames = [r.index for r in records]
        error = joint_error_mm(
            joints, truth.joints[frames], model.spec.evaluation_joint_names, truth.names
        )
    exps = [r.exponents for r in records]
    moves = [r.moved for r in records]
    return TrackResult(
        poses=np.stack([r.poses.numpy() for r in records], axis=1),
        joints=joints,
        names=model.spec.evaluation_joint_names,
        ess=np.stack([r.ess.numpy() for r in records]),
        calls=np.array([r.calls for r in records]),
        seconds=np.array([r.seconds for r in records]),
        error_mm=error,
        exponents=None if any(e is None for e in exps) else np.stack([e.numpy() for e in exps]),
        estimate_log_l=(
            np.stack([r.estimate_log_l.numpy() for r in records], axis=1) if scored else None
        ),
        truth_log_l=np.array([r.truth_log_l for r in records]) if scored else None,
        loop_seconds=loop_seconds,
        warmup_seconds=warmup,
        fit_shares=np.stack(shares) if shares is not None else None,
        clouds=(
            (torch.stack([c[0] for c in clouds]), torch.stack([c[1] for c in clouds]))
            if clouds is not None
            else None
        ),
        moved=None if any(m is None for m in moves) else np.stack([m.numpy() for m in moves], 1),
    )


def truth_poses(
    sequence: SequenceFolder, spec: BodySpec, fits: TruthFits | None = None
) -> torch.Tensor | None:
    """(F, D) float32 the body ``spec``'s fit to the ground-truth joints, row f for video
    frame f (F: the truth's frames); None without truth.

    The fit is the model's best pose for the truth (torchhmc.motion.retarget),
    the reference the search diagnostic scores the estimates against. It takes
    seconds, so it is made once per sequence and body and kept beside the
    sequence (``fits``: :class:`torchhmc.initial_pose.truth_fit.TruthFits`; None: a
    new one, which reads that file)."""
    poses = (fits or TruthFits()).poses(sequence, spec)
    return None if poses is None else torch.from_numpy(poses).float()


def joint_errors_mm(
    estimates: np.ndarray, truth: np.ndarray, names: tuple[str, ...], truth_names: tuple[str, ...]
) -> np.ndarray:
    """Euclidean error of every joint, millimetres: estimates (R, T, J, 3) and
    truth (T, J', 3), metres, matched by joint name. Returns (R, T, J)."""
    index = [truth_names.index(n) for n in names]
    return np.linalg.norm(estimates - truth[None, :, index], axis=-1) * 1e3


def joint_error_mm(
    estimates: np.ndarray, truth: np.ndarray, names: tuple[str, ...], truth_names: tuple[str, ...]
) -> np.ndarray:
    """Mean Euclidean joint error per run and frame, millimetres: estimates (R, T, J, 3)
    and truth (T, J', 3), matched by joint name. Returns (R, T)."""
    return joint_errors_mm(estimates, truth, names, truth_names).mean(-1)
