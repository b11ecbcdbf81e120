"""The torch backend's two kornia candidates, part by part, against the torch code they
would replace, on bench_likelihood's scene (a rendered walking frame, 3 cameras):

- the mask reads: ``MaskLookup.read`` (kornia's ``remap``, grid_sample nearest, at
  float32 positions) against integer indexing into the padded buffer (the rule the
  numba loop keeps: floor(x + 1.5), clamped into the zero border; the torch code
  before kornia), under the interior sample points and the edge cue's outline points;
  and kornia's remap at the pixels' own dtype (float64 grids);
- the projection with distortion of the world-placed sample points: ``Rig.project``
  (one einsum, the polynomial written out) against kornia's
  ``geometry.calibration.distort_points`` on the normalised coordinates (identity
  intrinsics, then K with its skew), and against kornia's chain
  ``linalg.transform_points``, ``camera.project_points``, ``distort_points`` (which
  drops K's skew: the shipped rig has none).

Each pair runs interleaved in one process (``--repeats`` times each, one thread, CPU
time per call); prints one JSON line per part: the best and median ms of each and
the median of the per-repeat ratios (kornia / torch).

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
from torchhmc.camera.rig import Rig
from torchhmc.cues import likelihood as lk
from torchhmc.cues.edges import outline_points
from torchhmc.cues.masks import MaskLookup


def indexed_read(layer: MaskLookup, pixels: torch.Tensor) -> torch.Tensor:
    """The torch code before kornia: (..., C, P, 2) -> (..., C, P) uint8 by integer index."""
    x = (pixels[..., 0] + 1.5).floor().clamp(0, layer.width + 1).long()
    y = (pixels[..., 1] + 1.5).floor().clamp(0, layer.height + 1).long()
    cameras = pixels.shape[-3]
    stride = (layer.height + 2) * (layer.width + 2)
    base = torch.arange(cameras, device=pixels.device) * stride
    return layer.flat[base[:, None] + y * (layer.width + 2) + x]


def remap_own_dtype(layer: MaskLookup, pixels: torch.Tensor) -> torch.Tensor:
    """kornia's remap with the grid (and image) in the pixels' dtype."""
    *lead, cameras, points, _ = pixels.shape
    flat = pixels.reshape(-1, cameras, points, 2).transpose(0, 1)
    sampled = kornia.geometry.transform.remap(
        layer.image.to(pixels.dtype),
        flat[..., 0] + 1.0,
        flat[..., 1] + 1.0,
        mode="nearest",
        padding_mode="zeros",
        align_corners=True,
    )
    return sampled[:, 0].transpose(0, 1).reshape(*lead, cameras, points).to(torch.uint8)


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
    from torchhmc.camera.rig import distort_to_pixels

    cam = torch.einsum("cij,...cpj->...cpi", rig.R, points) + rig.t[:, None, :]
    z = cam[..., 2].clamp(min=1e-6)
    u, v = distort_to_pixels(cam[..., 0] / z, cam[..., 1] / z, rig.K, rig.dist)
    return torch.stack([u, v], dim=-1)


def pair(name: str, torch_fn: Callable, kornia_fn: Callable, repeats: int, check) -> dict:
    torch_fn(), kornia_fn()  # warm-up
    ours, theirs = [], []
    for _ in range(repeats):
        start = time.process_time()
        torch_fn()
        ours.append(time.process_time() - start)
        start = time.process_time()
        kornia_fn()
        theirs.append(time.process_time() - start)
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
                differ = int((indexed_read(layer, pixels) != layer.read(pixels)).sum())
                check = {"points": pixels[..., 0].numel(), "reads_differ": differ}
                rows.append(
                    pair(
                        f"read {layer_name} {tag} (kornia at float32 positions)",
                        lambda layer=layer, p=pixels: indexed_read(layer, p),
                        lambda layer=layer, p=pixels: layer.read(p),
                        args.repeats,
                        check,
                    )
                )
                if dtype == torch.float64:
                    rows.append(
                        pair(
                            f"read {layer_name} {tag} (kornia at float64 positions)",
                            lambda layer=layer, p=pixels: indexed_read(layer, p),
                            lambda layer=layer, p=pixels: remap_own_dtype(layer, p),
                            args.repeats,
                            check,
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
