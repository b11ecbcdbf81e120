"""The truth fit: made once per sequence and body, kept beside the sequence under a
fingerprint, read back bit for bit, made again when what decides it changes, and
never a reason for a run to fail."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from torchhmc.body.model import BodyModel
from torchhmc.initial_pose import truth_fit
from torchhmc.initial_pose.truth_fit import CACHE_FOLDER, TruthFits, fit_fingerprint, fit_truth


def _clip(folder: Path, model: BodyModel, frames: int = 4, shift: float = 0.0) -> SimpleNamespace:
    """A stand-in sequence at ``folder``: a truth of ``frames`` standing poses, the root
    moved by ``shift`` metres along x (what the fit reads of a sequence)."""
    pose = model.neutral.clone()
    pose[0] += shift
    joints = model.joints(pose.expand(frames, -1)).numpy().astype(np.float32)
    truth = SimpleNamespace(
        joints=joints, names=model.spec.evaluation_joint_names, frames=np.arange(frames)
    )
    return SimpleNamespace(path=folder, ground_truth=truth, num_frames=frames)


@pytest.fixture
def user_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The user's cache folder, inside the test's own folder."""
    place = tmp_path / "user-cache"
    monkeypatch.setenv("TORCHHMC_CACHE", str(place))
    return place


def _refuse_to_fit(*_: object) -> None:
    raise AssertionError("the fit ran although a stored fit was there")


def test_the_second_lookup_reads_the_stored_fit_bit_for_bit(
    tmp_path: Path,
    model: BodyModel,
    user_cache: Path,
    monkeypatch: pytest.MonkeyPatch,
    caplog: pytest.LogCaptureFixture,
) -> None:
    clip = _clip(tmp_path / "seq", model)
    fresh = fit_truth(clip, model.spec)
    first = TruthFits()
    with caplog.at_level("INFO", logger="torchhmc"):
        poses = first.poses(clip, model.spec)
    assert first.computed == 1
    # a step of seconds says what it does, and when it is done
    assert "truth fit: fitting the body to the 4 ground-truth frames of seq" in caplog.text
    assert "truth fit: done in" in caplog.text
    np.testing.assert_array_equal(poses, fresh)  # the stored fit is the fit itself
    stored = list((tmp_path / "seq" / CACHE_FOLDER).glob("truth_fit-*.npz"))
    assert [p.name for p in stored] == [f"truth_fit-{fit_fingerprint(clip, model.spec)}.npz"]
    assert not user_cache.exists()  # the sequence's own folder comes first
    monkeypatch.setattr(truth_fit, "fit_truth", _refuse_to_fit)
    again = TruthFits()  # another run: nothing in memory, the file on disk
    read = again.poses(clip, model.spec)
    assert again.computed == 0
    assert read.dtype == np.float64 and np.array_equal(read, fresh)  # bit for bit
    read += 1.0  # the caller's copy
    assert np.array_equal(again.poses(clip, model.spec), fresh)


def test_a_changed_truth_or_body_is_fitted_again(
    tmp_path: Path, model: BodyModel, user_cache: Path
) -> None:
    folder = tmp_path / "seq"
    fits = TruthFits()
    base = fits.poses(_clip(folder, model), model.spec)
    moved = fits.poses(_clip(folder, model, shift=0.25), model.spec)  # the truth file changed
    assert fits.computed == 2
    assert abs((moved[:, 0] - base[:, 0]).mean() - 0.25) < 0.01  # the new truth's fit
    longer = model.spec.resized(lengths={"torso": 0.7})
    assert fit_fingerprint(_clip(folder, model), longer) != fit_fingerprint(
        _clip(folder, model), model.spec
    )
    TruthFits().poses(_clip(folder, model), longer)
    assert len(list((folder / CACHE_FOLDER).glob("truth_fit-*.npz"))) == 3
    # the partition set is not part of the fit: the same file serves every filter
    assert fit_fingerprint(_clip(folder, model), model.spec.with_partition_set("limbs")) == (
        fit_fingerprint(_clip(folder, model), model.spec)
    )


