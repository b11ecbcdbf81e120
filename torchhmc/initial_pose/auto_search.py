"""The first pose found from the images alone (``init=auto``): no ground truth, no file.

1. **Where.** The visual hull of the first frame's silhouettes
   (:func:`torchhmc.observe.hull.locate_person`): its centroid places the
   root over the floor.
2. **How tall.** The hull's crown above the floor (its highest point near the
   centroid's vertical), the median over frames spread across the first
   second (a hand held over the head in some, a silhouette that misses part
   of the person in others, moves it less),
   scales the body model as a whole
   (:meth:`torchhmc.body.spec.BodySpec.scaled`): stature / the model's
   standing height, kept within ``SCALE_RANGE``.
3. **Which way and how.** An annealed search over the first frame: particles
   start from a few standard poses (standing, arms out, one arm up, a stride,
   a crouch, ...) at headings drawn all round, the root over the hull with the feet on
   the floor; each layer scores them all at once with the tracker's own
   likelihood ((N, D) -> (N,)), tempers the scores so that half survive
   (the exponent by bisection, as the annealed filters do), resamples and
   moves them by a Gaussian that shrinks layer by layer. Silhouettes barely
   tell front from back, so the search is run again from the best pose turned
   by 180 degrees; of the two, the way the hull travels over the first
   second decides when it travels at least ``WALK_M`` (people walk
   forwards), else the face's skin blobs (:func:`face_votes`), else the
   summed log-likelihood of each followed over the first frames (a knee
   bends one way only).

The search is deterministic (its own generator, seeded with ``seed``).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from torchhmc.body.model import BodyModel
from torchhmc.body.spec import BodySpec
from torchhmc.camera.rig import Rig
from torchhmc.cues.likelihood import CueSettings, Likelihood, PreparedObservation
from torchhmc.errors import InputError
from torchhmc.field_checks import check_fields, checked, integer, number
from torchhmc.filters.annealing_moves import temper
from torchhmc.filters.dynamics import RandomWalk
from torchhmc.filters.resampling import multinomial
from torchhmc.filters.rng import per_run_randn
from torchhmc.initial_pose.progress import counted
from torchhmc.observe.hull import HullEstimate, locate_person
from torchhmc.observe.observation import Observation, Observer
from torchhmc.sequence.loader import SequenceFolder

log = logging.getLogger("torchhmc")

#: Poses the search starts from, DOF values in degrees (a DOF the body lacks is skipped).
STANDARD_POSES: dict[str, dict[str, float]] = {
    "standing": {},
    "arms_out": {"l_shoulder_abd": 45.0, "r_shoulder_abd": 45.0},
    "t_pose": {"l_shoulder_abd": 90.0, "r_shoulder_abd": 90.0},
    "arms_up": {"l_shoulder_abd": 160.0, "r_shoulder_abd": 160.0},
    "arms_forward": {
        "l_shoulder_flex": 70.0,
        "r_shoulder_flex": 70.0,
        "l_elbow_flex": 30.0,
        "r_elbow_flex": 30.0,
    },
    # one arm at a time: people wave, point and guide with one arm
    **{
        f"{side}_arm_{name}": {f"{side}_{dof}": value for dof, value in pose.items()}
        for side in ("l", "r")
        for name, pose in (
            ("out", {"shoulder_abd": 90.0}),
            ("up", {"shoulder_abd": 160.0}),
            ("forward", {"shoulder_flex": 70.0, "elbow_flex": 30.0}),
        )
    },
    "stride_left": {
        "l_hip_flex": 25.0,
        "r_hip_flex": -15.0,
        "r_knee_flex": 25.0,
        "l_shoulder_flex": -20.0,
        "r_shoulder_flex": 20.0,
    },
    "stride_right": {
        "r_hip_flex": 25.0,
        "l_hip_flex": -15.0,
        "l_knee_flex": 25.0,
        "r_shoulder_flex": -20.0,
        "l_shoulder_flex": 20.0,
    },
    "crouch": {
        "root_rx": 25.0,
        "l_hip_flex": 70.0,
        "r_hip_flex": 70.0,
        "l_knee_flex": 100.0,
        "r_knee_flex": 100.0,
        "l_shoulder_flex": 40.0,
        "r_shoulder_flex": 40.0,
    },
}
#: The body's scale is kept within this range of the model's (a hull far off it is
#: more likely a bad silhouette than a person of that size).
SCALE_RANGE = (0.75, 1.25)
#: A hull centre that travels this far over the first second, metres, is a walk: the
#: person faces the way they go.
WALK_M = 0.3
#: A front/back choice the face's votes make by this many votes or fewer (or a tie, left
#: to the likelihood) is unsure, and said: on twenty tuning recordings of people who
#: stay in place (docs/benchmarks.md, "An unsure front/back choice, said") every body
#: tracked turned round was chosen by a margin of 7 or less, and so were three right ones.
SURE_FACE_VOTES = 7
#: Seconds at the start the body's height is measured over, and how many frames.
SIZE_SECONDS = 1.0
SIZE_FRAMES = 5
#: The knobs' name in conf/ (``auto_init.particles=...``) and in TrackerSettings, for errors.
KNOBS_NAME = "auto_init"
#: The observation layers the search reads beyond its cues' (torchhmc.observe.observation
#: LAYERS): the silhouettes (the hull, the body's size) and the skin blobs (the face).
AUTO_INIT_LAYERS = frozenset({"silhouette", "skin_blobs"})


#: The knobs' checks: a count, a first layer's spread.
COUNT = integer(minimum=1)
SPREAD = number(above=0)


@dataclass(frozen=True)
class SearchKnobs:
    """The annealed searches. particles, layers: of the global search on the first
    frame; twin_particles, twin_layers: of the search from the best pose turned by
    180 degrees; follow_particles, follow_layers: of each later frame's search
    from the previous frame's pose (comparing the two headings); face_frames: how many
    of the first second's observations (of ``SIZE_FRAMES``) the face's skin blobs
    vote in, each heading's pose as followed to that frame (1: the first frame). The first
    layer's spread: metres for the root's position, degrees for the root's tilt,
    the heading and the limbs; it shrinks by ``shrink`` per layer.

    These defaults are the only ones (conf/track.yaml's ``auto_init`` block mirrors
    them). Checked when made: the counts are integers >= 1, the spreads numbers
    > 0 and ``shrink`` in (0, 1); a bad one is an InputError naming
    ``auto_init.<knob>`` (the name of the block in conf/ and in TrackerSettings).
    """

    particles: int = checked(COUNT, 3000)
    layers: int = checked(COUNT, 12)
    twin_particles: int = checked(COUNT, 2000)
    twin_layers: int = checked(COUNT, 8)
    follow_particles: int = checked(COUNT, 600)
    follow_layers: int = checked(COUNT, 5)
    position_m: float = checked(SPREAD, 0.05)
    tilt_deg: float = checked(SPREAD, 5.0)
    heading_deg: float = checked(SPREAD, 20.0)
    limbs_deg: float = checked(SPREAD, 15.0)
    # a spread that grows would never settle
    shrink: float = checked(number(above=0, below=1, interval=False), 0.8)
    face_frames: int = checked(COUNT, 5)

    def __post_init__(self) -> None:
        check_fields(self, None, f"{KNOBS_NAME}.")


@dataclass(frozen=True)
class AutoInit:
    """What :func:`auto_initial_pose` found: the subject's body (the model scaled by
    ``scale``), the first pose (D,) radians and metres, the hull it started from,
    the stature it measured (metres) and the pose's log-likelihood."""

    subject: BodySpec
    pose: torch.Tensor
    hull: HullEstimate
    stature_m: float
    scale: float
    log_likelihood: float


