"""``torchhmc-draw``: the body model in a pose, seen by every camera of a rig, as one PNG."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from torchhmc.apps.common import group_source, plain, user_errors_exit
from torchhmc.body.geometry import project_cones, stratified_pattern
from torchhmc.body.model import BodyModel
from torchhmc.body.spec import BodySpec, parse_body_spec
from torchhmc.camera.calibration import rig_from_config
from torchhmc.camera.rig import Rig
from torchhmc.resources import CONFIG_PACKAGE
from torchhmc.viz.draw import blank_views, draw_cones, tile_views, write_png


def draw_pose(
    spec: BodySpec,
    rig: Rig,
    pose: dict[str, float],
    out: Path,
    n_along: int,
    n_across: int,
    show_samples: bool,
) -> Path:
    """Render ``pose`` (degrees and metres by DOF name) to ``out``/model.png; returns the path."""
    model = BodyModel.from_spec(spec)
    values = torch.tensor(spec.pose_from_dict(pose), dtype=torch.float32)
    cones = project_cones(model, model.forward(values), rig, stratified_pattern(n_along, n_across))
    joint_pixels, joint_depth = rig.project(model.joints(values))
    views = [
        draw_cones(view, cones, c, joint_pixels[c][joint_depth[c] > 0].numpy(), show_samples)
        for c, view in enumerate(blank_views(rig.image_sizes))
    ]
    return write_png(out / "model.png", tile_views(views, rig.names))


@hydra.main(config_path=CONFIG_PACKAGE, config_name="draw", version_base="1.3")
@user_errors_exit
def main(cfg: DictConfig) -> None:
    choices = HydraConfig.get().runtime.choices
    spec = parse_body_spec(plain(cfg.body, "body"), group_source("body", choices))
    rig = rig_from_config(plain(cfg.rig, "rig"), group_source("rig", choices))
    pose: dict[str, Any] = plain(cfg.pose, "pose")
    out = Path(str(cfg.out))
    path = draw_pose(
        spec,
        rig,
        pose,
        out,
        int(cfg.pattern.along),
        int(cfg.pattern.across),
        bool(cfg.show_samples),
    )
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
