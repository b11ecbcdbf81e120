"""Automatic initialisation, measured: a recording folder of videos and a calibration only.

    python scripts/bench_autoinit.py [--motion FILE --skeleton ASF --start S --seconds S]
        [--preset clean] [--seed 21] [--budget 1000] [--work outputs/bench_autoinit]
        [--also-ground-truth-init] [--small]

1. Renders the recording with ``torchhmc-synth`` (once: the sequence folder is
   reused when it is there) and keeps its ground truth aside.
2. Builds ``WORK/rec``: the three mp4 files and a Pose2Sim ``Calib.toml``,
   nothing else (no plates, no masks, no truth).
3. The first pose alone: the library's init=auto on that folder; its root
   (pelvis) and joint errors at the first frame against the withheld truth.
4. ``torchhmc-track data=WORK/rec out=WORK/run budget=B`` in a fresh process,
   no init option: the default is auto where there is no truth (the logged
   line is checked); the joints of estimates.npz against the withheld truth
   (first second, whole clip), and every file of ``WORK/run/export`` opened by
   its reader (JSON, TRC as text, C3D by ezc3d, BVH by torchhmc's reader).
5. With ``--also-ground-truth-init``: the same folder tracked in the library
   with the truth's first pose and body (init=ground_truth), background
   learned from the clip and from its first frames: the background's share
   of the error, apart from the initialisation's.

Prints one JSON line. The default recording is the one chosen by the rule in
docs/tracking.md ("Automatic initialisation: measured"): CMU 13_30's squat
segment, which no study clip, tuning clip or test covers. ``--small`` is the
test's case: the built-in walk, 0.6 s, budget 100, to check the script runs.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
MOCAP = ROOT.parent / "shared" / "data" / "mocap"


def _run(command: list[str], log_file: Path) -> str:
    """Run a torchhmc app in a fresh process; its output (stdout and stderr) returned."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True)
    text = done.stdout + done.stderr
    log_file.write_text(text)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed ({done.returncode}):\n{text[-3000:]}")
    return text


def render(args: argparse.Namespace, work: Path) -> Path:
    """The rendered sequence folder (made once)."""
    seq = work / "seq"
    if (seq / "metadata.json").is_file():
        return seq
    command = [
        sys.executable,
        "-m",
        "torchhmc.apps.synth",
        f"motion={args.motion}",
        f"out={seq}",
        f"start={args.start}",
        f"seconds={args.seconds}",
        f"preset={args.preset}",
        f"seed={args.seed}",
        "progress=false",
        "overwrite=true",
    ]
    if args.skeleton:
        command.append(f"skeleton={args.skeleton}")
    _run(command, work / "synth.log")
    return seq


def recording_folder(seq: Path, work: Path) -> Path:
    """WORK/rec: the videos and a Pose2Sim Calib.toml, nothing else."""
    from torchhmc.camera.calibration import load_rig, save_rig

    rec = work / "rec"
    if rec.exists():
        shutil.rmtree(rec)
    rec.mkdir(parents=True)
    for video in sorted((seq / "video").glob("*.mp4")):
        shutil.copy2(video, rec / video.name)
    save_rig(load_rig(seq / "calibration"), rec / "Calib.toml")
    return rec


def joint_errors(joints: np.ndarray, names: tuple[str, ...], truth, frames: np.ndarray):
    """(T, J) mm of estimated joints (T, J, 3) against the truth's rows ``frames``."""
    index = [list(truth.names).index(n) for n in names]
    return np.linalg.norm(joints - truth.joints[frames][:, index], axis=-1) * 1e3


def first_pose(rec: Path, truth, start: int) -> dict[str, float]:
    """init=auto in the library: the first pose's root and joint errors (mm) and time."""
    from torchhmc.body.model import BodyModel
    from torchhmc.initial_pose.auto_search import standing_height
    from torchhmc.pipeline.settings import TrackerSettings
    from torchhmc.pipeline.tracker import build_tracker
    from torchhmc.sequence.loader import open_sequence

    clock = time.perf_counter()
    tracker = build_tracker(TrackerSettings(init="auto", start=start), open_sequence(rec))
    seconds = time.perf_counter() - clock
    model: BodyModel = tracker.model
    joints = model.joints(tracker.prior_mean[None].to(model.lower)).cpu().numpy()
    names = model.spec.evaluation_joint_names
    errors = joint_errors(joints, names, truth, np.array([start]))[0]
    return {
        "init_root_error_mm": float(errors[names.index("pelvis")]),
        "init_joint_error_mm": float(errors.mean()),
        "init_seconds": seconds,
        "init_body_scale": standing_height(model.spec)
        / standing_height(BodyModel.load("cones22").spec),
    }


