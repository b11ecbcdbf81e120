"""The torch backend's two kornia candidates, part by part, against the torch code they
would replace, on bench_likelihood's scene (a rendered walking frame, 3 cameras):

- the mask reads under the interior sample points and the edge cue's outline points:
  ``MaskLookup.read`` (integer indexing into the padded buffer, floor(x + 1.5), the
  rule the numba loop keeps) against kornia's ``geometry.transform.remap``
  (grid_sample nearest, zeros outside) on the padded images in float32, at float32
  positions (the form commit 05d6bed put in the torch backend) and at the pixels'
  own dtype;
- the projection with distortion of the world-placed sample points: the rig's code
  (one einsum, ``camera.rig.distort_to_pixels``) against kornia's
  ``geometry.calibration.distort_points`` on the normalised coordinates (identity
  intrinsics, then K with its skew), and against kornia's chain
  ``linalg.transform_points``, ``camera.project_points``, ``distort_points`` (which
  drops K's skew: the shipped rig has none).

Each pair runs interleaved in one process, ``--repeats`` times each, which goes
first alternating (one thread, CPU time per call); prints one JSON line per part:
the best and median ms of each, the median and range of the per-repeat ratios
(kornia / torch), and how many reads differ or how far the pixels are apart.

Usage: OMP_NUM_THREADS=1 python scripts/bench_kornia.py [--particles 1000] [--repeats 15]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import kornia
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_likelihood import _scene

from torchhmc.body.geometry import project_cones, silhouette_points
from torchhmc.body.model import BodyModel
from torchhmc.camera.rig import Rig, distort_to_pixels
from torchhmc.cues import likelihood as lk
from torchhmc.cues.edges import outline_points
from torchhmc.cues.masks import MaskLookup


def kornia_read(layer: MaskLookup, pixels: torch.Tensor, image: torch.Tensor) -> torch.Tensor:
    """(..., C, P, 2) -> (..., C, P) uint8 by kornia's remap of ``image`` (C, 1, H + 2, W + 2),
    the padded images in the grid's dtype: nearest pixel, zeros outside."""
    *lead, cameras, points, _ = pixels.shape
    flat = pixels.to(image.dtype).reshape(-1, cameras, points, 2).transpose(0, 1)
    sampled = kornia.geometry.transform.remap(
        image,
        flat[..., 0] + 1.0,  # the padded image's pixel of image pixel (0, 0) is (1, 1)
        flat[..., 1] + 1.0,
        mode="nearest",
        padding_mode="zeros",
        align_corners=True,  # pixel maps: align_corners=True keeps the pixel grid
    )  # (C, 1, N, P)
    return sampled[:, 0].transpose(0, 1).reshape(*lead, cameras, points).to(torch.uint8)


def padded_image(layer: MaskLookup, dtype: torch.dtype) -> torch.Tensor:
    """(C, 1, H + 2, W + 2) the layer's padded images in ``dtype``."""
    return layer.flat.reshape(-1, 1, layer.height + 2, layer.width + 2).to(dtype)


def kornia_distortion(rig: Rig, points: torch.Tensor) -> torch.Tensor:
    """World points (..., C, P, 3), camera c's in row c -> pixels: kornia's distort_points
    on the normalised coordinates, then K (with skew) as the rig applies it."""
    cam = torch.einsum("cij,...cpj->...cpi", rig.R, points) + rig.t[:, None, :]
    z = cam[..., 2:3].clamp(min=1e-6)
    eye = torch.eye(3, dtype=cam.dtype, device=cam.device)
    d = kornia.geometry.calibration.distort_points(cam[..., :2] / z, eye, rig.dist)
    K = rig.K
    u = K[:, 0, 0, None] * d[..., 0] + K[:, 0, 1, None] * d[..., 1] + K[:, 0, 2, None]
    return torch.stack([u, K[:, 1, 1, None] * d[..., 1] + K[:, 1, 2, None]], dim=-1)


def kornia_chain(rig: Rig, points: torch.Tensor) -> torch.Tensor:
    """World points (N, C, P, 3) -> pixels by transform_points, project_points, distort_points."""
    n, c = points.shape[:2]
    extrinsics = torch.eye(4, dtype=rig.R.dtype).repeat(c, 1, 1)
    extrinsics[:, :3, :3], extrinsics[:, :3, 3] = rig.R, rig.t
    cam = kornia.geometry.linalg.transform_points(extrinsics[None].expand(n, -1, -1, -1), points)
    cam = torch.cat([cam[..., :2], cam[..., 2:].clamp(min=1e-6)], dim=-1)
    ideal = kornia.geometry.camera.project_points(cam, rig.K[None, :, None])
    return kornia.geometry.calibration.distort_points(ideal, rig.K[None], rig.dist[None])