def standing_height(spec: BodySpec) -> float:
    """The model's stature: the highest named point of its neutral pose, metres
    above the floor (the neutral pose stands on it)."""
    model = BodyModel.from_spec(spec, dtype=torch.float64)
    return float(model.forward(model.neutral[None]).points[0, :, 2].max())


def _pose_spread(spec: BodySpec, knobs: SearchKnobs) -> torch.Tensor:
    """(D,) the first layer's std: the root's position, tilt and heading, the limbs."""
    root = spec.root_segment
    heading = spec.root_heading_dof
    std = []
    for i, dof in enumerate(spec.dofs):
        if i in root.translation:
            std.append(knobs.position_m)
        elif i == heading:
            std.append(math.radians(knobs.heading_deg))
        elif dof.kind == "rotation" and i in {d for d, _ in root.rotation}:
            std.append(math.radians(knobs.tilt_deg))
        else:
            std.append(math.radians(knobs.limbs_deg) if dof.kind == "rotation" else 0.0)
    return torch.tensor(std, dtype=torch.float32)


def standard_poses(spec: BodySpec) -> torch.Tensor:
    """(K, D) the standard poses of this body, feet on the floor, root at x = y = 0."""
    poses = torch.tensor(
        [
            spec.pose_from_dict({k: v for k, v in pose.items() if k in spec.dof_names})
            for pose in STANDARD_POSES.values()
        ],
        dtype=torch.float64,
    )
    model = BodyModel.from_spec(spec, dtype=torch.float64)
    tz = spec.root_segment.translation[2]
    # Lower (or raise) each pose so that its lowest named point stands where the
    # neutral pose's does (the ankles a foot's height above the floor).
    lowest = model.forward(poses).points[..., 2].amin(dim=-1)
    neutral_lowest = model.forward(model.neutral[None]).points[0, :, 2].min()
    poses[:, tz] += neutral_lowest - lowest
    return poses.float()


