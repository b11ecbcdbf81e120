"""The synthetic person: seeded, coloured for the skin cue, wrapped around the joints."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from render_poses import joints_of, pose_of

from torchhmc.body.model import BodyModel
from torchhmc.render.person import (
    JOINTS,
    body_frames,
    make_person,
    never_skin_like,
    place_parts,
    skin_like,
)
from torchhmc.render.presets import RenderKnobs, load_preset


def test_joint_order_is_the_documented_one() -> None:
    assert JOINTS[:4] == ("pelvis", "thorax", "head_top", "head")
    assert len(JOINTS) == 18 and JOINTS[-1] == "r_ankle"


def test_same_seed_same_person_other_seed_other_person(quiet: RenderKnobs) -> None:
    assert make_person(4, quiet) == make_person(4, quiet)
    a, b = make_person(4, quiet), make_person(5, quiet)
    assert a != b
    assert a.shirt_colour != b.shirt_colour or a.parts[0].radii != b.parts[0].radii


@pytest.mark.parametrize("preset", ["clean", "hard"])
def test_skin_is_skin_like_and_clothes_never_are(preset: str) -> None:
    knobs = load_preset(preset)
    for seed in range(40):
        person = make_person(seed, knobs)
        assert skin_like(np.array(person.skin_colour))
        for part in person.parts:
            if part.skin:
                assert part.colour == person.skin_colour
            else:
                assert never_skin_like(part.colour), (seed, part.name, part.colour)
        # Shading to the ambient share and the drift's darkest gain keep skin skin-like.
        dark = np.array(person.skin_colour) * knobs.ambient * (1 - knobs.drift_amplitude)
        assert skin_like(dark)


def test_only_face_and_hands_are_skin(quiet: RenderKnobs) -> None:
    person = make_person(0, quiet)
    assert {p.name for p in person.parts if p.skin} == {"head", "l_hand", "r_hand"}
    assert "hair" in person.part_names and "l_shoe" in person.part_names


def test_hair_knob_removes_the_hair(quiet: RenderKnobs) -> None:
    bald = make_person(0, dataclasses.replace(quiet, hair=False))
    assert "hair" not in bald.part_names and bald.hair_colour is None


def test_body_frame_of_the_neutral_pose(model: BodyModel) -> None:
    body, ground = body_frames(joints_of(model, model.neutral))
    np.testing.assert_allclose(body, np.eye(3), atol=1e-6)  # right +x, forward +y, up +z
    np.testing.assert_allclose(ground, np.eye(3), atol=1e-6)


@pytest.mark.parametrize("preset", ["clean", "hard"])
def test_every_joint_lies_inside_some_part(model: BodyModel, preset: str) -> None:
    poses = [
        pose_of(model),
        pose_of(model, l_shoulder_abd=90, r_shoulder_flex=90, r_elbow_flex=90, l_knee_flex=60),
        pose_of(model, root_rz=130, root_rx=30, l_hip_flex=70, l_knee_flex=90, neck_flex=30),
    ]
    for seed in range(5):
        person = make_person(seed, load_preset(preset))
        for pose in poses:
            joints = joints_of(model, pose)
            centres, axes, semi = place_parts(person, joints)
            # Joint in each ellipsoid's unit-sphere frame; inside when the norm is < 1.
            local = np.einsum("nij,pni->pnj", axes, joints[:, None, :] - centres[None]) / semi
            inside = (np.linalg.norm(local, axis=-1) < 1.0).any(axis=1)
            assert inside.all(), [JOINTS[i] for i in np.flatnonzero(~inside)]


def test_axes_are_orthonormal_and_sizes_plausible(model: BodyModel, quiet: RenderKnobs) -> None:
    person = make_person(1, quiet)
    _, axes, semi = place_parts(person, joints_of(model, model.neutral))
    eye = np.broadcast_to(np.eye(3), axes.shape)
    np.testing.assert_allclose(axes.transpose(0, 2, 1) @ axes, eye, atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(axes), 1.0, atol=1e-9)
    assert (semi > 0.015).all() and (semi < 0.35).all()
    # Elliptical cross-sections: at least the limbs have two different radii.
    limbs = [i for i, n in enumerate(person.part_names) if n.endswith(("thigh", "upper_arm"))]
    assert all(abs(semi[i, 1] - semi[i, 2]) > 1e-3 for i in limbs)
