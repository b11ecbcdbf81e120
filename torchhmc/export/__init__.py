"""Estimates out to other programs: OpenSim/Pose2Sim TRC, C3D, BVH and JSON.

One module per format (trc, c3d, bvh, joints_json), the axes they use
(axes), and the run folder's export/ (run_folder): docs/exports.md.
"""

from torchhmc.export.run_folder import EXPORT_FILES, RunMotion, load_run, write_exports

__all__ = ["EXPORT_FILES", "RunMotion", "load_run", "write_exports"]