def anneal(
    likelihood: Likelihood,
    observation: PreparedObservation,
    particles: torch.Tensor,
    spread: torch.Tensor,
    layers: int,
    shrink: float,
    generator: torch.Generator,
    progress: Callable[[int], None] | None = None,
) -> tuple[torch.Tensor, float]:
    """The best pose (D,) and its log-likelihood of an annealed search from
    ``particles`` (N, D): each layer scores all N at once, tempers the scores so
    that half survive (the filters' :func:`~torchhmc.filters.annealing_moves.temper`),
    resamples them and moves them by the random walk of std ``spread`` (D,), times
    ``shrink`` per layer, within the body's limits (the filters'
    :meth:`~torchhmc.filters.dynamics.RandomWalk.move`). On the likelihood's device;
    the noise is drawn by ``generator`` on its own device, so a CPU generator gives
    the same numbers whatever the device. ``progress`` is told the N evaluations
    of every layer (a progress bar)."""
    model = likelihood.model
    walk = RandomWalk(spread.to(model.lower), model.lower, model.upper)
    x = walk.limit(particles.to(model.lower))
    best, best_log_l = x[0], -math.inf
    for layer in range(layers + 1):
        with torch.inference_mode():
            log_l = likelihood(x, observation)  # (N,)
        if progress is not None:
            progress(len(x))
        top = int(torch.argmax(log_l))
        if float(log_l[top]) > best_log_l:
            best, best_log_l = x[top].clone(), float(log_l[top])
        if layer == layers:
            break
        _, tempered = temper(log_l[None])  # (1, N)
        parents = multinomial(tempered, [generator])[0]
        normals = per_run_randn([generator], x.shape, x.device, x.dtype)[0]
        x = walk.move(x[parents], normals, scale=shrink**layer)
    return best, best_log_l


def _first_particles(
    spec: BodySpec,
    hull: HullEstimate,
    n: int,
    knobs: SearchKnobs,
    generator: torch.Generator,
    heading: float | None = None,
) -> torch.Tensor:
    """(N, D) the search's start: a standard pose each, over the hull's centre, at a
    heading drawn all round (or ``heading`` +- the heading spread), jittered."""
    poses = standard_poses(spec)
    pick = torch.randint(len(poses), (n,), generator=generator)
    x = poses[pick].clone()
    root = spec.root_segment.translation
    x[:, root[0]] += hull.centre[0]
    x[:, root[1]] += hull.centre[1]
    h = spec.root_heading_dof
    if h is not None:
        if heading is None:
            x[:, h] = (torch.rand(n, generator=generator) * 2.0 - 1.0) * math.pi
        else:
            x[:, h] = heading
    spread = _pose_spread(spec, knobs)
    if h is not None and heading is None:
        spread[h] = 0.0  # already spread all round
    return x + torch.randn(x.shape, generator=generator) * spread


def _observe_first(seq: SequenceFolder, observer: Observer, start: int) -> list[Observation]:
    """Observations of ``SIZE_FRAMES`` frames spread over the first second from
    ``start``, the first of them at ``start``."""
    last = min(seq.num_frames - 1, start + max(round(SIZE_SECONDS * seq.fps), 1))
    indices = sorted({int(i) for i in np.rint(np.linspace(start, last, SIZE_FRAMES))})
    return [observer.observe(frame) for frame in seq.frames_at(indices)]


