"""The study's clips: rendered once, checked against their entry, bad entries named."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from torchhmc.body.model import BodyModel
from torchhmc.errors import InputError
from torchhmc.evaluate.sequences import clip_entry, clip_files, study_sequence

CLIP = {"motion": "pointing", "seconds": 0.4, "fps": 10, "loop": "pingpong", "clip": 0.2}


def test_a_clip_is_rendered_once_and_then_reused(tmp_path: Path) -> None:
    spec = BodyModel.load("cones22").spec
    name, seq, identity = study_sequence("p", {"p": CLIP}, tmp_path, spec, "conf/study/x.yaml")
    assert name == "p" and seq.num_frames == 4
    assert identity["clip"]["motion"] == "pointing" and identity["clip"]["preset"] == "clean"
    stamp = (tmp_path / "p" / "metadata.json").stat().st_mtime_ns
    again = study_sequence("p", {"p": CLIP}, tmp_path, spec, "conf/study/x.yaml")[1]
    assert again.num_frames == 4
    assert (tmp_path / "p" / "metadata.json").stat().st_mtime_ns == stamp  # not rendered again
    # a folder given by path is used as it is
    by_path = study_sequence(str(tmp_path / "p"), {}, tmp_path, spec, "conf/study/x.yaml")
    assert by_path[0] == "p" and by_path[2]["folder"] == str((tmp_path / "p").resolve())
    # the same name with another entry is refused, the folder kept
    with pytest.raises(InputError, match="rendered from another entry"):
        study_sequence("p", {"p": {**CLIP, "seed": 3}}, tmp_path, spec, "conf/study/x.yaml")
    assert json.loads((tmp_path / "p" / "metadata.json").read_text())["clip"]["seed"] == 0


@pytest.mark.parametrize(
    ("raw", "field"),
    [
        ({"seconds": 1}, "sequences.c.motion"),
        ({**CLIP, "speed": 2}, "sequences.c.speed"),
        ({**CLIP, "fps": 0}, "sequences.c.fps"),
        ({**CLIP, "loop": "circle"}, "sequences.c.loop"),
    ],
)
def test_bad_entries_name_the_field(raw: dict, field: str) -> None:
    with pytest.raises(InputError) as caught:
        clip_entry("c", raw, "conf/study/x.yaml")
    assert caught.value.field == field


# --- the recordings' folder: `mocap`, never the working directory ------------------------------

SHARED = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "mocap"


def _study(name: str, *overrides: str) -> dict:
    from hydra import compose, initialize_config_module
    from omegaconf import OmegaConf

    with initialize_config_module("torchhmc.conf", version_base="1.3"):
        cfg = compose("evaluate", overrides=[f"study={name}", "out=x", *overrides])
    return OmegaConf.to_container(cfg, resolve=False)


@pytest.mark.parametrize("study", ["paper", "paper_pingpong", "tune", "full"])
def test_study_clips_resolve_from_any_folder(
    study: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    if not SHARED.is_dir():
        pytest.skip(f"shared mocap data absent: {SHARED}")
    monkeypatch.chdir(tmp_path)  # nothing relative to the working folder
    cfg = _study(study)
    assert cfg["mocap"] is None
    for name, raw in cfg["sequences"].items():
        files = clip_files(name, clip_entry(name, raw, study), None, study)
        assert Path(files["motion"]).is_file() and Path(files["motion"]).is_absolute()
        assert Path(files["motion"]).resolve().is_relative_to(SHARED.resolve())


def test_a_missing_recording_names_the_mocap_option(tmp_path: Path) -> None:
    cfg = _study("paper", f"mocap={tmp_path}")
    raw = cfg["sequences"]["fitness"]
    with pytest.raises(InputError) as info:
        clip_files("fitness", clip_entry("fitness", raw, "paper.yaml"), Path(cfg["mocap"]), "x")
    message = str(info.value)
    assert message == (
        f"x: sequences.fitness.motion: cmu/13_30.amc is not in mocap={tmp_path}, "
        "expected the folder of the recordings: pass mocap=DIR"
    )
    # built-in motions and absolute paths do not look in mocap
    assert clip_files("w", {"motion": "walking"}, tmp_path, "x")["motion"] == "walking"
    with pytest.raises(InputError, match=r"sequences\.a\.skeleton: no such file /nowhere\.asf"):
        clip_files("a", {"motion": "walking", "skeleton": "/nowhere.asf"}, tmp_path, "x")


@pytest.mark.slow
def test_a_recorded_clip_renders_from_another_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    motion = "bandai-namco/dataset-2_raise-up-right-hand_normal_001.bvh"
    if not (SHARED / motion).is_file():
        pytest.skip(f"shared mocap data absent: {SHARED}")
    monkeypatch.chdir(tmp_path)
    clip = {"motion": motion, "seconds": 0.3, "fps": 10}
    spec = BodyModel.load("cones22").spec
    _, seq, identity = study_sequence("r", {"r": clip}, tmp_path / "seqs", spec, "x", SHARED)
    assert seq.num_frames == 3 and identity["clip"]["motion"] == motion  # as written


@pytest.mark.slow
def test_study_paper_runs_from_a_temporary_folder(tmp_path: Path) -> None:
    """torchhmc-evaluate study=paper started outside the repository (one tiny job)."""
    import subprocess
    import sys

    if not SHARED.is_dir():
        pytest.skip(f"shared mocap data absent: {SHARED}")
    common = [sys.executable, "-m", "torchhmc.apps.evaluate", "study=paper", "data=walking"]
    tiny = [
        "filter=condensation",
        "budget=20",
        "runs=1",
        "renderings=1",
        "frames=2",
        "progress=false",
    ]
    done = subprocess.run(
        [*common, *tiny, "out=study", "sequences.walking.seconds=0.4", "tensorboard=false"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert (tmp_path / "study" / "results.csv").is_file()
    wrong = subprocess.run(
        [*common, *tiny, "out=other", f"mocap={tmp_path}"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert wrong.returncode == 2
    assert f"is not in mocap={tmp_path}, expected the folder of the recordings" in wrong.stderr


#: The graded grids' motion classes (docs/study.md, "The recordings", "The full data"):
#: clip -> class, and how many recordings each class takes.
GRID_CLASSES = {
    "paper": {
        "walking": "walking",
        "walking_cmu": "walking",
        "arm_waving": "arm waving",
        "arm_raising": "arm waving",
        "pointing": "pointing",
        "fitness": "fitness",
    },
    "full": {
        "walking": "walking",
        "walking_cmu": "walking",
        "walking_turn_tired": "walking",
        "walking_turn_elderly": "walking",
        "arm_waving": "arm waving",
        "arm_waving_youthful": "arm waving",
        "arm_waving_bye": "arm waving",
        "pointing": "pointing",
        "pointing_feminine": "pointing",
        "pointing_old": "pointing",
        "fitness": "fitness",
        "fitness_13_31": "fitness",
        "fitness_13_29": "fitness",
    },
}
GRID_COUNTS = {
    "paper": {"walking": 2, "arm waving": 2, "pointing": 1, "fitness": 1},
    "full": {"walking": 4, "arm waving": 3, "pointing": 3, "fitness": 3},
}


@pytest.mark.parametrize("study", sorted(GRID_CLASSES))
def test_a_graded_grid_plays_each_recording_once_forward(study: str) -> None:
    """study=paper and study=full: every clip is a stretch of its recording played once
    (no back and forth, no ``clip`` shorter than the sequence), inside the recording, with
    a seed of its own; each class takes the recordings GRID_COUNTS says (full: every
    class at least two, all the shared data has); the sweep covers every clip; the full
    grid's clips that the paper grid has are the same entries (they render alike)."""
    if not SHARED.is_dir():
        pytest.skip(f"shared mocap data absent: {SHARED}")
    from omegaconf import OmegaConf

    from torchhmc.motion.readers import read_motion
    from torchhmc.motion.resample import resampled_length
    from torchhmc.resources import config_file

    cfg = _study(study)
    clips = cfg["sequences"]
    assert set(clips) == set(GRID_CLASSES[study])
    preset = OmegaConf.load(config_file("study", study))
    assert preset.hydra.sweeper.params.data.split(",") == list(clips)
    assert cfg["renderings"] == 3 and cfg["runs"] % cfg["renderings"] == 0
    files: dict[str, set[str]] = {}
    seeds = [raw["seed"] for raw in clips.values()]
    assert len(set(seeds)) == len(seeds)
    for name, raw in clips.items():
        entry = clip_entry(name, raw, f"{study}.yaml")
        assert entry["loop"] == "none" and entry["clip"] is None, name
        found = clip_files(name, entry, None, f"{study}.yaml")
        motion = read_motion(Path(str(found["motion"])), skeleton=found["skeleton"])
        recorded = resampled_length(motion, float(entry["fps"])) / float(entry["fps"])
        assert entry["start"] + entry["seconds"] <= recorded + 1e-6, (name, recorded)
        files.setdefault(GRID_CLASSES[study][name], set()).add(str(entry["motion"]))
    assert {c: len(f) for c, f in files.items()} == GRID_COUNTS[study]
    if study == "full":
        paper = _study("paper")["sequences"]
        for name in set(paper) & set(clips):
            assert clips[name] == paper[name], name


def test_the_full_grid_takes_whole_takes() -> None:
    """study=full plays each recording over its whole length (within a frame at 15 fps,
    whole exercises for fitness by the labels' last frame) but the two paper walks, which
    leave the floor."""
    if not SHARED.is_dir():
        pytest.skip(f"shared mocap data absent: {SHARED}")
    import json

    from torchhmc.motion.readers import read_motion
    from torchhmc.motion.resample import resampled_length

    for name, raw in _study("full")["sequences"].items():
        if name in ("walking", "walking_cmu"):
            continue
        entry = clip_entry(name, raw, "full.yaml")
        found = clip_files(name, entry, None, "full.yaml")
        motion = read_motion(Path(str(found["motion"])), skeleton=found["skeleton"])
        recorded = resampled_length(motion, 15.0) / 15.0
        assert entry["start"] == 0 and recorded - entry["seconds"] < 0.1 + 1e-6, name
        labels = Path(str(found["motion"])).with_suffix(".segments.json")
        if labels.is_file():  # the last exercise ends inside the clip's last frame
            last = json.loads(labels.read_text())["segments"][-1]["amc_frames_120fps"][1]
            assert last / 120.0 - entry["seconds"] < 0.1, name
