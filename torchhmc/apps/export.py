"""``torchhmc-export RUN_DIR``: a run folder's estimate as TRC, C3D, BVH and JSON in RUN_DIR/export.

``torchhmc-track`` writes the same files at the end of every run; this app
writes them for run folders made before it did, or for another run (--run)
or into another folder (--out).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from torchhmc.errors import InputError
from torchhmc.export.run_folder import export_run, load_run


def main(argv: list[str] | None = None) -> int:
    """Export the run folder named in ``argv`` (default ``sys.argv[1:]``).

    Returns the exit status, which the console script hands to ``sys.exit``:
    0 on success, 2 on a user error (one ``error: ...`` line on stderr, the
    same status argparse uses for bad arguments).
    """
    parser = argparse.ArgumentParser(
        prog="torchhmc-export",
        description="Write RUN_DIR/export/: joints.trc (OpenSim, mm, Y up), joints.c3d, "
        "motion.bvh (the body model's skeleton, Y up, cm) and joints.json, from "
        "RUN_DIR/estimates.npz.",
    )
    parser.add_argument("run_dir", metavar="RUN_DIR", type=Path, help="a torchhmc-track run folder")
    parser.add_argument("--run", type=int, default=0, help="which run to export (default 0)")
    parser.add_argument(
        "--fps",
        type=float,
        default=None,
        help="the recording's frame rate, for run folders that do not record it",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="where to write (default RUN_DIR/export): a new or empty folder, or one "
        "torchhmc-export wrote before (replaced whole); never a folder of your own files",
    )
    args = parser.parse_args(argv)
    try:
        motion = load_run(args.run_dir, args.run, args.fps)
        paths = export_run(args.run_dir, args.out, motion)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {', '.join(p.name for p in paths)} into {paths[0].parent}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