#: The fix init=auto names when a recording without plates shows no one: the person
#: who stays in place is in the background learned from the recording.
PLATES_FIX = (
    "a person who does not move is absorbed into a background learned from the recording: "
    "record background plates (background/CAM.png, or a short clip of the empty scene "
    "background/CAM.mp4: docs/sequences.md), or use a person segmenter "
    "(observe.segmentation=person, the segment extra: docs/observe.md)"
)


def _check_views(
    obs: Observation, rig: Rig, seq: SequenceFolder, plates: bool, segmenter: bool = False
) -> None:
    """Every camera with an image at the first frame must show someone; without plates
    (``plates`` False) the message names them as the fix for a person who stays in place;
    with silhouettes from the person segmenter (``segmenter``) it says the segmenter found
    no one there."""
    for c, name in enumerate(rig.names):
        if bool(obs.present[c]) and not bool(obs.silhouette[c].any()):
            hint = "move start=, or give init=file init_file=PATH"
            if segmenter:
                hint = (
                    "the person segmenter (observe.segmentation=person) found no one there: "
                    "move start= to a frame where the camera sees the person whole, record "
                    "background plates, or give init=file init_file=PATH"
                )
            elif not plates:
                hint = f"{PLATES_FIX}; or move start=, or give init=file init_file=PATH"
            raise InputError(
                seq.path,
                "init",
                f"auto: no silhouette in camera {name!r} at frame {obs.index}, expected the "
                f"person in every camera's view at the first frame ({hint})",
            )


def auto_initial_pose(
    spec: BodySpec,
    seq: SequenceFolder,
    observer: Observer,
    cues: CueSettings,
    start: int = 0,
    device: torch.device | str = "cpu",
    knobs: SearchKnobs | None = None,
    seed: int = 0,
) -> AutoInit:
    """The subject's body and the first pose at frame ``start`` from the images alone
    (module docstring). Raises InputError naming the sequence and ``init`` when a
    camera shows no silhouette at ``start`` or the silhouettes meet nowhere."""
    knobs = knobs or SearchKnobs()
    device = torch.device(device)
    observations = _observe_first(seq, observer, start)
    first = observations[0]
    rig = observer.rig or seq.rig  # the cameras the observations are made in
    plates = seq.has_background or seq.has_foreground_masks  # a person is seen however still
    _check_views(first, rig, seq, plates, getattr(observer, "segmentation", None) == "person")
    hulls = [locate_person(o.silhouette, o.present, rig) for o in observations]
    hull = hulls[0]
    if hull is None:
        raise InputError(
            seq.path,
            "init",
            f"auto: the cameras' silhouettes at frame {start} meet nowhere in the space they "
            "look at, expected one person seen by every camera (check the calibration, or "
            "give init=file init_file=PATH"
            + ("" if plates else f"; or, if the person stays in place, {PLATES_FIX}")
            + ")",
        )
    # The median of the crowns: a hand held over the head in some of the frames, or a
    # silhouette that misses part of the person in others, moves it less.
    stature = float(np.median([h.height_m for h in hulls if h is not None]))
    raw_scale = stature / standing_height(spec)
    scale = float(np.clip(raw_scale, *SCALE_RANGE))
    if scale != raw_scale:
        log.warning(
            "init=auto: the silhouettes' height %.2f m is %.2f times the model's; the body is "
            "scaled by %.2f (the limit): the silhouettes are likely not one whole person "
            "(part of them absorbed into the background, or other people or objects in them); "
            "fix: %s",
            stature,
            raw_scale,
            scale,
            "start= at a frame where the person is seen whole and alone, or init=file"
            if plates
            else "record background plates (background/CAM.png or CAM.mp4: docs/sequences.md), "
            "start= at a frame where the person is seen whole, or a person segmenter",
        )
    subject = spec.scaled(scale)
    model = BodyModel.from_spec(subject, device=device)
    likelihood = Likelihood(model, rig, cues)
    prepared = [likelihood.prepare(o) for o in observations]
    generator = torch.Generator().manual_seed(int(seed))
    spread = _pose_spread(subject, knobs)
    h = subject.root_heading_dof
    cost = search_cost(knobs, len(prepared), h is not None)
    what = f"init=auto: searching the first pose at frame {start} ({cost} likelihood evaluations)"
    with counted(what, cost, unit="eval") as progress:
        pose, log_l = _search(
            subject,
            hull,
            hulls,
            likelihood,
            prepared,
            observations,
            knobs,
            spread,
            generator,
            progress,
        )
    log.info(
        "init=auto: root at (%.2f, %.2f, %.2f) m from the silhouettes' hull, stature "
        "%.2f m (body x %.2f), heading %.0f deg, log-likelihood %.1f",
        float(pose[subject.root_segment.translation[0]]),
        float(pose[subject.root_segment.translation[1]]),
        float(pose[subject.root_segment.translation[2]]),
        stature,
        scale,
        math.degrees(float(pose[h])) if h is not None else 0.0,
        log_l,
    )
    return AutoInit(subject, pose.cpu(), hull, stature, scale, log_l)