def test_an_unwritable_sequence_falls_back_to_the_user_cache_then_to_memory(
    tmp_path: Path, model: BodyModel, user_cache: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    blocked = tmp_path / "a-file"
    blocked.write_text("not a folder")  # nothing can be made under it, not even by root
    clip = _clip(blocked, model)
    fits = TruthFits()
    poses = fits.poses(clip, model.spec)
    assert len(list(user_cache.glob("truth_fit-*.npz"))) == 1
    monkeypatch.setattr(truth_fit, "fit_truth", _refuse_to_fit)
    assert np.array_equal(TruthFits().poses(clip, model.spec), poses)  # read from there
    monkeypatch.undo()
    monkeypatch.setenv("TORCHHMC_CACHE", str(blocked / "cache"))
    alone = TruthFits()
    kept = alone.poses(_clip(blocked, model, shift=0.1), model.spec)  # nowhere to write
    assert alone.computed == 1 and np.isfinite(kept).all()
    alone.poses(_clip(blocked, model, shift=0.1), model.spec)
    assert alone.computed == 1  # kept in memory for the run


def test_a_damaged_or_foreign_file_is_fitted_again_not_an_error(
    tmp_path: Path, model: BodyModel, user_cache: Path
) -> None:
    clip = _clip(tmp_path / "seq", model)
    good = TruthFits().poses(clip, model.spec)
    (path,) = (tmp_path / "seq" / CACHE_FOLDER).glob("truth_fit-*.npz")
    path.write_bytes(b"PK\x03\x04 half a zip")
    fits = TruthFits()
    assert np.array_equal(fits.poses(clip, model.spec), good) and fits.computed == 1
    np.savez(path, poses=good[:2], fingerprint=np.array(path.stem.split("-")[1]))  # too short
    fits = TruthFits()
    assert np.array_equal(fits.poses(clip, model.spec), good) and fits.computed == 1


def test_without_ground_truth_there_is_no_fit(tmp_path: Path, model: BodyModel) -> None:
    clip = SimpleNamespace(path=tmp_path, ground_truth=None, num_frames=3)
    assert TruthFits().poses(clip, model.spec) is None
    assert not (tmp_path / CACHE_FOLDER).exists()


def test_a_stored_fit_never_imports_the_optimiser(
    tmp_path: Path, model: BodyModel, user_cache: Path
) -> None:
    """Building torch's L-BFGS imports torch._dynamo (seconds): a run whose truth fit
    is stored must not pay for it."""
    clip = _clip(tmp_path / "seq", model)
    TruthFits().poses(clip, model.spec)
    code = (
        "import sys\n"
        "from types import SimpleNamespace\n"
        "from pathlib import Path\n"
        "import numpy as np\n"
        "from torchhmc.body.model import BodyModel\n"
        "from torchhmc.initial_pose.truth_fit import TruthFits\n"
        "model = BodyModel.load('cones22')\n"
        f"joints = np.load({str(tmp_path / 'joints.npy')!r})\n"
        "truth = SimpleNamespace(joints=joints, names=model.spec.evaluation_joint_names,\n"
        "                        frames=np.arange(len(joints)))\n"
        f"clip = SimpleNamespace(path=Path({str(clip.path)!r}), ground_truth=truth)\n"
        "fits = TruthFits()\n"
        "assert fits.poses(clip, model.spec) is not None and fits.computed == 0\n"
        "print('torch._dynamo' in sys.modules)\n"
    )
    np.save(tmp_path / "joints.npy", clip.ground_truth.joints)
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    assert done.stdout.strip() == "False"


def test_the_initial_pose_and_the_diagnostic_share_one_fit(
    tmp_path: Path, user_cache: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from torchhmc.pipeline import TrackerSettings, build_tracker
    from torchhmc.synth.clips import ClipRequest, render_clip

    request = ClipRequest(
        "walking", start=2.0, seconds=0.12, preset="clean", video="png", fit_fps=0.0
    )
    seq = render_clip(request, tmp_path / "walk", BodyModel.load("cones22").spec)
    calls: list[int] = []
    real = truth_fit.fit_truth

    def counted(seq_: object, spec: object) -> np.ndarray:
        calls.append(1)
        return real(seq_, spec)  # type: ignore[arg-type]

    monkeypatch.setattr(truth_fit, "fit_truth", counted)
    settings = TrackerSettings(filter="partitioned_qrs", budget=40, start=1, init="ground_truth")
    tracker = build_tracker(settings, seq)
    stored = seq.path / CACHE_FOLDER
    assert len(calls) == 1 and not stored.exists()  # a run refused now leaves nothing
    result = tracker.track(seq, seed=0, stop=3)
    assert len(calls) == 1 and result.truth_log_l is not None
    assert len(list(stored.glob("truth_fit-*.npz"))) == 1  # tracking keeps it
    fit = tracker.fits.poses(seq, tracker.model.spec)
    assert torch.equal(tracker.prior_mean, torch.from_numpy(fit[1]).float())
    build_tracker(settings, seq).track(seq, seed=0, stop=3)  # a second run: from the file
    assert len(calls) == 1