def track_app(rec: Path, work: Path, budget: int, frames: int | None) -> tuple[Path, str]:
    """torchhmc-track on the recording folder, no init option; the run folder and its log."""
    run = work / "run"
    command = [
        sys.executable,
        "-m",
        "torchhmc.apps.track",
        f"data={rec}",
        f"out={run}",
        f"budget={budget}",
        "overwrite=true",
        "progress=false",
        # the first pose is what is measured here: a small search's poor fit is a figure,
        # not a stop (torchhmc-track's fit check would exit 2)
        "fit_check=false",
    ]
    if frames is not None:
        command.append(f"frames={frames}")
    text = _run(command, work / "track.log")
    return run, text


def open_exports(run: Path, frames: int) -> dict[str, bool]:
    """Each export read by its reader, its frame count checked."""
    import ezc3d

    from torchhmc.motion.bvh import read_bvh

    export = run / "export"
    record = json.loads((export / "joints.json").read_text())
    trc = np.loadtxt(export / "joints.trc", skiprows=6, delimiter="\t", ndmin=2)
    c3d = ezc3d.c3d(str(export / "joints.c3d"))
    bvh = read_bvh(export / "motion.bvh")
    return {
        "json": len(record["frames"]) == frames,
        "trc": trc.shape[0] == frames,
        "c3d": c3d["data"]["points"].shape[2] == frames,
        "bvh": bvh.positions.shape[0] == frames,
    }


def ground_truth_init(rec: Path, truth, budget: int, learn_from: str, frames: int | None) -> float:
    """Mean joint error (mm) of the recording folder tracked with the truth's first pose
    and body (init=ground_truth), the background learned without plates (``learn_from``)."""
    from torchhmc.pipeline.settings import TrackerSettings
    from torchhmc.pipeline.tracker import build_tracker
    from torchhmc.sequence.loader import open_sequence

    seq = dataclasses.replace(open_sequence(rec), ground_truth=truth)
    settings = TrackerSettings(
        init="ground_truth", budget=budget, observe={"learn_from": learn_from}
    )
    stop = None if frames is None else frames
    result = build_tracker(settings, seq).track(seq, stop=stop, diagnose=False)
    assert result.mean_joint_error_mm is not None
    return result.mean_joint_error_mm


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--motion", default=str(MOCAP / "cmu" / "13_30.amc"))
    parser.add_argument("--skeleton", default=str(MOCAP / "cmu" / "01.asf"))
    parser.add_argument("--start", type=float, default=11.8, help="seconds into the recording")
    parser.add_argument("--seconds", type=float, default=4.2)
    parser.add_argument("--preset", default="clean")
    parser.add_argument("--seed", type=int, default=21)
    parser.add_argument("--budget", type=int, default=1000)
    parser.add_argument("--frames", type=int, default=None, help="track only the first N")
    parser.add_argument("--work", type=Path, default=ROOT / "outputs" / "bench_autoinit")
    parser.add_argument("--also-ground-truth-init", action="store_true")
    parser.add_argument("--small", action="store_true", help="the test's case")
    args = parser.parse_args()
    if args.small:
        args.motion, args.skeleton, args.start, args.seconds = "walking", "", 2.0, 0.6
        args.budget = min(args.budget, 100)
    work = args.work.resolve()
    work.mkdir(parents=True, exist_ok=True)

    from torchhmc.sequence.loader import open_sequence

    seq_dir = render(args, work)
    truth = open_sequence(seq_dir).ground_truth
    assert truth is not None
    rec = recording_folder(seq_dir, work)
    out: dict[str, object] = {
        "recording": f"{Path(args.motion).name} from {args.start} s, {args.seconds} s",
        "preset": args.preset,
        "seed": args.seed,
        "budget": args.budget,
        "folder": sorted(p.name for p in rec.iterdir()),
    }
    out |= first_pose(rec, truth, 0)
    clock = time.perf_counter()
    run, text = track_app(rec, work, args.budget, args.frames)
    out["track_seconds"] = time.perf_counter() - clock
    out["auto_by_default"] = "so init=auto" in text
    with np.load(run / "estimates.npz") as data:
        joints, names, frames = data["joints"][0], tuple(data["names"]), data["frames"]
        fps = float(data["fps"])
    errors = joint_errors(joints, names, truth, frames).mean(axis=1)  # (T,)
    second = max(1, round(fps))
    out["root_error_first_frame_mm"] = float(
        joint_errors(joints[:1], names, truth, frames[:1])[0, names.index("pelvis")]
    )
    out["first_second_joint_error_mm"] = float(errors[:second].mean())
    out["clip_joint_error_mm"] = float(errors.mean())
    out["frames"] = len(frames)
    out["exports_open"] = open_exports(run, len(frames))
    if args.also_ground_truth_init:
        for learn_from in ("clip", "start"):
            out[f"ground_truth_init_background_{learn_from}_mm"] = ground_truth_init(
                rec, truth, args.budget, learn_from, args.frames
            )
    out["machine"] = f"{platform.node()} {os.cpu_count()} cores"
    print(json.dumps(out))


if __name__ == "__main__":
    main()
