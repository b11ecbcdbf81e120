"""The study's clips: rendered once, checked against their entry, bad entries named."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from torchhmc.body.model import BodyModel
from torchhmc.errors import InputError
from torchhmc.evaluate.sequences import clip_entry, study_sequence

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
