"""The silhouette cue at the image's border: a sample point beyond the image is outside
the silhouette (the paper's form) or, with ``silhouette_beyond_image: unseen``, left out."""

from __future__ import annotations

import dataclasses

from torchhmc.cues.likelihood import CueSettings, Likelihood, cue_settings
from torchhmc.cues.masks import MaskLookup


def _cropped(obs, keep: float):
    """The observation with every layer's image cut to its top ``keep`` share of rows:
    the body's lower part now lies beyond the image (the rig is unchanged)."""

    def cut(layer: MaskLookup) -> MaskLookup:
        full = layer.flat.reshape(-1, layer.height + 2, layer.width + 2)[:, 1:-1, 1:-1]
        return MaskLookup.from_masks(full[:, : int(keep * layer.height)])

    return dataclasses.replace(obs, layers={k: cut(v) for k, v in obs.layers.items()})


def test_points_beyond_the_image_count_as_outside_or_are_left_out(scene) -> None:
    """The truth's pose, scored on the full images and on images cut to their top 55 %
    (legs and hips beyond the border): the paper's form pays for every point cut away
    (its cost rises by more than 0.1), the unseen form pays nothing for them (not above
    its full-image cost: the points left are the upper body's, on the silhouette as
    before); on the full images the two forms agree where no point falls beyond."""
    settings = CueSettings().with_cue("dual", weight=0.0).with_cue("skin", weight=0.0)
    outside = Likelihood(scene.likelihood.model, scene.likelihood.rig, settings)
    unseen = Likelihood(
        scene.likelihood.model,
        scene.likelihood.rig,
        settings.with_cue("silhouette", beyond_image="unseen"),
    )
    pose = scene.pose[None]
    full, cut = scene.obs, _cropped(scene.obs, 0.55)
    cost = {
        (form, name): float(lik.costs(pose, obs)["silhouette"][0])
        for form, lik in (("outside", outside), ("unseen", unseen))
        for name, obs in (("full", full), ("cut", cut))
    }
    assert abs(cost["outside", "full"] - cost["unseen", "full"]) < 1e-9
    assert cost["outside", "cut"] > cost["outside", "full"] + 0.1
    assert cost["unseen", "cut"] <= cost["unseen", "full"] + 1e-6
    assert cost["outside", "cut"] > cost["unseen", "cut"] + 0.1


def test_the_knob_is_read_from_conf_and_checked() -> None:
    """conf/cues's flat key sets the cue's knob; a bad value is one line naming it."""
    import pytest

    from torchhmc.errors import InputError

    base = {"silhouette": 1.0, "dual": 1.0, "skin": 0.5}
    got = cue_settings({**base, "silhouette_beyond_image": "unseen"})
    assert got["silhouette"].beyond_image == "unseen"
    assert cue_settings(base)["silhouette"].beyond_image == "outside"
    with pytest.raises(InputError, match=r"silhouette_beyond_image: got 'clip'"):
        cue_settings({**base, "silhouette_beyond_image": "clip"})
