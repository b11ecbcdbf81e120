"""Property-based fuzzing of the file readers: any bytes give a parsed result or an InputError.

Each reader (BVH, ASF and AMC, TOML and EasyMocap-free calibrations, rig
YAML, Bouguet .cal, Qualisys .qca.txt) is fed valid files with random edits (characters
deleted, inserted or replaced, lines dropped or repeated, numbers turned into
words, huge or non-finite) and plain random bytes. The property: the reader
returns, or raises :class:`torchhmc.errors.InputError` (the one-line user
error); any other exception is a bug that would end in a traceback. A few
dozen examples per reader in the fast suite, hundreds under ``-m slow``.
"""

from __future__ import annotations

import contextlib
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from tiny_mocap import AMC, ASF

from torchhmc.camera.calibration import read_bouguet, read_qualisys, read_rig_yaml, read_toml
from torchhmc.camera.rig import Rig
from torchhmc.errors import InputError
from torchhmc.motion.asf_amc import read_amc, read_asf
from torchhmc.motion.bvh import read_bvh
from torchhmc.motion.types import Motion

BVH = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Chest
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.0333333
0 90 0 0 0 0 0 0 0
1 91 0 10 0 0 5 0 0
2 92 0 20 0 0 10 0 0
"""


TOML = """[cam_0]
name = "left"
size = [640, 480]
matrix = [[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]]
distortions = [0.01, 0.0, 0.0, 0.0]
rotation = [0.1, 0.2, 0.0]
translation = [0.0, 0.0, 3.0]

[cam_1]
name = "right"
size = [640, 480]
matrix = [[510.0, 0.0, 320.0], [0.0, 510.0, 240.0], [0.0, 0.0, 1.0]]
distortions = [0.0, 0.0, 0.0, 0.0, 0.0]
rotation = [0.0, -0.2, 0.0]
translation = [0.5, 0.0, 3.0]

[metadata]
adjusted = false
"""

RIG = """image_size: [640, 480]
cameras:
  - {name: a, position: [3.0, 0.0, 1.5], look_at: [0.0, 0.0, 1.0], focal_px: 600}
  - name: b
    position: [0.0, 3.0, 1.5]
    look_at: [0.0, 0.0, 1.0]
    focal_px: [600, 610]
    principal_point: [320, 240]
    distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
"""

CAL = (
    " ".join(
        str(v)
        for v in [500, 500, 320, 240, 0, 0.01, 0, 0, 0, 0, *np.eye(3).ravel(), 0, 0, 3000, 0, 0, 0]
    )
    + "\n"
)

QCA = """<?xml version='1.0' encoding='ASCII'?>
<calibration type="regular">
  <cameras>
    <camera active="1" serial="c1" viewrotation="0">
      <fov_video bottom="479" left="0" right="639" top="0"/>
      <transform r11="1" r12="0" r13="0" r21="0" r22="-1" r23="0"
        r31="0" r32="0" r33="-1" x="0" y="0" z="3000"/>
      <intrinsic centerPointU="20480" centerPointV="15360" focalLengthU="32000"
        focalLengthV="32000" skew="0" radialDistortion1="-0.05" radialDistortion2="0.1"
        radialDistortion3="0" tangentalDistortion1="0.001" tangentalDistortion2="0"/>
    </camera>
  </cameras>
