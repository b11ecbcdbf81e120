"""``torchhmc-draw``: the body model in a pose, seen by every camera of a rig, as one PNG."""

from __future__ import annotations

from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from torchhmc.apps.common import (
    apply_threads,
    flag,
    group_node,
    group_source,
    hydra_entry,
    integer,
    plain,
    save_config,
    staged_output,
    user_errors_exit,
)
from torchhmc.body.geometry import project_cones, stratified_pattern
from torchhmc.body.model import BodyModel
from torchhmc.body.spec import BodySpec, parse_body_spec
from torchhmc.camera.calibration import rig_from_config
from torchhmc.camera.rig import Rig
from torchhmc.config_files import pose_values
from torchhmc.cues.likelihood import CueSettings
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
    """Render ``pose`` (degrees and metres by DOF name) to ``out``/model.png; returns the path.
    The pattern is placed as the default likelihood places it (``CueSettings.placement``)."""
    model = BodyModel.from_spec(spec)
    values = torch.tensor(spec.pose_from_dict(pose, source=SOURCE), dtype=torch.float32)
    pattern = stratified_pattern(n_along, n_across)
    cones = project_cones(
        model, model.forward(values), rig, pattern, placement=CueSettings().placement
    )
    joint_pixels, joint_depth = rig.project(model.joints(values))
    views = [
        draw_cones(view, cones, c, joint_pixels[c][joint_depth[c] > 0].numpy(), show_samples)
        for c, view in enumerate(blank_views(rig.image_sizes))
    ]
    return write_png(out / "model.png", tile_views(views, rig.names))


SOURCE = "draw"


@hydra_entry
@hydra.main(config_path=CONFIG_PACKAGE, config_name="draw", version_base="1.3")
@user_errors_exit
def main(cfg: DictConfig) -> None:
    apply_threads(cfg, "draw")
    choices = HydraConfig.get().runtime.choices
    along = integer(cfg, "pattern.along", SOURCE, minimum=1)
    across = integer(cfg, "pattern.across", SOURCE, minimum=1)
    show_samples = flag(cfg, "show_samples", SOURCE)
    spec = parse_body_spec(group_node(cfg, "body"), group_source("body", choices))
    rig = rig_from_config(group_node(cfg, "rig"), group_source("rig", choices))
    pose = pose_values(
        plain(cfg.pose, "pose") if cfg.get("pose") is not None else {}, SOURCE, "pose"
    )
    spec.pose_from_dict(pose, source=SOURCE)  # an unknown DOF: refused before out= is made
    with staged_output(cfg, SOURCE, "draw") as staged:
        save_config(cfg, staged.path)
        draw_pose(spec, rig, pose, staged.path, along, across, show_samples)
        out = staged.commit()
    print(f"wrote {out / 'model.png'}")


if __name__ == "__main__":
    main()
