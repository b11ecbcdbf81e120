"""Print a body model's DOF, segment and point tables as Markdown (for docs/body_model.md).

Usage: python scripts/body_table.py [cones22 | path/to/body.yaml]
"""

from __future__ import annotations

import math
import sys

from torchhmc.body.spec import axis_name, load_body_spec
from torchhmc.resources import config_file


def main() -> None:
    spec = load_body_spec(config_file("body", sys.argv[1] if len(sys.argv) > 1 else "cones22"))
    owner = {}
    for seg in spec.segments:
        for i in seg.translation:
            owner[i] = (seg.name, "translation")
        for i, axis in seg.rotation:
            owner[i] = (
                seg.name,
                "".join("-" if a < 0 else "" for a in axis if a)
                + "xyz"[[abs(a) for a in axis].index(1.0)],
            )
    partition = {i: name for name, dofs in spec.partitions for i in dofs}
    print("| # | DOF | unit | segment | axis | lower | upper | partition |")
    print("|---|---|---|---|---|---|---|---|")
    for i, dof in enumerate(spec.dofs):
        scale = 180.0 / math.pi if dof.kind == "rotation" else 1.0
        unit = "deg (rad inside)" if dof.kind == "rotation" else "m"
        seg, axis = owner[i]
        limits = f"{dof.lower * scale:g} | {dof.upper * scale:g}"
        print(f"| {i} | {dof.name} | {unit} | {seg} | {axis} | {limits} | {partition[i]} |")
    print()
    print("| segment | parent | origin in parent (m) | cone axis | length (m) | radii (m) |")
    print("|---|---|---|---|---|---|")
    for seg in spec.segments:
        parent = spec.segments[seg.parent].name if seg.parent >= 0 else "-"
        origin = ", ".join(f"{v:g}" for v in seg.origin)
        c = seg.cone
        radii = f"{c.radius_start:g} → {c.radius_end:g}"
        print(
            f"| {seg.name} | {parent} | ({origin}) | {axis_name(c.axis)} | {c.length:g} | {radii} |"
        )
    print()
    print("| point | segment | position in segment frame (m) | evaluation joint | skin |")
    print("|---|---|---|---|---|")
    for i, point in enumerate(spec.points):
        local = ", ".join(f"{v:g}" for v in spec.point_local(i))
        ev = "yes" if i in spec.evaluation_joints else ""
        skin = "yes" if i in spec.skin_points else ""
        print(f"| {point.name} | {spec.segments[point.segment].name} | ({local}) | {ev} | {skin} |")


if __name__ == "__main__":
    main()
