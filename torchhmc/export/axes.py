"""torchhmc's world (metres, z up) in the axes other programs expect.

torchhmc's world: x, y horizontal, z up; a person at heading 0 faces +y with
their right along +x (conf/body/cones22.yaml).

- OpenSim (TRC files, as Pose2Sim writes them): X forward, Y up, Z to the
  right, i.e. (X, Y, Z) = (y, z, x), a cyclic turn of the axes (a rotation,
  no mirror), so a person facing +y walks along OpenSim's +X.
- BVH files read with Y up (Blender's default import, and
  :func:`torchhmc.motion.bvh.read_bvh` with ``up="y"``): (X, Y, Z) = (x, z, -y),
  the inverse of the reader's :func:`~torchhmc.motion.bvh.turn_to_z_up`.
"""

from __future__ import annotations

import numpy as np

#: (3, 3) rotation taking world vectors to OpenSim's axes: v_opensim = OPENSIM @ v_world.
OPENSIM = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
#: (3, 3) rotation taking world vectors to a Y-up BVH file's axes: v_bvh = BVH_Y_UP @ v_world.
BVH_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def to_opensim(points: np.ndarray) -> np.ndarray:
    """points: (..., 3) world, any unit -> (..., 3) in OpenSim's axes (X forward, Y up)."""
    return np.asarray(points, np.float64) @ OPENSIM.T
