"""The bad-input matrix: every user mistake through the real entry points.

Each case runs an app's ``main`` (the console script, Hydra included) with a
mistaken option or file and asserts: exit status 2, exactly one line on
stderr naming the file or option, and every file that was there before
byte-identical afterwards (nothing lost, nothing half-written, nothing new
beside the mistaken output). The fast suite runs the cases in-process (a
subprocess costs seconds here for torch's import); ``-m slow`` runs the same
cases as subprocesses, as a user would.
"""

from __future__ import annotations

import copy
import hashlib
import importlib
import io
import json
import os
import shutil
import subprocess
import sys
from contextlib import redirect_stderr
from dataclasses import dataclass
from pathlib import Path
from unittest import mock

import cv2
import numpy as np
import pytest
from omegaconf import DictConfig, OmegaConf, open_dict

from torchhmc.atomic import StagedFolder, mark
from torchhmc.body.model import BodyModel
from torchhmc.camera.calibration import load_rig
from torchhmc.sequence import format as fmt
from torchhmc.sequence.writer import SequenceWriter

FRAMES = 4
#: Staged folders the workspace keeps open (their one-writer locks held) for the module.
_HELD: list[StagedFolder] = []


def _write_sequence(out: Path) -> None:
    """A small, consistent torchhmc sequence: noise images, masks, 4 frames of truth."""
    rig = load_rig("trinocular")
    spec = BodyModel.load("cones22").spec
    rng = np.random.default_rng(0)
    w, h = rig.image_sizes[0]
    plates = np.zeros((3, h, w, 3), np.uint8)
    plates[..., 1] = np.arange(w, dtype=np.uint8)  # small PNGs: the snapshots stay cheap
    with SequenceWriter(out, rig, 25.0, video="png") as writer:
        writer.write_background(plates)
        for t in range(FRAMES):
            images, masks = plates.copy(), np.zeros((3, h, w), bool)
            masks[:, 100:300, 200 + 10 * t : 300 + 10 * t] = True
            images[masks] = 200
            writer.write_frame(images, masks)
        names = spec.evaluation_joint_names
        truth = fmt.GroundTruth(
            joints=rng.normal(0, 0.3, (FRAMES, len(names), 3)).astype(np.float32),
            names=names,
            fps=25.0,
            frames=np.arange(FRAMES),
        )
        writer.finish(truth, {"source": "test"})


