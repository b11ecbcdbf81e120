"""Shared fixtures: the shipped model and rig, the shared data folder (skipped when
absent), and the device and dtype a test runs on.

``device`` and ``dtype`` follow kornia's conftest: a test that takes them runs once
per device of ``--device`` (cpu by default; cuda, a comma list, or all) and dtype of
``--dtype`` (float32 by default; float64, a comma list, or all). Tests on a CUDA
device carry the ``cuda`` marker, so the GPU machine runs just those with
``pytest --device cuda --dtype float32,float64 -m cuda``. The tensor code is the only
code of the kinematics, the projection and the cone geometry, so a test of them on CPU
runs what a GPU runs; the likelihood names its kernel backend (``CueSettings.backend``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest
import torch
from scenes import rendered_scene

from torchhmc.body.model import BodyModel
from torchhmc.camera.calibration import load_rig
from torchhmc.camera.rig import Rig
from torchhmc.cues.likelihood import CueSettings, Likelihood, PreparedObservation

SHARED_DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
BODYTRACK = SHARED_DATA / "multiview" / "parsec-bodytrack-sequenceB_1"

DEVICES = ("cpu", "cuda")
DTYPES = {"float32": torch.float32, "float64": torch.float64}


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--device",
        default="cpu",
        help="devices for tests taking `device`: cpu, cuda, a comma list, or all (default cpu)",
    )
    parser.addoption(
        "--dtype",
        default="float32",
        help="dtypes for tests taking `dtype`: float32, float64, a comma list, or all "
        "(default float32)",
    )


def _chosen(config: pytest.Config, option: str, known: tuple[str, ...]) -> list[str]:
    """The values of ``--device``/``--dtype``; ``all`` is every known one (every
    device that is there); one that is not known or not there is a usage error."""
    raw = str(config.getoption(option))
    if raw == "all":
        return [v for v in known if v != "cuda" or torch.cuda.is_available()]
    names = [v.strip() for v in raw.split(",") if v.strip()]
    for name in names:
        if name not in known:
            raise pytest.UsageError(f"{option} {raw}: {name!r} is not one of {list(known)}")
        if name == "cuda" and not torch.cuda.is_available():
            raise pytest.UsageError(f"{option} {raw}: no CUDA device is visible to torch")
    return names


def _set_by_the_test(metafunc: pytest.Metafunc, name: str) -> bool:
    """Whether the test's own ``parametrize`` gives ``name`` (it then keeps its values)."""
    for mark in metafunc.definition.iter_markers("parametrize"):
        names = mark.args[0]
        if name in ([n.strip() for n in names.split(",")] if isinstance(names, str) else names):
            return True
    return False


CHOSEN = pytest.StashKey[dict[str, list[str]]]()


def pytest_configure(config: pytest.Config) -> None:
    # checked once, before collection: a bad value is one usage error, not one per file
    config.stash[CHOSEN] = {
        "device": _chosen(config, "--device", DEVICES),
        "dtype": _chosen(config, "--dtype", tuple(DTYPES)),
    }


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    chosen = metafunc.config.stash[CHOSEN]
    if "device" in metafunc.fixturenames and not _set_by_the_test(metafunc, "device"):
        names = chosen["device"]
        metafunc.parametrize(
            "device",
            [
                pytest.param(torch.device(n), id=n, marks=[pytest.mark.cuda] if n == "cuda" else [])
                for n in names
            ],
        )
    if "dtype" in metafunc.fixturenames and not _set_by_the_test(metafunc, "dtype"):
        metafunc.parametrize("dtype", [pytest.param(DTYPES[n], id=n) for n in chosen["dtype"]])


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if torch.cuda.is_available():
        return
    skip = pytest.mark.skip(reason="needs a CUDA device (the `cuda` marker)")
    for item in items:
        if item.get_closest_marker("cuda") is not None:
            item.add_marker(skip)


@pytest.fixture(scope="session")
def model() -> BodyModel:
    return BodyModel.load("cones22")


@pytest.fixture(scope="session")
def rig() -> Rig:
    return load_rig("trinocular")


@pytest.fixture(scope="session")
def bodytrack() -> Path:
    if not BODYTRACK.is_dir():
        pytest.skip(f"shared data folder absent: {BODYTRACK} (only in the project's workplace)")
    return BODYTRACK


# A short rendered "pointing" sequence, its observations and the model fitted to its
# ground truth (the cues' and the search diagnostic's tests).
FRAME = 3


@dataclass
class Scene:
    model: BodyModel  # the subject's body fitted to the ground truth
    likelihood: Likelihood
    obs: PreparedObservation  # frame FRAME
    pose: torch.Tensor  # (D,) the fitted pose at frame FRAME
    observations: list  # Observation per frame
    frame: int = FRAME  # the frame of obs and pose


@pytest.fixture(scope="session")
def scene(tmp_path_factory: pytest.TempPathFactory) -> Scene:
    rendered = rendered_scene(
        tmp_path_factory.mktemp("cues"), "pointing", 1.0, 0.24, seed=1, observe={"num_samples": 400}
    )
    likelihood = Likelihood(rendered.model, rendered.rig, CueSettings())
    obs = likelihood.prepare(rendered.observations[FRAME])
    return Scene(rendered.model, likelihood, obs, rendered.poses[FRAME], rendered.observations)