def search_cost(knobs: SearchKnobs, frames: int, heading: bool = True) -> int:
    """Likelihood evaluations of the search for the first pose: the first search, and
    with a heading DOF the twin search and both headings followed over ``frames - 1``
    more frames (docs/tracking.md's formula)."""
    cost = knobs.particles * (knobs.layers + 1)
    if heading:
        cost += knobs.twin_particles * (knobs.twin_layers + 1)
        cost += 2 * (frames - 1) * knobs.follow_particles * (knobs.follow_layers + 1)
    return cost


def _search(
    subject: BodySpec,
    hull: HullEstimate,
    hulls: list[HullEstimate | None],
    likelihood: Likelihood,
    prepared: list[PreparedObservation],
    observations: list[Observation],
    knobs: SearchKnobs,
    spread: torch.Tensor,
    generator: torch.Generator,
    progress: Callable[[int], None],
) -> tuple[torch.Tensor, float]:
    """The searches of :func:`auto_initial_pose` (module docstring, step 3): the pose
    chosen (D,) and its log-likelihood; ``progress`` counts the evaluations."""
    device = likelihood.model.device
    h = subject.root_heading_dof

    def search(
        start_particles: torch.Tensor, frame: int, layers: int, widen: float = 1.0
    ) -> tuple[torch.Tensor, float]:
        """The anneal from ``start_particles`` on the ``frame``-th observation."""
        return anneal(
            likelihood,
            prepared[frame],
            start_particles.to(device),
            spread * widen,
            layers,
            knobs.shrink,
            generator,
            progress,
        )

    pose, log_l = search(
        _first_particles(subject, hull, knobs.particles, knobs, generator), 0, knobs.layers
    )
    candidates = [(pose, log_l)]
    if h is not None:
        # Silhouettes barely tell front from back: search again facing the other way.
        twin = _first_particles(
            subject, hull, knobs.twin_particles, knobs, generator, heading=float(pose[h]) + math.pi
        )
        candidates.append(search(twin, 0, knobs.twin_layers))
    choice = int(np.argmax([c[1] for c in candidates]))
    if len(candidates) > 1:
        walked = [(h_.centre[0], h_.centre[1]) for h_ in hulls if h_ is not None]
        choice = _choose_heading(
            candidates, likelihood, prepared, observations, subject, knobs, search, walked
        )
    pose, log_l = candidates[choice]
    if h is not None:
        pose[h] = _wrap(float(pose[h]))
    return pose, log_l


def face_votes(model: BodyModel, pose: torch.Tensor, obs: Observation, rig: Rig) -> float:
    """How well the skin blobs agree with the way ``pose`` (D,) faces: per camera
    that sees the face (the head turned towards it) a blob at the head counts +1
    and none -1; per camera behind the head (hair) a blob counts -1 and none +1.
    0 without a head skin point, a head segment or skin blobs."""
    spec = model.spec
    if "head" not in spec.segment_names or not obs.skin_enabled:
        return 0.0
    head = spec.segment_names.index("head")
    points = [p for p in spec.skin_points if spec.points[p].segment == head]
    if not points:
        return 0.0
    kin = model.forward(pose[None].to(model.lower))
    centre = kin.points[0, points[0]]  # (3,)
    forward = kin.rotations[0, head] @ torch.tensor([0.0, 1.0, 0.0]).to(centre)
    rig = rig.to(centre.device, centre.dtype)
    towards = rig.centres - centre
    facing = (towards / towards.norm(dim=-1, keepdim=True)) @ forward  # (C,)
    pixels, depth = rig.project(centre[None])  # (C, 1, 2)
    radius = float(spec.segments[head].cone.radius_end)
    reach = 2.0 * radius * rig.K[:, 0, 0] / depth[:, 0].clamp(min=1e-3)  # (C,) pixels
    gap = (obs.blob_centres.to(centre) - pixels).norm(dim=-1)  # (C, B)
    blob = ((gap <= reach[:, None]) & obs.blob_valid.to(centre.device)).any(dim=-1)  # (C,)
    clear = (facing.abs() > 0.3) & obs.present.to(centre.device)
    sign = torch.where(blob, 1.0, -1.0) * torch.sign(facing)
    return float((sign * clear).sum())