BVH_HEADER = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  End Site
  {
    OFFSET 0 10 0
  }
}
MOTION
Frames: 2
Frame Time: FRAME_TIME
0 90 0 0 0 0
1 90 0 0 0 0
"""


@pytest.fixture(scope="module")
def ws(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A workspace holding every bad file the cases name (made once per module)."""
    root = tmp_path_factory.mktemp("bad_input")
    seq = root / "seq"
    _write_sequence(seq)
    # ground truth shorter than the videos
    shutil.copytree(seq, root / "short_truth")
    truth = fmt.read_ground_truth(seq / fmt.GROUND_TRUTH)
    fmt.write_ground_truth(
        root / "short_truth" / fmt.GROUND_TRUTH,
        fmt.GroundTruth(truth.joints[:2], truth.names, truth.fps, np.arange(2)),
    )
    # a corrupt ground truth (a zip header, then garbage)
    shutil.copytree(seq, root / "bad_truth")
    (root / "bad_truth" / fmt.GROUND_TRUTH).write_bytes(b"PK\x03\x04" + b"\x17" * 200)
    # two cameras of one name in the calibration
    shutil.copytree(seq, root / "dup_cams")
    intri = root / "dup_cams" / fmt.CALIBRATION / "intri.yml"
    intri.write_text(intri.read_text().replace("   - cam2\n", "   - cam1\n", 1))
    # image sizes in the calibration: a string, infinite (issue #25: a 309-digit number, a
    # traceback)
    for name, value in (("w_string", '"640"'), ("w_inf", ".inf")):
        shutil.copytree(seq, root / name)
        intri = root / name / fmt.CALIBRATION / "intri.yml"
        intri.write_text(intri.read_text().replace("W_cam0: 640", f"W_cam0: {value}", 1))
    # a synth that died: only its marked .partial lies there
    (root / "died.partial").mkdir()
    mark(root / "died.partial", "sequence", state="unfinished")
    # a user's folders: a non-empty out, and a name.partial holding their work
    (root / "mine").mkdir()
    (root / "mine" / "notes.txt").write_text("my notes")
    (root / "work.partial").mkdir()
    (root / "work.partial" / "thesis.txt").write_text("years of it")
    # a link to a drawing torchhmc made, and a link to nowhere
    (root / "drawn").mkdir()
    mark(root / "drawn", "draw")
    (root / "drawn" / "model.png").write_bytes(b"png")
    (root / "drawn_link").symlink_to(root / "drawn")
    (root / "dangling").symlink_to(root / "nowhere")
    # a run being written by another process (here: this one, holding its lock)
    _HELD.append(StagedFolder(root / "busy", "track", overwrite=False))
    # a user's folder where a label with '..' would lead (issue #25: it was deleted)
    (root / "victim").mkdir()
    (root / "victim" / "thesis.txt").write_text("years of it")
    # init files
    (root / "broken.yaml").write_text("root_tx: [1, 2\nneck_flex: 3\n")
    (root / "binary.yaml").write_bytes(bytes(range(256)) * 4)
    (root / "strings.yaml").write_text("root_tx: abc\n")
    (root / "wing.yaml").write_text("l_elbow_flex: 10\nl_wing: 10\n")
    (root / "corrupt.npz").write_bytes(b"PK\x03\x04" + b"\x00" * 64)
    # calibrations and rigs
    (root / "binary.toml").write_bytes(b"\xff\xfe\x00\x81" * 50)
    (root / "strings.toml").write_text(
        "[cam_0]\nname = 'a'\nsize = [640, 480]\n"
        "matrix = [[500, 0, 320], [0, 500, 240], [0, 0, 1]]\n"
        "distortions = ['x', 0, 0, 0]\nrotation = [0, 0, 0]\ntranslation = [0, 0, 3]\n"
    )
    (root / "size_nan.toml").write_text(
        "[cam_0]\nname = 'a'\nsize = [nan, 480]\n"
        "matrix = [[500, 0, 320], [0, 500, 240], [0, 0, 1]]\n"
        "distortions = [0, 0, 0, 0]\nrotation = [0, 0, 0]\ntranslation = [0, 0, 3]\n"
    )
    (root / "dup.toml").write_text(
        "".join(
            f"[cam_{i}]\nname = 'a'\nsize = [640, 480]\n"
            "matrix = [[500, 0, 320], [0, 500, 240], [0, 0, 1]]\n"
            "distortions = [0, 0, 0, 0]\nrotation = [0, 0, 0]\ntranslation = [0, 0, 3]\n"
            for i in range(2)
        )
    )
    (root / "focal.qca.txt").write_text(
        '<calibration><cameras><camera serial="c1" viewrotation="0">'
        '<fov_video left="0" top="0" right="639" bottom="479"/>'
        '<intrinsic focalLengthU="abc" focalLengthV="32000" centerPointU="20480" '
        'centerPointV="15360" skew="0" radialDistortion1="0" radialDistortion2="0" '
        'radialDistortion3="0" tangentalDistortion1="0" tangentalDistortion2="0"/>'
        '<transform x="0" y="0" z="0" r11="1" r12="0" r13="0" r21="0" r22="1" r23="0" '
        'r31="0" r32="0" r33="1"/></camera></cameras></calibration>'
    )
    # a recording folder whose calibration is no format torchhmc reads
    (root / "rec_nocal").mkdir()
    video = cv2.VideoWriter(
        str(root / "rec_nocal" / "cam0.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 25.0, (64, 48)
    )
    video.write(np.zeros((48, 64, 3), np.uint8))
    video.release()
    (root / "rec_nocal" / "Calib.txt").write_text("fx 500\n")
    # a recording folder whose video is far smaller than its calibration says: no crop
    (root / "rec_small").mkdir()
    shutil.copy(root / "rec_nocal" / "cam0.mp4", root / "rec_small" / "cam0.mp4")
    (root / "rec_small" / "Calib.toml").write_text(
        "[cam_0]\nname = 'cam0'\nsize = [640, 480]\n"
        "matrix = [[500, 0, 319.5], [0, 500, 239.5], [0, 0, 1]]\n"
        "distortions = [0, 0, 0, 0]\nrotation = [0, 0, 0]\ntranslation = [0, 0, 3]\n"
    )
    # recording folders whose background plates are doubled, or of another size
    for name in ("rec_plates_two", "rec_plate_size"):
        (root / name / "background").mkdir(parents=True)
        shutil.copy(root / "rec_nocal" / "cam0.mp4", root / name / "cam0.mp4")
        (root / name / "Calib.toml").write_text(
            (root / "rec_small" / "Calib.toml").read_text().replace("[640, 480]", "[64, 48]")
        )
    shutil.copy(root / "rec_nocal" / "cam0.mp4", root / "rec_plates_two" / "background")
    cv2.imwrite(str(root / "rec_plates_two" / "background" / "cam0.png"), np.zeros((48, 64, 3)))
    video = cv2.VideoWriter(
        str(root / "rec_plate_size" / "background" / "cam0.mp4"),
        cv2.VideoWriter_fourcc(*"mp4v"),
        25.0,
        (32, 24),
    )
    video.write(np.zeros((24, 32, 3), np.uint8))
    video.release()
    (root / "focal.yaml").write_text(
        "cameras:\n  - {name: a, position: [3, 0, 1], look_at: [0, 0, 1], focal_px: abc}\n"
    )
    # a motion whose frame time is a day
    (root / "slow.bvh").write_text(BVH_HEADER.replace("FRAME_TIME", "100000"))
    # a user's config folder: a body file with a YAML syntax error, one with a string limit
    (root / "confs" / "body").mkdir(parents=True)
    (root / "confs" / "body" / "broken.yaml").write_text("dofs: [\n  - a: 1\n")
    (root / "confs" / "body" / "binary.yaml").write_bytes(b"\xff\xfe\x00\x81" * 64)
    cones = (Path(__file__).resolve().parents[2] / "conf" / "body" / "cones22.yaml").read_text()
    (root / "confs" / "body" / "limits.yaml").write_text(
        cones.replace("limits_deg: [-40, 60]", "limits_deg: [-40, sixty]", 1)
    )
    _export_inputs(root)
    _study_inputs(root)
    _probe_inputs(root)
    return root


def _probe_inputs(root: Path) -> None:
    """The files of the second round's own probe (docs/probe.md)."""
    (root / "exprun_empty").mkdir()
    (root / "exprun_empty" / "estimates.npz").write_bytes(b"")
    (root / "dangling_export").symlink_to(root / "nowhere_export")
    (root / "nan_pose.yaml").write_text("l_elbow_flex: .nan\n")
    for name, size in (("size_half", "[640.5, 480]"), ("size_zero", "[0, 480]")):
        (root / f"{name}.toml").write_text(
            f"[cam_0]\nname = 'a'\nsize = {size}\n"
            "matrix = [[500, 0, 320], [0, 500, 240], [0, 0, 1]]\n"
            "distortions = [0, 0, 0, 0]\nrotation = [0, 0, 0]\ntranslation = [0, 0, 3]\n"
        )
    shutil.copytree(root / "seq", root / "h_negative")
    intri = root / "h_negative" / fmt.CALIBRATION / "intri.yml"
    intri.write_text(intri.read_text().replace("H_cam0: 480", "H_cam0: -480", 1))
    from torchhmc.evaluate.records import ResultsStore

    for name, change in (("study_list", None), ("study_text_budget", "x")):
        shutil.copytree(root / "study_no_key", root / name)
        path = root / name / "records" / "seq__condensation__b10.json"
        record = json.loads((root / "study_no_npz" / "records" / path.name).read_text())
        path.write_text(json.dumps([record] if change is None else record | {"budget": change}))
        assert ResultsStore(root / name).records_dir.is_dir()
    (root / "study_empty_npz").mkdir()
    shutil.copytree(root / "study_cut_npz", root / "study_empty_npz", dirs_exist_ok=True)
    (root / "study_empty_npz" / "records" / "seq__condensation__b10.npz").write_bytes(b"")


def _export_inputs(root: Path) -> None:
    """Run folders for torchhmc-export: a good one, one with a NaN, a truncated one; a
    user's folder holding a joints.trc; a file where a folder belongs."""
    import torch

    from torchhmc.export.run_folder import body_arrays

    model = BodyModel.load("cones22")
    poses = np.zeros((1, 3, len(model.spec.dofs)), np.float32)
    arrays = {
        "joints": model.joints(torch.from_numpy(poses)).numpy(),
        "poses": poses,
        "names": np.array(model.spec.evaluation_joint_names),
        "dof_names": np.array(model.spec.dof_names),
        "frames": np.arange(3),
        "fps": np.float64(25.0),
        **body_arrays(model.spec),
    }
    for name, change in (("exprun", {}), ("exprun_nan", {"joints": arrays["joints"].copy()})):
        (root / name).mkdir()
        if "joints" in change:
            change["joints"][0, 1, 2] = np.nan
        np.savez_compressed(root / name / "estimates.npz", **(arrays | change))
    shutil.copytree(root / "exprun", root / "exprun_hydra")
    (root / "exprun_hydra" / ".hydra").mkdir()
    (root / "exprun_hydra" / ".hydra" / "config.yaml").write_text("body:\n  name: [cones22\n")
    (root / "exprun_cut").mkdir()
    whole = (root / "exprun" / "estimates.npz").read_bytes()
    (root / "exprun_cut" / "estimates.npz").write_bytes(whole[: len(whole) // 2])
    (root / "mocap").mkdir()
    (root / "mocap" / "joints.trc").write_text("a user's own marker file\n")
    (root / "afile").write_text("a file\n")


def _study_inputs(root: Path) -> None:
    """Study folders for torchhmc-report, each with one record broken: its .npz deleted or
    truncated, the record missing a key."""
    from torchhmc.evaluate.records import METRIC_COLUMNS, ResultsStore

    record = {
        "key": "seq__condensation__b10",
        "sequence": "seq",
        "filter": "condensation",
        "budget": 10,
        "runs": 2,
        "frames": 4,
        "particles": 10,
        "metrics": {f"{m}{s}": 1.0 for m in METRIC_COLUMNS for s in ("", "_lo", "_hi")},
        **{k: 1.0 for k in ("fps", "seconds")},
        "seed": 0,
        "label": None,
        "device": "cpu",
        "code_version": "test",
        "fingerprint": "0",
    }
    for name in ("study_no_npz", "study_cut_npz", "study_no_key"):
        store = ResultsStore(root / name)
        mark(store.root, "study")
        store.write(record, {"draws_rmse_mm": np.ones(8)})
        store.aggregate()
    (root / "study_no_npz" / "records" / "seq__condensation__b10.npz").unlink()
    cut = root / "study_cut_npz" / "records" / "seq__condensation__b10.npz"
    cut.write_bytes(cut.read_bytes()[:40])
    broken = {k: v for k, v in record.items() if k != "filter"}
    path = root / "study_no_key" / "records" / "seq__condensation__b10.json"
    path.write_text(json.dumps(broken))


@dataclass(frozen=True)
class Case:
    """One mistake: the app, its arguments ({ws} is the workspace) and what stderr must say."""

    id: str
    app: str
    args: tuple[str, ...]
    says: str


def _track(*args: str) -> tuple[str, ...]:
    return ("data={ws}/seq", "out={ws}/run", "progress=false", *args)


CASES = [
    # track: options
    Case("budget-text", "track", _track("budget=abc"), "track: budget: got 'abc'"),
    Case("budget-fraction", "track", _track("budget=150.7"), "track: budget: got 150.7"),
    Case("seed-text", "track", _track("seed=abc"), "track: seed: got 'abc'"),
    Case(
        "seed-huge",
        "track",
        _track("seed=9300000000000"),
        "track: seed: got 9300000000000, expected an integer >= 0 and <= 4294967295",
    ),
    Case("frames-zero", "track", _track("frames=0"), "track: frames: got 0"),
    Case("frames-negative", "track", _track("frames=-5"), "track: frames: got -5"),
    Case("frames-too-many", "track", _track("frames=9"), "track: frames: got 9 from start=0"),
    Case("start-past-end", "track", _track("start=999"), "track: start: got 999, but"),
    Case("start-negative", "track", _track("start=-3"), "track: start: got -3"),
    Case("device-tpu", "track", _track("device=tpu"), "track: device: got 'tpu'"),
    Case("cues-empty", "track", _track("cues=[]"), "config: cues: is empty or removed"),
    Case("cues-removed", "track", _track("~cues"), "config: cues: is empty or removed"),
    Case(
        "sharpness-zero",
        "track",
        _track("cues.sharpness=0"),
        "cues.sharpness: got 0, expected a number > 0",
    ),
    Case(
        "weights-zero",
        "track",
        _track("cues.silhouette=0", "cues.dual=0", "cues.skin=0", "cues.edge=0"),
        "the weights silhouette, dual, skin and edge are all 0",
    ),
    # cues: an unknown cue, a bad cue setting, a cue needing a layer the observer cannot make
    Case(
        "cue-unknown",
        "track",
        _track("+cues.toy=1"),
        "cues.toy: unknown key (no such setting or registered cue), expected one of",
    ),
    Case(
        "cue-dual-method",
        "track",
        _track("cues.dual_method=pixels"),
        "cues.dual_method: got 'pixels', expected one of ['area', 'samples']",
    ),
    Case(
        "cue-skin-hidden",
        "track",
        _track("cues=all", "cues.skin_hidden=drop"),
        "cues.skin_hidden: got 'drop', expected one of ['score', 'skip']",
    ),
    Case(
        "cue-edge-points",
        "track",
        _track("cues.edge_points=0"),
        "cues.edge_points: got 0, expected an integer >= 1",
    ),
    Case("cue-backend", "track", _track("cues.backend=gpu"), "cues.backend: got 'gpu'"),
    Case(
        "filter-reseed-from",
        "track",
        _track("filter.reseed_from=hull"),
        "filter.reseed_from: got 'hull', expected one of ['limits', 'standard_poses']",
    ),
    Case(
        "cue-layer-missing",
        "track",
        _track("observe.edges=false"),
        "cues.edge: needs the observation layer 'edges', which the observer",
    ),
    Case("noise-negative", "track", _track("init_noise=-1"), "track: init_noise: got -1"),
    Case("overlay-text", "track", _track("overlay=maybe"), "track: overlay: got 'maybe'"),
    Case(
        "observe-max-pixels-negative",
        "track",
        _track("observe.max_pixels=-5"),
        "observe.max_pixels: got -5, expected 0 (full resolution) or an integer in [4096,",
    ),
    Case(
        "observe-max-pixels-text",
        "track",
        _track("observe.max_pixels=vga"),
        "observe.max_pixels: got 'vga', expected 0 (full resolution) or an integer",
    ),
    Case(
        "observe-person-segmenter-unknown",
        "track",
        _track("observe.person_segmenter=yes"),
        "observe.person_segmenter: got 'yes', expected one of ['none', 'pose']",
    ),
    Case(
        "observe-person-widen-too-wide",
        "track",
        _track("observe.person_widen_px=500"),
        "observe.person_widen_px: got 500, expected an integer in [0, 101]",
    ),
    # track: init=auto's search (checked whatever init is: before any work)
    Case(
        "auto-init-particles-zero",
        "track",
        _track("auto_init.particles=0"),
        "track: auto_init.particles: got 0, expected an integer >= 1",
    ),
    Case(
        "auto-init-shrink-above-one",
        "track",
        _track("auto_init.shrink=1.5"),
        "track: auto_init.shrink: got 1.5, expected a number > 0 and < 1",
    ),
    Case(
        "auto-init-layers-text",
        "track",
        _track("auto_init.layers=abc"),
        "track: auto_init.layers: got 'abc', expected an integer",
    ),
    # Hydra itself refuses a key the block lacks (the whole console script, WHOLE) ...
    Case(
        "auto-init-unknown",
        "track",
        _track("auto_init.foo=1"),
        "config: Could not override 'auto_init.foo'",
    ),
    # ... and torchhmc one added to it
    Case(
        "auto-init-unknown-added",
        "track",
        _track("+auto_init.foo=1"),
        "track: auto_init.foo: unknown option, expected one of ['particles',",
    ),
    # ... and a whole option added with + (Hydra's own advice for a typo), as a misspelling
    Case(
        "added-filter-typo",
        "track",
        _track("+filtr=apf"),
        "track: filtr: unknown option (added by +filtr=apf) (did you mean filter?)",
    ),
    Case(
        "added-budget-typo",
        "track",
        _track("+budgte=10"),
        "track: budgte: unknown option (added by +budgte=10) (did you mean budget?)",
    ),
    Case(
        "evaluate-added-typo",
        "evaluate",
        ("data={ws}/seq", "out={ws}/study", "runs=2", "+budgte=10"),
        "evaluate: budgte: unknown option (added by +budgte=10)",
    ),
    Case(
        "synth-added-typo",
        "synth",
        ("out={ws}/new", "++secnds=1"),
        "synth: secnds: unknown option (added by ++secnds=1) (did you mean seconds?)",
    ),
    # track: the run folder
    Case(
        "out-not-empty",
        "track",
        ("data={ws}/seq", "out={ws}/mine", "progress=false"),
        "mine: out: exists and is not empty; pass overwrite=true",
    ),
    Case(
        "overwrite-users-folder",
        "track",
        ("data={ws}/seq", "out={ws}/mine", "overwrite=true", "progress=false"),
        "mine: out: exists and was not made by torchhmc",
    ),
    Case(
        "overwrite-a-sequence",
        "track",
        ("data={ws}/seq", "out={ws}/seq", "overwrite=true", "progress=false"),
        "seq: out: holds a torchhmc sequence, not a track",
    ),
    Case(
        "out-read-only",
        "track",
        ("data={ws}/seq", "out=/proc/torchhmc-run", "progress=false"),
        "/proc/torchhmc-run: out: /proc cannot be written",
    ),
    # track: the sequence, checked when opened
    Case(
        "out-being-written",
        "track",
        ("data={ws}/seq", "out={ws}/busy", "overwrite=true", "progress=false"),
        "busy: out: another torchhmc process is writing it (pid",
    ),
    Case(
        "truth-shorter",
        "track",
        ("data={ws}/short_truth", "out={ws}/run", "progress=false"),
        "short_truth/ground_truth.npz: joints: 2 frames of ground truth for frames 0..3",
    ),
    Case(
        "truth-corrupt",
        "track",
        ("data={ws}/bad_truth", "out={ws}/run", "progress=false"),
        "bad_truth/ground_truth.npz: unreadable",
    ),
    Case(
        "cameras-same-name",
        "track",
        ("data={ws}/dup_cams", "out={ws}/run", "progress=false"),
        "camera name 'cam1' repeats",
    ),
    Case(
        "calibration-width-string",
        "track",
        ("data={ws}/w_string", "out={ws}/run", "progress=false"),
        "w_string/calibration/intri.yml: W_cam0: got '640', expected a whole number of pixels",
    ),
    Case(
        "calibration-width-inf",
        "track",
        ("data={ws}/w_inf", "out={ws}/run", "progress=false"),
        "w_inf/calibration/intri.yml: W_cam0, H_cam0: got [inf, 480.0], expected whole",
    ),
    Case(
        "recording-no-calibration",
        "track",
        ("data={ws}/rec_nocal", "out={ws}/run", "progress=false"),
        "rec_nocal: calibration: 0 calibrations []; ",
    ),
    Case(
        "recording-size-no-crop",
        "track",
        ("data={ws}/rec_small", "out={ws}/run", "progress=false"),
        "rec_small/cam0.mp4: size: 64 x 48 images, but the calibration's camera 'cam0' is "
        "640 x 480, expected the calibrated size, or one cropped by at most 12 x 9 px",
    ),
    Case(
        "recording-two-plates",
        "track",
        ("data={ws}/rec_plates_two", "out={ws}/run", "progress=false"),
        "rec_plates_two/background: plate: ['cam0.mp4', 'cam0.png'] for camera 'cam0', "
        "expected one: cam0.png (the empty scene) or cam0.mp4 (a short clip of it)",
    ),
    Case(
        "recording-plate-clip-size",
        "track",
        ("data={ws}/rec_plate_size", "out={ws}/run", "progress=false"),
        "rec_plate_size/background/cam0.mp4: size: 32 x 24, expected camera 'cam0': 64 x 48",
    ),
    Case(
        "data-interrupted-synth",
        "track",
        ("data={ws}/died", "out={ws}/run", "progress=false"),
        "died: data: no such folder (an unfinished died.partial",
    ),
    # track: init files
    Case(
        "init-yaml-syntax",
        "track",
        _track("init=file", "init_file={ws}/broken.yaml"),
        "broken.yaml: not valid YAML at line",
    ),
    Case(
        "init-binary",
        "track",
        _track("init=file", "init_file={ws}/binary.yaml"),
        "binary.yaml: not a text file",
    ),
    Case(
        "init-string-value",
        "track",
        _track("init=file", "init_file={ws}/strings.yaml"),
        "strings.yaml: root_tx: got 'abc', expected a number",
    ),
    Case(
        "init-unknown-dof",
        "track",
        _track("init=file", "init_file={ws}/wing.yaml"),
        "wing.yaml: l_wing: unknown DOF of the body cones22, expected one of",
    ),
    Case(
        "draw-pose-unknown-dof",
        "draw",
        ("out={ws}/pic", "+pose.l_wing=10"),
        "draw: pose.l_wing: unknown DOF of the body cones22",
    ),
    Case(
        "init-corrupt-npz",
        "track",
        _track("init=file", "init_file={ws}/corrupt.npz"),
        "corrupt.npz: not a readable .npz",
    ),
    # body files named by their real path
    Case(
        "body-yaml-syntax",
        "track",
        ("--config-dir", "{ws}/confs", "body=broken", *_track()),
        "confs/body/broken.yaml: line 2: not valid YAML",
    ),
    Case(
        "body-binary",
        "track",
        ("--config-dir", "{ws}/confs", "body=binary", *_track()),
        "confs/body/binary.yaml: not a text file, expected YAML",
    ),
    Case(
        "body-string-limit",
        "draw",
        ("--config-dir", "{ws}/confs", "body=limits", "out={ws}/pic"),
        "confs/body/limits.yaml: dofs[6].limits_deg: got [-40, 'sixty']",
    ),
    # synth
    Case(
        "synth-start-negative",
        "synth",
        ("out={ws}/new", "start=-5"),
        "synth: start: got -5",
    ),
    Case("synth-seconds-huge", "synth", ("out={ws}/new", "seconds=1e6"), "seconds: got 1e+06"),
    Case("synth-fps-text", "synth", ("out={ws}/new", "fps=abc"), "synth: fps: got 'abc'"),
    Case(
        "synth-fps-low",
        "synth",
        ("out={ws}/new", "fps=0.5", "seconds=2"),
        "walking: fps: got 0.5, which gives 1 frame(s) in seconds=2 from start=0 s",
    ),
    Case("synth-fps-zero", "synth", ("out={ws}/new", "fps=0"), "synth: fps: got 0"),
    Case(
        "synth-users-partial",
        "synth",
        ("out={ws}/work", "seconds=0.4"),
        "work.partial beside it is not torchhmc's",
    ),
    Case(
        "synth-out-not-empty",
        "synth",
        ("out={ws}/mine", "seconds=0.4"),
        "mine: out: exists and is not empty",
    ),
    Case(
        "synth-bvh-frame-time",
        "synth",
        ("motion={ws}/slow.bvh", "out={ws}/new"),
        "slow.bvh: line 13: Frame Time 100000 s",
    ),
    Case(
        "synth-binary-toml",
        "synth",
        ("rig=calibration", "rig.calibration={ws}/binary.toml", "out={ws}/new"),
        "binary.toml: not a text file, expected TOML",
    ),
    # draw
    Case(
        "draw-toml-distortion-text",
        "draw",
        ("rig=calibration", "rig.calibration={ws}/strings.toml", "out={ws}/pic"),
        "strings.toml: cam_0.distortions: got 'x'",
    ),
    Case(
        "draw-toml-size-nan",
        "draw",
        ("rig=calibration", "rig.calibration={ws}/size_nan.toml", "out={ws}/pic"),
        "size_nan.toml: cam_0.size: got [nan, 480.0], expected whole numbers of pixels",
    ),
    Case(
        "draw-toml-same-name",
        "draw",
        ("rig=calibration", "rig.calibration={ws}/dup.toml", "out={ws}/pic"),
        "camera name 'a' repeats",
    ),
    Case(
        "draw-qualisys-focal-text",
        "draw",
        ("rig=calibration", "rig.calibration={ws}/focal.qca.txt", "out={ws}/pic"),
        "focal.qca.txt: camera[c1].intrinsic.focalLengthU: got 'abc', expected a number",
    ),
    Case(
        "draw-rig-focal-text",
        "draw",
        ("rig=calibration", "rig.calibration={ws}/focal.yaml", "out={ws}/pic"),
        "focal.yaml: cameras[0].focal_px: got 'abc'",
    ),
    Case("draw-pattern-zero", "draw", ("out={ws}/pic", "pattern.along=0"), "pattern.along: got 0"),
    Case(
        "draw-pose-text",
        "draw",
        ("out={ws}/pic", "pose.l_elbow_flex=abc"),
        "draw: pose.l_elbow_flex: got 'abc'",
    ),
    Case(
        "draw-overwrite-a-link",
        "draw",
        ("out={ws}/drawn_link", "overwrite=true"),
        "drawn_link: out: is a symbolic link (to ",
    ),
    Case(
        "draw-a-dangling-link",
        "draw",
        ("out={ws}/dangling",),
        "dangling: out: is a symbolic link (to ",
    ),
    Case("draw-out-not-empty", "draw", ("out={ws}/mine",), "mine: out: exists and is not empty"),
    # evaluate
    Case(
        "evaluate-budget-text",
        "evaluate",
        ("data={ws}/seq", "out={ws}/study", "budget=abc", "runs=2"),
        "evaluate.yaml: budget: got 'abc'",
    ),
    Case(
        "evaluate-auto-init-spread-zero",
        "evaluate",
        ("data={ws}/seq", "out={ws}/study", "runs=2", "auto_init.heading_deg=0"),
        "evaluate.yaml: auto_init.heading_deg: got 0, expected a number > 0",
    ),
    Case(
        "evaluate-seed-times-renderings",
        "evaluate",
        ("data=walk_builtin", "out={ws}/study", "runs=2", "renderings=2", "seed=4294967295"),
        "evaluate.yaml: seed: got 4294967295 with renderings=2, expected seed * renderings",
    ),
    Case(
        "synth-seed-huge",
        "synth",
        ("out={ws}/new", "seed=1e13"),
        "synth: seed: got 10000000000000, expected an integer >= 0 and <= 4294967295",
    ),
    Case(
        "evaluate-out-under-a-file",
        "evaluate",
        ("data={ws}/seq", "out={ws}/afile/study", "runs=2"),
        "afile/study/hydra/",  # then ": out: cannot be made (Not a directory)"
    ),
    Case(
        "evaluate-out-read-only",
        "evaluate",
        ("data={ws}/seq", "out=/proc/torchhmc-study", "runs=2"),
        "/proc/torchhmc-study: out: cannot be made (No such file or directory)",
    ),
    Case(
        "evaluate-label-escapes",
        "evaluate",
        ("data={ws}/seq", "out={ws}/study", "runs=2", "label=x/../../../victim"),
        "evaluate.yaml: label: 'x/../../../victim' would leave its folder",
    ),
    Case(
        "evaluate-label-subfolder",
        "evaluate",
        ("data={ws}/seq", "out={ws}/study", "runs=2", "label=dyn/2"),
        "evaluate.yaml: label: 'dyn/2' would leave its folder",
    ),
    Case(
        "evaluate-label-long",
        "evaluate",
        ("data={ws}/seq", "out={ws}/study", "runs=2", "label=" + "l" * 240),
        "evaluate.yaml: label: 'llll",
    ),
    Case(
        "out-name-too-long",
        "track",
        ("data={ws}/seq", "out={ws}/" + "r" * 250, "progress=false"),
        "out: its last name is 250 bytes long, expected at most 231",
    ),
    # export (argparse)
    Case(
        "export-over-users-trc",
        "export",
        ("{ws}/exprun", "--out", "{ws}/mocap"),
        "mocap: --out: holds files it did not write (no .torchhmc marker)",
    ),
    Case(
        "export-over-a-run",
        "export",
        ("{ws}/exprun", "--out", "{ws}/busy.partial"),
        "busy.partial: --out: holds a torchhmc track",
    ),
    Case(
        "export-fps-inf",
        "export",
        ("{ws}/exprun", "--fps", "inf", "--out", "{ws}/exported"),
        "torchhmc-export: --fps: got inf, expected a number > 0",
    ),
    Case(
        "export-out-a-file",
        "export",
        ("{ws}/exprun", "--out", "{ws}/afile"),
        "afile: --out: is a file, expected a folder",
    ),
    Case(
        "export-out-read-only",
        "export",
        ("{ws}/exprun", "--out", "/proc/torchhmc-export"),
        "/proc/torchhmc-export: --out: /proc cannot be written",
    ),
    Case(
        "export-truncated-estimates",
        "export",
        ("{ws}/exprun_cut", "--out", "{ws}/exported"),
        "exprun_cut/estimates.npz: unreadable (",
    ),
    Case(
        "export-broken-hydra-config",
        "export",
        ("{ws}/exprun_hydra", "--out", "{ws}/exported"),
        "exprun_hydra/.hydra/config.yaml: line 3: not valid YAML",
    ),
    Case(
        "export-nan",
        "export",
        ("{ws}/exprun_nan", "--out", "{ws}/exported"),
        "exprun_nan/estimates.npz: joints: run 0 has NaN or infinite values in 1 frame(s)",
    ),
    # report (argparse)
    Case(
        "report-record-npz-deleted",
        "report",
        ("{ws}/study_no_npz",),
        "records/seq__condensation__b10.npz: unreadable (",
    ),
    Case(
        "report-record-npz-truncated",
        "report",
        ("{ws}/study_cut_npz",),
        "records/seq__condensation__b10.npz: unreadable (",
    ),
    Case(
        "report-record-missing-key",
        "report",
        ("{ws}/study_no_key",),
        "records/seq__condensation__b10.json: filter: missing, expected a whole record",
    ),
    Case(
        "evaluate-data-nowhere",  # refused with no study marker left in the new out=
        "evaluate",
        ("data={ws}/nowhere", "out={ws}/study", "runs=2"),
        "nowhere' is neither a sequence folder nor a clip of this study",
    ),
    Case(
        "evaluate-users-folder",
        "evaluate",
        ("data={ws}/seq", "out={ws}/mine", "runs=2", "progress=false"),
        "mine: out: exists, is not empty and is not a torchhmc study folder",
    ),
    # -- the second round's own probe (docs/probe.md): 20 cases beside issue #25's
    Case(
        "probe-label-dotdot",
        "evaluate",
        ("data={ws}/seq", "out={ws}/study", "runs=2", "label=.."),
        "evaluate.yaml: label: '..' would leave its folder",
    ),
    Case(
        "probe-label-space",
        "evaluate",
        ("data={ws}/seq", "out={ws}/study", "runs=2", "label=' x'"),
        "evaluate.yaml: label: ' x' is empty or starts or ends with a space",
    ),
    Case(
        "probe-export-run-negative",
        "export",
        ("{ws}/exprun", "--run", "-1", "--out", "{ws}/exported"),
        "torchhmc-export: --run: got -1, expected 0..0",
    ),
    Case(
        "probe-export-fps-nan",
        "export",
        ("{ws}/exprun", "--fps", "nan", "--out", "{ws}/exported"),
        "torchhmc-export: --fps: got nan",
    ),
    Case(
        "probe-export-fps-overflow",
        "export",
        ("{ws}/exprun", "--fps", "1e400", "--out", "{ws}/exported"),
        "torchhmc-export: --fps: got inf",
    ),
    Case(
        "probe-export-into-a-sequence",
        "export",
        ("{ws}/exprun", "--out", "{ws}/seq"),
        "seq: --out: holds a torchhmc sequence, so nothing there is replaced",
    ),
    Case(
        "probe-export-dangling-link",
        "export",
        ("{ws}/exprun", "--out", "{ws}/dangling_export"),
        "dangling_export: --out: is a symbolic link (to ",
    ),
    Case(
        "probe-export-empty-estimates",
        "export",
        ("{ws}/exprun_empty", "--out", "{ws}/exported"),
        "exprun_empty/estimates.npz: unreadable (",
    ),
    Case(
        "probe-report-record-a-list",
        "report",
        ("{ws}/study_list",),
        "seq__condensation__b10.json: not a record (a JSON object)",
    ),
    Case(
        "probe-report-budget-text",
        "report",
        ("{ws}/study_text_budget",),
        "seq__condensation__b10.json: key: 'seq__condensation__b10' with budget 'x'",
    ),
    Case(
        "probe-report-npz-empty",
        "report",
        ("{ws}/study_empty_npz",),
        "records/seq__condensation__b10.npz: unreadable (",
    ),
    Case(
        "probe-synth-added-motion",
        "synth",
        ("out={ws}/new", "+motion_file=walk.bvh"),
        "synth: motion_file: unknown option (added by +motion_file=walk.bvh) (did you mean",
    ),
    Case(
        "probe-draw-added-key",
        "draw",
        ("out={ws}/pic", "+show_sample=true"),
        "draw: show_sample: unknown option (added by +show_sample=true) (did you mean "
        "show_samples?)",
    ),
    Case(
        "probe-synth-out-long",
        "synth",
        ("out={ws}/" + "s" * 240, "seconds=0.4"),
        "out: its last name is 240 bytes long",
    ),
    Case("probe-draw-out-a-file", "draw", ("out={ws}/afile",), "afile: out: is a file"),
    Case(
        "probe-init-nan",
        "track",
        _track("init=file", "init_file={ws}/nan_pose.yaml"),
        "nan_pose.yaml: l_elbow_flex: got nan, expected a number",
    ),
    Case(
        "probe-toml-size-fraction",
        "draw",
        ("rig=calibration", "rig.calibration={ws}/size_half.toml", "out={ws}/pic"),
        "size_half.toml: cam_0.size: got [640.5, 480.0], expected whole numbers",
    ),
    Case(
        "probe-toml-size-zero",
        "draw",
        ("rig=calibration", "rig.calibration={ws}/size_zero.toml", "out={ws}/pic"),
        "size_zero.toml: cam_0.size: got [0.0, 480.0], expected whole numbers of pixels 1..",
    ),
    Case(
        "probe-height-negative",
        "track",
        ("data={ws}/h_negative", "out={ws}/run", "progress=false"),
        "h_negative/calibration/intri.yml: W_cam0, H_cam0: got [640.0, -480.0]",
    ),
    Case(
        "probe-evaluate-seed-huge",
        "evaluate",
        ("data={ws}/seq", "out={ws}/study", "runs=2", "seed=5000000000"),
        "evaluate.yaml: seed: got 5000000000, expected an integer >= 0 and <= 4294967295",
    ),
]


def _snapshot(root: Path) -> dict[str, str]:
    """Every file under ``root`` by relative path: its content's hash (folders as 'dir',
    links as their target)."""
    found = {}
    for path in sorted(root.rglob("*")):
        key = str(path.relative_to(root))
        if path.is_symlink():
            found[key] = f"link to {os.readlink(path)}"
        else:
            found[key] = "dir" if path.is_dir() else hashlib.sha1(path.read_bytes()).hexdigest()
    return found


def _allowed_new(key: str) -> bool:
    """What a refused run may leave: Hydra's own sweep folder of a multirun (evaluate) in
    the new study folder it made for it; never a study marker, nothing in a user's folder."""
    return key.startswith("study/hydra") or key == "study"


def _args(case: Case, ws: Path) -> list[str]:
    return [a.replace("{ws}", str(ws)) for a in case.args]


#: The apps on argparse: ``main(argv)`` returns the status their console script exits with.
ARGPARSE = ("export", "report")


def _in_process(app: str, args: list[str]) -> tuple[object, str]:
    """The console script ``torchhmc-APP args`` run in this process (Hydra included)."""
    module = importlib.import_module(f"torchhmc.apps.{app}")
    stderr = io.StringIO()
    if app in ARGPARSE:
        with redirect_stderr(stderr):
            code = module.main(args)
        return code, stderr.getvalue()
    with (
        mock.patch.object(sys, "argv", [f"torchhmc-{app}", *args]),
        redirect_stderr(stderr),
        pytest.raises(SystemExit) as stopped,
    ):
        module.main()
    return stopped.value.code, stderr.getvalue()


_BASE: dict[str, DictConfig] = {}


def _composed(app: str, args: list[str]) -> tuple[object, str]:
    """The same run through the app's task with a config from Hydra's compose API.

    Composing costs most of a run here (0.5-1 s on a busy machine), so the
    default config of each app is composed once and plain ``key=value``
    overrides, parsed by Hydra's own override parser, are set on a copy; a case
    that picks a config group, removes one or names a config folder is composed
    in full, as Hydra would."""
    from hydra import compose, initialize_config_dir, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.hydra_config import HydraConfig
    from hydra.core.override_parser.overrides_parser import OverridesParser

    module = importlib.import_module(f"torchhmc.apps.{app}")
    task = module.main.__wrapped__.__wrapped__  # hydra_entry -> hydra.main -> the task
    config_dir = args[args.index("--config-dir") + 1] if "--config-dir" in args else None
    overrides = [a for a in args if a not in ("--config-dir", config_dir)]
    parsed = OverridesParser.create().parse_overrides(overrides)

    def full(extra: list[str]) -> DictConfig:
        GlobalHydra.instance().clear()
        if config_dir is None:
            context = initialize_config_module("torchhmc.conf", version_base="1.3")
        else:
            context = initialize_config_dir(config_dir, version_base="1.3")
        with context:
            return compose(app, extra, return_hydra_config=True)

    groups = ("body", "rig", "cues", "filter", "observe", "preset", "study", "hydra")
    simple = config_dir is None and all(
        (not o.is_delete() and o.key_or_group.split(".")[0] not in groups) or "." in o.key_or_group
        for o in parsed
    )
    if simple:
        if app not in _BASE:
            _BASE[app] = full([])
        cfg = copy.deepcopy(_BASE[app])
        for o in parsed:
            OmegaConf.update(cfg, o.key_or_group, o.value(), force_add=True)
    else:
        cfg = full(overrides)
    HydraConfig.instance().set_config(cfg)
    with open_dict(cfg):
        del cfg["hydra"]
    stderr = io.StringIO()
    with redirect_stderr(stderr), pytest.raises(SystemExit) as stopped:
        task(cfg)
    return stopped.value.code, stderr.getvalue()


def _check(case: Case, ws: Path, code: object, stderr: str, before: dict[str, str]) -> None:
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert code == 2, f"{case.id}: exit {code}, stderr:\n{stderr}"
    assert len(lines) == 1, f"{case.id}: expected one line, got:\n{stderr}"
    assert lines[0].startswith("error: ") and case.says in lines[0], lines[0]
    after = _snapshot(ws)
    changed = [k for k in before if after.get(k) != before[k]]
    added = [k for k in after if k not in before and not _allowed_new(k)]
    assert not changed and not added, f"{case.id}: changed {changed}, added {added}"


#: Failing while Hydra itself reads the configs: only the console script shows these.
HYDRA_TIME = ("body-yaml-syntax", "body-binary", "body-string-limit")
#: Run through the whole console script in-process in the fast suite too (one per app, and
#: a key only Hydra refuses).
WHOLE = (
    "budget-text",
    "synth-users-partial",
    "draw-pose-text",
    "auto-init-unknown",
    # the overrides as typed: only Hydra's own record of them shows the +
    "added-filter-typo",
    "added-budget-typo",
    "evaluate-added-typo",
    "synth-added-typo",
    # Hydra makes a multirun's sweep folder before the task
    "evaluate-out-under-a-file",
    "evaluate-out-read-only",
    "probe-synth-added-motion",
    "probe-draw-added-key",
)


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_mistake_in_process(case: Case, ws: Path) -> None:
    if case.id.endswith("out-read-only") and not Path("/proc/self").exists():
        pytest.skip("no /proc here")
    before = _snapshot(ws)
    whole = case.id in HYDRA_TIME or case.id in WHOLE or case.app in ARGPARSE
    code, stderr = (_in_process if whole else _composed)(case.app, _args(case, ws))
    _check(case, ws, code, stderr, before)


@pytest.mark.slow
@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_mistake_as_a_subprocess(case: Case, ws: Path) -> None:
    before = _snapshot(ws)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"}
    done = subprocess.run(
        [sys.executable, "-m", f"torchhmc.apps.{case.app}", *_args(case, ws)],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    _check(case, ws, done.returncode, done.stderr, before)


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_folder_is_refused(ws: Path, tmp_path: Path) -> None:
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        code, stderr = _in_process("draw", [f"out={locked / 'pic'}"])
    finally:
        locked.chmod(0o755)
    assert code == 2 and "cannot be written" in stderr and not any(locked.iterdir())


def test_the_record_of_a_refused_study_is_not_a_study(ws: Path) -> None:
    """A refused study leaves no marker: the user's folder is not claimed."""
    assert not (ws / "mine" / ".torchhmc").exists()
    assert json.loads((ws / "seq" / ".torchhmc").read_text())["kind"] == "sequence"
