"""The README's Python blocks run as written (issue 21, item 6).

Each block is run in a fresh namespace from a folder laid out as after
``make demo``: ``outputs/sequences/default`` is a short rendered walk here (the
demo's own is 250 frames; the block tracks its first 50, a rendered clip has
fewer, which ``stop=`` allows).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import torch
from scenes import rendered_scene

README = Path(__file__).resolve().parents[1] / "README.md"


def _blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_the_readme_has_its_python_blocks() -> None:
    assert len(_blocks()) == 2


@pytest.fixture(scope="module")
def demo_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder laid out as after ``make demo`` (one short rendered walk for both blocks)."""
    root = tmp_path_factory.mktemp("readme")
    scene = rendered_scene(root / "render", "walking", 2.0, 0.2)
    default = root / "outputs" / "sequences" / "default"
    default.parent.mkdir(parents=True)
    default.symlink_to(scene.path, target_is_directory=True)
    return root


@pytest.mark.parametrize("number", [0, 1])
def test_a_readme_block_runs_as_written(
    number: int, demo_folder: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(demo_folder)
    namespace: dict = {}
    exec(compile(_blocks()[number], f"README block {number + 1}", "exec"), namespace)
    if number == 0:
        assert namespace["pixels"].shape == (30, 1000, 3, 15, 2)
    else:
        result = namespace["result"]
        frames = result.joints.shape[1]
        assert result.joints.shape == (2, frames, 15, 3) and frames >= 4
        assert torch.isfinite(torch.as_tensor(result.mean_joint_error_mm))
