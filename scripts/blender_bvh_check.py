"""Import a run's export/motion.bvh into Blender and compare its bones with the joints.

    blender -b --python scripts/blender_bvh_check.py -- RUN_DIR

Blender's own BVH importer (File > Import > Motion Capture, as docs/exports.md
says: Scale 0.01, Forward -Z, Up Y) builds the armature; every frame, each
joint's bone head (or, for an End Site, its bone's tail) in Blender's world is
compared with RUN_DIR/export/joints.json (torchhmc's world: both z up, metres).
Prints the largest gap and exits 1 when it is over 0.1 mm. Not part of the test
suite: Blender is no dependency of torchhmc.
"""

import builtins
import json
import sys
from pathlib import Path

import bpy

_open = builtins.open


def _open_text(file, mode="r", *args, **kwargs):  # type: ignore[no-untyped-def]
    # Debian's Blender 3.4 runs on Python 3.11, whose open() refuses the importer's "rU".
    return _open(file, mode.replace("U", ""), *args, **kwargs)


builtins.open = _open_text
run = Path(sys.argv[sys.argv.index("--") + 1])
record = json.loads((run / "export" / "joints.json").read_text())
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_anim.bvh(
    filepath=str(run / "export" / "motion.bvh"),
    global_scale=0.01,
    axis_forward="-Z",
    axis_up="Y",
    rotate_mode="NATIVE",
    update_scene_fps=True,
)
scene = bpy.context.scene
armature = next(o for o in scene.objects if o.type == "ARMATURE")
worst = 0.0
for t in range(len(record["frames"])):
    scene.frame_set(scene.frame_start + t)
    for j, name in enumerate(record["names"]):
        bvh = record["bvh_points"][name]
        bone = armature.pose.bones[bvh.removesuffix("_end")]
        point = armature.matrix_world @ (bone.tail if bvh.endswith("_end") else bone.head)
        worst = max(
            worst, *(abs(a - b) for a, b in zip(point, record["joints"][t][j], strict=True))
        )
fps = scene.render.fps / scene.render.fps_base
print(f"blender: {len(record['frames'])} frames at {fps:g} fps, largest gap {worst * 1e3:.4f} mm")
sys.exit(0 if worst < 1e-4 and abs(fps - record["fps"]) < 1e-6 else 1)