def today_projection(rig: Rig, points: torch.Tensor) -> torch.Tensor:
    """World points (..., C, P, 3), camera c's in row c -> pixels, as body.geometry does."""
    cam = torch.einsum("cij,...cpj->...cpi", rig.R, points) + rig.t[:, None, :]
    z = cam[..., 2].clamp(min=1e-6)
    u, v = distort_to_pixels(cam[..., 0] / z, cam[..., 1] / z, rig.K, rig.dist)
    return torch.stack([u, v], dim=-1)


def pair(name: str, torch_fn: Callable, kornia_fn: Callable, repeats: int, check) -> dict:
    torch_fn(), kornia_fn()  # warm-up
    ours: list[float] = []
    theirs: list[float] = []
    for i in range(repeats):
        order = [(torch_fn, ours), (kornia_fn, theirs)]
        for fn, times in order if i % 2 == 0 else order[::-1]:  # either first in turn
            start = time.process_time()
            fn()
            times.append(time.process_time() - start)
    ratios = [k / t for k, t in zip(theirs, ours, strict=True)]
    return {
        "part": name,
        "torch_ms_best": round(min(ours) * 1e3, 2),
        "torch_ms_median": round(statistics.median(ours) * 1e3, 2),
        "kornia_ms_best": round(min(theirs) * 1e3, 2),
        "kornia_ms_median": round(statistics.median(theirs) * 1e3, 2),
        "ratio_median": round(statistics.median(ratios), 3),
        "ratio_range": [round(min(ratios), 3), round(max(ratios), 3)],
        **check,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--particles", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        model, rig, obs, pose = _scene(3, Path(tmp))
    likelihood = lk.Likelihood(model, rig, lk.cue_settings({"backend": "torch", "edge": 1.0}))
    prepared = likelihood.prepare(obs)
    gen = torch.Generator().manual_seed(0)
    noise = 0.05 * torch.randn(args.particles, model.num_dofs, generator=gen)
    rows = []
    with torch.inference_mode():
        for dtype in (torch.float32, torch.float64):
            m = BodyModel.from_spec(model.spec, "cpu", dtype)
            cams = rig.to(dtype=dtype)
            pattern = likelihood.pattern.to(dtype)
            kin = m.forward((pose + noise).to(dtype))
            segments = likelihood._segments[-1]
            cones = project_cones(m, kin, cams, pattern, segments=segments, placement="image")
            outline, _ = outline_points(cones, 6)
            tag = str(dtype).removeprefix("torch.")
            for layer_name, pixels in (
                ("silhouette", cones.sample_pixels.flatten(-3, -2)),
                ("edges", outline.flatten(-3, -2)),
            ):
                layer = prepared.layers[layer_name]
                grids = [torch.float32] + ([dtype] if dtype != torch.float32 else [])
                for grid in grids:
                    image = padded_image(layer, grid)
                    differ = int((layer.read(pixels) != kornia_read(layer, pixels, image)).sum())
                    rows.append(
                        pair(
                            f"read {layer_name} {tag} (kornia at {str(grid)[6:]} positions)",
                            lambda layer=layer, p=pixels: layer.read(p),
                            lambda layer=layer, p=pixels, im=image: kornia_read(layer, p, im),
                            args.repeats,
                            {"points": pixels[..., 0].numel(), "reads_differ": differ},
                        )
                    )
            starts, ends = m.cone_endpoints(kin)
            starts, ends = starts[..., segments, :], ends[..., segments, :]
            points, _ = silhouette_points(
                starts,
                ends,
                m.radius_start[segments],
                m.radius_end[segments],
                cams.centres,
                pattern,
            )  # (N, C, S, K, 3)
            flat = points.flatten(-3, -2)
            ref = today_projection(cams, flat)
            for name, fn in (("distort_points", kornia_distortion), ("chain", kornia_chain)):
                gap = float((fn(cams, flat) - ref).abs().max())
                rows.append(
                    pair(
                        f"project world points {tag} (kornia {name})",
                        lambda f=flat, r=cams: today_projection(r, f),
                        lambda fn=fn, f=flat, r=cams: fn(r, f),
                        args.repeats,
                        {"points": flat[..., 0].numel(), "max_px_apart": gap},
                    )
                )
    for row in rows:
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
