"""init=auto's front/back choice, measured: is the first pose facing the way the person faces?

    python scripts/bench_heading.py --work DIR [--face-frames 1 5]
        [--conditions plates segmenter person]
        [--clips NAME=MOTION:START:SECONDS:PRESET:SEED ...]

Each clip is rendered once with ``torchhmc-synth`` (25 fps) into ``WORK/NAME/seq`` and
made a bare recording (scripts/bench_fit_check.py's ``recording``: the three videos and
the calibration, no truth, no masks), with its plates (condition ``plates``) or without
them and with the person segmenter (the segment extra): ``segmenter``, the background
learned outside its masks (``observe.person_segmenter=pose``), or ``person``, its masks
as the silhouettes (``observe.segmentation=person``). For each ``face_frames``
(auto_init's knob) the library's init=auto finds the first pose
(TrackerSettings(init="auto"): the same search torchhmc-track runs), and its facing
is compared with the withheld truth's at the first frame. Facing: the
horizontal normal of the mean of the hips' and the shoulders' left-to-right vectors,
the same function on the estimate's joints and on the truth's, so no axis convention
enters. Prints one JSON line per clip, condition and face_frames: the angle between the
two facings (deg), ``right`` (under 90 deg), the first frame's mean joint error (mm)
(or, where init=auto stops before choosing, its message and ``right`` false), then one
line of totals per face_frames.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

from bench_fit_check import recording  # noqa: E402

from torchhmc.errors import InputError  # noqa: E402
from torchhmc.pipeline.tracking import joint_error_mm  # noqa: E402
from torchhmc.sequence.format import GROUND_TRUTH, read_ground_truth  # noqa: E402

#: The tuning clips of the rule (docs/benchmarks.md, "init=auto's front/back choice").
TUNING = (
    "wave0=arm_waving:0:3:hard:31",
    "wave3=arm_waving:3:3:hard:32",
    "wave6=arm_waving:6:3:hard:33",
    "wave9=arm_waving:9:3:hard:34",
    "point0=pointing:0:3:hard:35",
    "point2=pointing:2.5:3:hard:36",
    "point5=pointing:5:3:hard:37",
    "point7=pointing:7.5:3:hard:38",
    "jacks=jumping_jacks:0:3:hard:39",
    "armwave25=arm_waving:0:10:clean:9",
)


#: Each condition's observe settings (the recording has plates only for "plates").
CONDITIONS: dict[str, dict[str, str]] = {
    "plates": {},
    "segmenter": {"person_segmenter": "pose"},
    "person": {"segmentation": "person"},
}


def facing(joints: np.ndarray, names: tuple[str, ...]) -> np.ndarray:
    """(2,) unit horizontal facing of one frame's joints (J, 3), z up: the normal of the
    mean left-to-right vector of the hips and the shoulders."""
    at = {n: joints[names.index(n)] for n in ("l_hip", "r_hip", "l_shoulder", "r_shoulder")}
    across = (at["r_hip"] - at["l_hip"]) + (at["r_shoulder"] - at["l_shoulder"])
    normal = np.array([-across[1], across[0]])
    return normal / np.linalg.norm(normal)


def render(spec: str, work: Path) -> tuple[str, Path]:
    """The clip ``NAME=MOTION:START:SECONDS:PRESET:SEED`` rendered (once) into WORK/NAME/seq."""
    name, rest = spec.split("=", 1)
    motion, start, seconds, preset, seed = rest.split(":")
    seq = work / name / "seq"
    if not (seq / "metadata.json").is_file():
        command = [
            sys.executable, "-m", "torchhmc.apps.synth", f"motion={motion}", f"out={seq}",
            f"start={start}", f"seconds={seconds}", f"preset={preset}", f"seed={seed}",
            "fps=25", "progress=false", "overwrite=true",
        ]  # fmt: skip
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        subprocess.run(command, cwd=ROOT, env=env, check=True, capture_output=True)
    return name, seq


def first_pose_facing(seq: Path, rec: Path, observe: dict, face_frames: int) -> dict[str, float]:
    """init=auto on ``rec``: the facing angle against ``seq``'s truth and the joint error."""
    from torchhmc.initial_pose.auto_search import SearchKnobs
    from torchhmc.pipeline.settings import TrackerSettings
    from torchhmc.pipeline.tracker import build_tracker
    from torchhmc.sequence.loader import open_sequence

    knobs = SearchKnobs(face_frames=face_frames)
    settings = TrackerSettings(init="auto", observe=observe, auto_init=knobs)
    tracker = build_tracker(settings, open_sequence(rec))
    model = tracker.model
    joints = model.joints(tracker.prior_mean[None].to(model.lower)).cpu().numpy()[0]
    names = tuple(model.spec.evaluation_joint_names)
    truth = read_ground_truth(seq / GROUND_TRUTH)
    index = [list(truth.names).index(n) for n in names]
    true_joints = truth.joints[0][index]
    cosine = float(np.clip(facing(joints, names) @ facing(true_joints, names), -1.0, 1.0))
    angle = float(np.degrees(np.arccos(cosine)))
    error = joint_error_mm(joints[None], truth.joints[:1], names, truth.names)
    return {"angle_deg": round(angle, 1), "right": angle < 90.0, "error_mm": float(error.mean())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--work", type=Path, default=ROOT / "outputs" / "bench_heading")
    parser.add_argument("--face-frames", type=int, nargs="+", default=[1, 5])
    parser.add_argument(
        "--conditions", nargs="+", default=["plates", "segmenter"], choices=list(CONDITIONS)
    )
    parser.add_argument("--clips", nargs="+", default=list(TUNING))
    args = parser.parse_args()
    totals = {f: 0 for f in args.face_frames}
    count = 0
    for spec in args.clips:
        name, seq = render(spec, args.work)
        for condition in args.conditions:
            plates = condition == "plates"
            rec = recording(seq, args.work / name / f"rec_{condition}", plates)
            observe = CONDITIONS[condition]
            count += 1
            for face_frames in args.face_frames:
                try:
                    row = first_pose_facing(seq, rec, observe, face_frames)
                except InputError as exc:  # init=auto stopped before any heading was chosen
                    row = {"right": False, "stopped": str(exc).split(": ", 2)[-1][:120]}
                totals[face_frames] += int(row["right"])
                if "error_mm" in row:
                    row["error_mm"] = round(row["error_mm"], 1)
                print(json.dumps({"clip": name, "condition": condition, "face_frames": face_frames}
                                 | row), flush=True)  # fmt: skip
    for face_frames, right in totals.items():
        print(json.dumps({"face_frames": face_frames, "right": right, "of": count}))


if __name__ == "__main__":
    main()
