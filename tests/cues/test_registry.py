"""The cue registry: the generic likelihood gives main's numbers bit for bit, cue
settings are checked where they enter, and a cue of a test's own (one class, one
conf entry) runs on every backend with no change to either.

tests/cues/data/likelihood_main.pt was written by the likelihood as it was before
the registry (one branch per cue in likelihood.py), on the session scene of
tests/conftest.py (frame 3 of the rendered pointing clip): 48 poses around the
truth (``poses``) and their log-likelihoods under ``{case}/{backend}/{partition}``
for conf/cues/all_edges.yaml (the default), all.yaml, all.yaml with the dual cue
by samples and hidden skin points skipped, and all_edges.yaml placed in the world
without hidden part removal. The rendering is deterministic, so the poses'
scores must come out the same to the last bit, or within a few float32 steps: on the
machine of 2026-12-24 one or two of the 48 poses (partition 1, a different one from run
to run, in either backend) came out one step (4e-6 nats of 87) off the stored score,
where a vectorised sum's order follows the arrays' alignment; any change of a formula
moves them by far more.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import ClassVar

import pytest
import torch
import yaml

from torchhmc.cues.backends import BACKENDS
from torchhmc.cues.likelihood import CueSettings, Likelihood, check_layers, cue_settings
from torchhmc.cues.registry import Block, Cue, Reads, cue_types, registered
from torchhmc.cues.silhouette import silhouette_cost_from_counts
from torchhmc.errors import InputError
from torchhmc.observe.observation import makeable_layers
from torchhmc.resources import config_file

EXPECTED = Path(__file__).parent / "data" / "likelihood_main.pt"
CASES = {
    "all_edges": ("all_edges", {}),
    "all": ("all", {}),
    "all_samples_skip": ("all", {"dual_method": "samples", "skin_hidden": "skip"}),
    "all_edges_world": ("all_edges", {"placement": "world", "hidden_parts": False}),
}


def _group(name: str) -> dict:
    return yaml.safe_load(Path(config_file("cues", name)).read_text())


@pytest.mark.parametrize("backend", ["numba", "torch"])
@pytest.mark.parametrize("case", list(CASES))
def test_the_likelihood_is_mains_to_the_bit(scene, case: str, backend: str) -> None:
    expected = torch.load(EXPECTED)
    group, extra = CASES[case]
    settings = cue_settings({**_group(group), **extra, "backend": backend})
    likelihood = Likelihood(scene.model, scene.likelihood.rig, settings)
    obs = likelihood.prepare(scene.observations[scene.frame])
    for partition in (0, 1, None):
        want = expected[f"{case}/{backend}/{partition}"]
        got = likelihood(expected["poses"], obs, partition=partition)
        assert want.unique().numel() > 40  # the poses score differently: a real check
        # within a few float32 steps (rtol 2.5e-7: 2-3 steps of a score of 30-100 nats)
        torch.testing.assert_close(
            got, want, rtol=2.5e-7, atol=0.0, msg=str((case, backend, partition))
        )


def test_the_shipped_cues_are_registered_in_order() -> None:
    assert list(cue_types())[:4] == ["silhouette", "dual", "skin", "edge"]
    defaults = CueSettings()
    assert [c.weight for c in defaults.cues[:4]] == [1.0, 1.0, 0.5, 0.0]
    assert defaults.layers == {"silhouette", "skin_blobs"}  # edge off: no edge maps
    assert cue_settings(_group("all_edges")).layers == {"silhouette", "skin_blobs", "edges"}
    by_samples = cue_settings({"dual_method": "samples", "silhouette": 0})
    assert by_samples.layers == {"foreground_samples", "skin_blobs"}
    assert cue_settings({"dual": {"weight": 2.0, "method": "samples"}})["dual"].weight == 2.0


@pytest.mark.parametrize(
    ("raw", "message"),
    [
        ({"toy": 1.0}, r"cues\.toy: unknown key \(no such setting or registered cue\)"),
        ({"dual_method": "pixels"}, r"cues\.dual_method: got 'pixels', expected one of"),
        ({"dual": {"method": "pixels"}}, r"cues\.dual\.method: got 'pixels', expected one of"),
        ({"dual": {"mode": "area"}}, r"cues\.dual\.mode: unknown knob, expected one of"),
        ({"skin_max_distance_px": 0}, r"cues\.skin_max_distance_px: got 0, expected a num"),
        ({"skin": {"hidden": "drop"}}, r"cues\.skin\.hidden: got 'drop'"),
        ({"edge": -1}, r"cues\.edge: got -1, expected a number >= 0"),
        ({"edge": True}, r"cues\.edge: got True, expected a number >= 0"),
        ({"edge_points": 0}, r"cues\.edge_points: got 0, expected an integer >= 1"),
        ({"backend": "gpu"}, r"cues\.backend: got 'gpu', expected one of"),
        ({"sharpness": 0}, r"cues\.sharpness: got 0, expected a number > 0"),
        ({"hidden_parts": 1}, r"cues\.hidden_parts: got 1, expected true or false"),
        (
            {"silhouette": 0, "dual": 0, "skin": 0},
            r"cues: the weights silhouette, dual, skin and edge are all 0",
        ),
    ],
)
def test_bad_cue_settings_are_one_line_errors(raw: dict, message: str) -> None:
    with pytest.raises(InputError, match=message) as caught:
        cue_settings(raw, "conf/cues/mine.yaml")
    assert "\n" not in str(caught.value)


def test_a_cue_needing_a_missing_layer_says_which(scene) -> None:
    """The edge cue on an observation made without edge maps names the cue and the knob
    that makes them."""
    settings = cue_settings({"edge": 1.0})
    likelihood = Likelihood(scene.model, scene.likelihood.rig, settings)
    obs = likelihood.prepare(dataclasses.replace(scene.observations[scene.frame], edges=None))
    assert "edges" not in obs.provides
    with pytest.raises(InputError, match=r"cues\.edge: needs the observation layer 'edges'.*"):
        likelihood(scene.pose, obs)


@dataclasses.dataclass(frozen=True)
class EdgeInteriorCue(Cue):
    """A toy image cue of this test only: the share of the cones' visible interior
    sample points that fall where the edge map is zero (the kernel's interior reads
    under the "edges" layer instead of the silhouette)."""

    name: ClassVar[str] = "edge_interior"
    weight: float = 0.0

    def layers(self) -> frozenset[str]:
        return frozenset({"edges"})

    def reads(self) -> Reads:
        return Reads(interior="edges")

    def cost(self, block: Block) -> torch.Tensor:
        counts = block.interior("edges")  # the silhouette cue's formula, on another layer
        return silhouette_cost_from_counts(
            counts.seen, counts.hits, block.obs.present, block.poses.dtype
        )


@pytest.mark.parametrize("backend", ["numba", "torch"])
def test_a_new_image_cue_is_one_class_and_one_entry(scene, backend: str) -> None:
    """Registered here only: it is configured by its name, asks for the edge layer,
    reads it through the kernel in a call of its own (the silhouette cue's interior
    points still read the silhouette) and adds its weighted cost to the sum; both
    backends agree on it, and on the other cues' costs beside it."""
    if BACKENDS[backend].serves(torch.device("cpu"), torch.float32, False) is not None:
        pytest.skip(f"{backend} does not serve CPU float32 here")
    rig = scene.likelihood.rig
    obs_raw = scene.observations[scene.frame]
    gen = torch.Generator().manual_seed(5)
    poses = scene.pose + 0.1 * torch.randn(40, scene.pose.shape[0], generator=gen)
    with registered(EdgeInteriorCue):
        raw = {**_group("all_edges"), "backend": backend}
        settings = cue_settings({**raw, "edge_interior": 3.0})
        assert settings["edge_interior"].weight == 3.0
        assert "edges" in settings.layers
        likelihood = Likelihood(scene.model, rig, settings)
        obs = likelihood.prepare(obs_raw)
        costs = likelihood.costs(poses, obs)
        toy = costs["edge_interior"]
        assert ((toy > 0) & (toy < 1)).all() and toy.unique().numel() > 10
        plain = Likelihood(scene.model, rig, cue_settings(raw))
        base = plain.costs(poses, obs)
        for name in ("silhouette", "dual", "skin", "edge"):  # untouched by the new cue
            assert torch.equal(costs[name], base[name]), name
        # the silhouette cue reads the mask, the toy one the edge map: not the same cost
        assert not torch.allclose(toy, costs["silhouette"])
        torch.testing.assert_close(
            likelihood(poses, obs), plain(poses, obs) - 30.0 * 3.0 * toy, rtol=1e-5, atol=1e-4
        )
        reference = Likelihood(
            scene.model, rig, dataclasses.replace(settings, backend="torch")
        ).costs(poses, obs)["edge_interior"]
        torch.testing.assert_close(toy, reference, atol=0.01, rtol=0)
    with pytest.raises(InputError, match=r"cues\.edge_interior: unknown key"):
        cue_settings({"edge_interior": 1.0})  # gone with its registration