def _choose_heading(
    candidates: list[tuple[torch.Tensor, float]],
    likelihood: Likelihood,
    prepared: list[PreparedObservation],
    observations: list[Observation],
    subject: BodySpec,
    knobs: SearchKnobs,
    search: Callable[..., tuple[torch.Tensor, float]],
    walked: list[tuple[float, float]],
) -> int:
    """The index of the better of two headings: the way the person walks where the
    hull's centre (``walked``: (x, y) per frame over the first second, metres)
    travels at least ``WALK_M``; else the face's skin blobs where they tell
    (:func:`face_votes`, summed over the first ``knobs.face_frames`` observations with
    each heading's pose followed to them: one frame's blob can come and go with a small
    move of the head); else the summed log-likelihood of each followed over the first
    frames (a knee bends one way only). A choice not made by a walk whose face votes
    differ by :data:`SURE_FACE_VOTES` or fewer is logged as unsure (one warning)."""
    h = subject.root_heading_dof
    voting = min(knobs.face_frames, len(observations))
    votes, totals = [], []
    for found, score in candidates:
        total, previous = score, found
        vote = face_votes(likelihood.model, found, observations[0], likelihood.rig)
        for frame in range(1, len(prepared)):
            start_set = previous[None].expand(knobs.follow_particles, -1)
            previous, frame_log_l = search(start_set, frame, knobs.follow_layers, 2.0)
            total += frame_log_l
            if frame < voting:
                vote += face_votes(likelihood.model, previous, observations[frame], likelihood.rig)
        votes.append(vote)
        totals.append(total)
    # People walk forwards: a hull that travels far enough over the first second
    # tells the heading best (the face is a few pixels across at 5 m).
    travel = np.subtract(walked[-1], walked[0]) if len(walked) > 1 else np.zeros(2)
    walk = float(np.hypot(*travel)) >= WALK_M
    if walk:
        # At heading 0 the body faces +y: heading theta faces (-sin theta, cos theta).
        along = [
            float(-math.sin(float(c[0][h])) * travel[0] + math.cos(float(c[0][h])) * travel[1])
            for c in candidates
        ]
        choice, why = int(np.argmax(along)), f"the walk ({float(np.hypot(*travel)):.2f} m)"
    elif votes[0] != votes[1]:
        choice, why = int(np.argmax(votes)), "the face's skin"
    else:
        choice, why = int(np.argmax(totals)), "the first frames' likelihood"
    if not walk and abs(votes[0] - votes[1]) <= SURE_FACE_VOTES:
        log.warning(
            "init=auto: the front/back choice is unsure (face votes %+.0f / %+.0f, decided by "
            "%s): silhouettes look alike from the front and the back, so the body may be "
            "tracked turned round; check the overlay, and if it faces the wrong way give "
            "init=file init_file=PATH (or start= at a frame where a camera sees the face)",
            *votes,
            why,
        )
    log.info(
        "init=auto: heading %.0f or %.0f deg: face votes %+.0f / %+.0f, log-likelihood %.1f "
        "/ %.1f over %d frames; %.0f chosen by %s",
        *(math.degrees(_wrap(float(c[0][h]))) for c in candidates),
        *votes,
        *totals,
        len(prepared),
        math.degrees(_wrap(float(candidates[choice][0][h]))),
        why,
    )
    return choice


def _wrap(angle: float) -> float:
    """The angle in (-pi, pi], radians."""
    return math.atan2(math.sin(angle), math.cos(angle))
