"""The one render-once path: a clip rendered once under a lock, stamped, reused, or refused."""

from __future__ import annotations

import hashlib
import json
import threading
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from torchhmc.body.model import BodyModel
from torchhmc.body.spec import BodySpec
from torchhmc.errors import InputError
from torchhmc.evaluate.sequences import CLIP_FIELDS, study_sequence
from torchhmc.synth import clips
from torchhmc.synth.clips import ClipRequest, render_clip

# 3 frames, no stored fit: about 1.5 s to render here
TINY = ClipRequest("pointing", seconds=0.3, fps=10, fit_fps=0.0, video="png")


@pytest.fixture(scope="module")
def spec() -> BodySpec:
    return BodyModel.load("cones22").spec


def _old_study_stamp(entry: dict) -> str:
    """The stamp the study wrote into a clip's metadata.json before the path was shared,
    computed by hand: sha256 of the entry's canonical JSON, 16 hex digits."""
    text = json.dumps(entry, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def test_a_study_entry_keeps_the_stamp_it_had() -> None:
    entry = {**CLIP_FIELDS, "motion": "pointing", "seconds": 0.4, "fps": 10, "loop": "pingpong"}
    assert ClipRequest(**entry).stamp() == _old_study_stamp(entry)
    # an int stays an int: 10 and 10.0 are other JSON, and old folders were stamped as written
    assert ClipRequest(**{**entry, "fps": 10.0}).stamp() != _old_study_stamp(entry)
    # the fields that came later count once they leave their defaults
    for later in ({"centre": False}, {"video": "png"}, {"fit_fps": 0.0}):
        assert ClipRequest(**entry, **later).stamp() != ClipRequest(**entry).stamp()


def test_rendered_once_reused_and_another_request_refused(tmp_path: Path, spec: BodySpec) -> None:
    folder = tmp_path / "seqs" / "p"
    seq = render_clip(TINY, folder, spec)
    assert seq.num_frames == 3 and seq.path == folder
    written = json.loads((folder / "metadata.json").read_text())
    assert written["clip_stamp"] == TINY.stamp() and written["clip"]["motion"] == "pointing"
    made = (folder / "metadata.json").stat().st_mtime_ns
    assert render_clip(TINY, folder, spec).num_frames == 3
    assert (folder / "metadata.json").stat().st_mtime_ns == made  # not rendered again
    with pytest.raises(InputError, match="rendered from another entry") as refused:
        render_clip(replace(TINY, seed=3), folder, spec)
    assert refused.value.field == "clip_stamp" and str(folder) in str(refused.value)
    assert "\n" not in str(refused.value)
    assert (folder / "metadata.json").stat().st_mtime_ns == made  # the folder kept


def test_an_old_study_folder_is_reused_and_an_unstamped_one_refused(
    tmp_path: Path, spec: BodySpec
) -> None:
    raw = {"motion": "pointing", "seconds": 0.3, "fps": 10}
    study_sequence("p", {"p": raw}, tmp_path, spec, "conf/study/x.yaml")
    metadata = tmp_path / "p" / "metadata.json"
    written = json.loads(metadata.read_text())
    # as the study wrote it before: its own key, its entry, no clip_stamp
    entry = {**CLIP_FIELDS, **raw}
    del written["clip_stamp"]
    metadata.write_text(json.dumps({**written, "study_clip": _old_study_stamp(entry)}))
    made = metadata.stat().st_mtime_ns
    _, seq, identity = study_sequence("p", {"p": raw}, tmp_path, spec, "conf/study/x.yaml")
    assert seq.num_frames == 3 and identity == {"clip": entry}
    assert metadata.stat().st_mtime_ns == made
    # a folder with no stamp at all (a user's, or torchhmc-track's before stamps) is refused
    metadata.write_text(json.dumps({k: v for k, v in written.items() if k != "study_clip"}))
    with pytest.raises(InputError, match="holds no clip stamp"):
        study_sequence("p", {"p": raw}, tmp_path, spec, "conf/study/x.yaml")
    metadata.write_text("{not json")
    with pytest.raises(InputError, match="unreadable"):
        study_sequence("p", {"p": raw}, tmp_path, spec, "conf/study/x.yaml")


def test_processes_asking_at_once_render_once(
    tmp_path: Path, spec: BodySpec, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls: list[int] = []
    real = clips.synthesize

    def counted(*args: Any, **kwargs: Any) -> Any:
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(clips, "synthesize", counted)
    errors: list[BaseException] = []

    def ask() -> None:
        try:
            assert render_clip(TINY, tmp_path / "p", spec).num_frames == 3
        except BaseException as exc:  # reported by the main thread
            errors.append(exc)

    # flock's lock belongs to the open file, so two threads exclude each other as
    # two processes would
    threads = [threading.Thread(target=ask) for _ in range(2)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert not errors and len(calls) == 1


def test_track_renders_its_built_in_sequences_through_it(
    tmp_path: Path, spec: BodySpec, monkeypatch: pytest.MonkeyPatch
) -> None:
    from torchhmc.apps.track import resolve_data

    monkeypatch.chdir(tmp_path)
    asked: list[tuple[ClipRequest, Path]] = []
    monkeypatch.setattr(clips, "render_clip", lambda r, f, s, **_: asked.append((r, Path(f))))
    resolve_data("default", spec)
    request, folder = asked[0]
    assert folder == Path("outputs/sequences/default")  # make demo's sequence
    assert (request.motion, request.seconds, request.fps, request.seed) == ("walking", 10, 25, 0)
    assert (request.preset, request.rig, request.centre) == ("clean", "trinocular", True)
    monkeypatch.undo()
    # a folder there rendered from another request is refused, not tracked
    monkeypatch.chdir(tmp_path)
    render_clip(TINY, tmp_path / "outputs" / "sequences" / "pointing", spec)
    with pytest.raises(InputError, match="rendered from another entry"):
        resolve_data("pointing", spec)