</calibration>
"""

WORDS = ["nan", "inf", "-inf", "1e308", "-1e400", "abc", "{", "}", "[", "]", "=", ":", "#", "-"]


@st.composite
def edited(draw: st.DrawFn, text: str) -> bytes:
    """``text`` with a few random edits, or (sometimes) random bytes."""
    if draw(st.integers(0, 9)) == 0:
        return draw(st.binary(max_size=400))
    data = text
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["delete", "insert", "word", "line", "repeat", "number"]))
        at = draw(st.integers(0, max(len(data) - 1, 0)))
        if kind == "delete":
            data = data[:at] + data[at + draw(st.integers(1, 40)) :]
        elif kind == "insert":
            data = data[:at] + draw(st.text(max_size=8)) + data[at:]
        elif kind == "word":
            data = data[:at] + " " + draw(st.sampled_from(WORDS)) + " " + data[at:]
        else:
            lines = data.splitlines(keepends=True)
            if not lines:
                continue
            i = draw(st.integers(0, len(lines) - 1))
            if kind == "line":
                del lines[i]
            elif kind == "repeat":
                lines.insert(i, lines[i])
            else:  # a number on the line becomes something else
                words = lines[i].split(" ")
                j = draw(st.integers(0, len(words) - 1))
                words[j] = draw(st.sampled_from(WORDS))
                lines[i] = " ".join(words)
            data = "".join(lines)
    return data.encode("utf-8", errors="surrogatepass")


FOLDER = Path(tempfile.mkdtemp(prefix="torchhmc-fuzz-"))


def _holds(name: str, content: bytes, read: Callable[[Path], Any]) -> None:
    """``read`` of a file holding ``content`` returns or raises InputError; what it
    returns holds finite numbers only (a NaN would be a silently wrong result)."""
    path = FOLDER / name
    path.write_bytes(content)
    with contextlib.suppress(InputError):
        result = read(path)
        if isinstance(result, Motion):
            assert np.isfinite(result.positions).all()
        elif isinstance(result, Rig):
            for key in ("K", "dist", "R", "t"):
                assert torch.isfinite(getattr(result, key)).all(), key


def _read_amc(path: Path) -> Any:
    skeleton = FOLDER / "valid.asf"
    if not skeleton.exists():
        skeleton.write_text(ASF)
    return read_amc(path, skeleton)


READERS: dict[str, tuple[str, str, Callable[[Path], Any]]] = {
    "bvh": ("f.bvh", BVH, read_bvh),
    "asf": ("f.asf", ASF, read_asf),
    "amc": ("f.amc", AMC, _read_amc),
    "toml": ("f.toml", TOML, read_toml),
    "rig_yaml": ("f.yaml", RIG, read_rig_yaml),
    "cal": ("f.cal", CAL, read_bouguet),
    "qca": ("f.qca.txt", QCA, read_qualisys),
}


@pytest.mark.parametrize("reader", list(READERS))
def test_the_valid_files_read(reader: str) -> None:
    """The seeds of the fuzzing are good files (else every example is only an error)."""
    name, text, read = READERS[reader]
    path = FOLDER / f"valid_{name}"
    path.write_text(text)
    assert read(path) is not None


def _fuzz(reader: str, examples: int) -> None:
    name, text, read = READERS[reader]

    @settings(
        max_examples=examples,
        deadline=None,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )
    @given(edited(text))
    @example(b"\xff\xfe\x00\x81 binary")  # not text at all
    @example(text.replace("0", "abc", 3).encode())  # words where numbers belong
    @example(text[: len(text) // 2].encode())  # cut short
    def check(content: bytes) -> None:
        _holds(name, content, read)

    check()


@pytest.mark.parametrize("reader", list(READERS))
def test_any_input_parses_or_is_an_input_error(reader: str) -> None:
    _fuzz(reader, 25)


@pytest.mark.slow
@pytest.mark.parametrize("reader", list(READERS))
def test_any_input_parses_or_is_an_input_error_at_length(reader: str) -> None:
    _fuzz(reader, 600)


def test_a_qualisys_file_declaring_an_unknown_encoding_is_one_input_error(tmp_path: Path) -> None:
    """What the fuzzer found: an XML declaration naming an encoding Python lacks (LookupError
    deep in the parser) is refused in one line naming the file, never a traceback."""
    path = tmp_path / "Calib.qca.txt"
    path.write_bytes(b"<?xml version='1.0' encoding='SCII'?>\n<calibration/>")
    with pytest.raises(InputError, match=r"Calib\.qca\.txt.*not valid XML \(unknown encoding"):
        read_qualisys(path)