@dataclasses.dataclass(frozen=True)
class DepthCue(EdgeInteriorCue):
    """A cue of this test only that needs a layer no observer makes."""

    name: ClassVar[str] = "depthy"

    def layers(self) -> frozenset[str]:
        return frozenset({"depth"})


def test_a_layer_no_observer_makes_is_refused_naming_the_cue() -> None:
    """What build_tracker checks before it builds the observer: every active cue's
    layers among those the observer can make (edges only with observe.edges: true)."""
    with registered(DepthCue):
        settings = cue_settings({"depthy": 1.0}, "mine.yaml")
        with pytest.raises(InputError, match=r"mine.yaml: cues\.depthy: needs the observation "):
            check_layers(settings, makeable_layers(True), "the observer", "mine.yaml")
        off = cue_settings({"depthy": 0.0}, "mine.yaml")  # a cue that is off needs nothing
        check_layers(off, makeable_layers(False), "the observer", "mine.yaml")
    with pytest.raises(InputError, match=r"no observer makes it, expected one of \['silhouette'"):
        check_layers(
            dataclasses.replace(settings, cues=(DepthCue(1.0),)), frozenset(), "it", "mine.yaml"
        )
    with pytest.raises(InputError, match=r"cues\.edge: .*'edges'.*expected observe\.edges: true"):
        check_layers(cue_settings({"edge": 1.0}), makeable_layers(False), "the observer")
