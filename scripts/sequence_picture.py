"""Save one instant of a sequence, every camera side by side, as a PNG (for docs).

Usage: python scripts/sequence_picture.py SEQUENCE_DIR OUT.png [--frame N] [--masks] [--scale F]
--masks tints the ground-truth foreground green and the skin red over the image.
"""

from __future__ import annotations

import argparse

import cv2
import numpy as np

from torchhmc.sequence.loader import open_sequence
from torchhmc.viz.draw import tile_views, write_png


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("sequence")
    parser.add_argument("out")
    parser.add_argument("--frame", type=int, default=0)
    parser.add_argument("--masks", action="store_true")
    parser.add_argument(
        "--scale", type=float, default=1.0, help="resize the picture by this factor"
    )
    args = parser.parse_args()
    seq = open_sequence(args.sequence)
    frame = next(seq.frames(start=args.frame, stop=args.frame + 1))
    views = []
    for c in range(seq.rig.num_cameras):
        view = frame.images[c].copy()
        if args.masks and frame.masks is not None:
            tint = view.astype(np.float32)
            tint[frame.masks[c]] = 0.5 * tint[frame.masks[c]] + [0, 120, 0]
            if frame.skin is not None:
                tint[frame.skin[c]] = 0.5 * tint[frame.skin[c]] + [0, 0, 120]
            view = np.clip(tint, 0, 255).astype(np.uint8)
        views.append(view)
    preset = seq.metadata.get("preset", "")
    labels = [f"{name} {preset} frame {frame.index}".strip() for name in seq.rig.names]
    picture = tile_views(views, labels)
    if args.scale != 1.0:
        picture = cv2.resize(
            picture, None, fx=args.scale, fy=args.scale, interpolation=cv2.INTER_AREA
        )
    print(write_png(args.out, picture))


if __name__ == "__main__":
    main()
