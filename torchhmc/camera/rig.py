"""A rig of calibrated pinhole cameras with OpenCV's radial-tangential distortion.

Conventions: world metres, z up. Camera frame X right, Y down, Z forward
(OpenCV), ``X_cam = R X_world + t``. Pixels: x right, y down, the centre of
the top-left pixel at (0, 0). Distortion ``(k1, k2, p1, p2, k3)``.

:meth:`Rig.project` is the hot-path projection (einsum and the polynomial
written out); the tests check it against ``cv2.projectPoints`` and against the
same model through kornia (``transform_points``, ``project_points``,
``distort_points``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import kornia
import torch

from torchhmc.errors import CalibrationError


@dataclass(frozen=True)
class Rig:
    """C calibrated cameras.

    names: C camera names. K: (C, 3, 3) intrinsics, pixels. dist: (C, 5)
    (k1, k2, p1, p2, k3). R: (C, 3, 3) world-to-camera rotations. t: (C, 3)
    world-to-camera translations, metres. image_sizes: C (width, height), pixels.
    """

    names: tuple[str, ...]
    K: torch.Tensor
    dist: torch.Tensor
    R: torch.Tensor
    t: torch.Tensor
    image_sizes: tuple[tuple[int, int], ...]

    @property
    def num_cameras(self) -> int:
        return len(self.names)

    @property
    def device(self) -> torch.device:
        return self.K.device

    @property
    def canvas_size(self) -> tuple[int, int]:
        """(width, height), pixels, of the one array that holds every camera's image, each
        at its top-left corner (pixel coordinates unchanged): the largest of each."""
        return canvas_size(self.image_sizes)

    @property
    def centres(self) -> torch.Tensor:
        """(C, 3) optical centres in the world, metres."""
        return -(self.R.transpose(-1, -2) @ self.t.unsqueeze(-1)).squeeze(-1)

    @property
    def optical_axes(self) -> torch.Tensor:
        """(C, 3) unit viewing directions (camera +Z) in the world."""
        return self.R[:, 2, :]

    def to(self, device: torch.device | str | None = None, dtype: torch.dtype | None = None) -> Rig:
        def move(x: torch.Tensor) -> torch.Tensor:
            return x.to(device=device, dtype=dtype)

        return replace(self, K=move(self.K), dist=move(self.dist), R=move(self.R), t=move(self.t))

    def subset(self, cameras: Sequence[int]) -> Rig:
        """The rig of the listed cameras, in that order."""
        index = torch.as_tensor(list(cameras), device=self.device)
        return Rig(
            names=tuple(self.names[i] for i in cameras),
            K=self.K[index],
            dist=self.dist[index],
            R=self.R[index],
            t=self.t[index],
            image_sizes=tuple(self.image_sizes[i] for i in cameras),
        )

    def scaled(self, factor: float) -> Rig:
        """The rig of the same cameras seeing their images resized by ``factor``.

        A pixel's edges at ``u - 0.5`` and ``u + 0.5`` (pixel centres at integers) go
        to ``factor (u + 0.5) - 0.5 ± factor / 2``: ``fx' = factor fx``,
        ``skew' = factor skew``, ``cx' = factor (cx + 0.5) - 0.5``, and likewise in y.
        Distortion acts on normalised coordinates and is unchanged; so are R and t.
        Each image becomes ``floor(w * factor) x floor(h * factor)`` pixels: what
        resizing the image's first ``floor(w * factor) / factor`` columns and rows
        gives (the rest, less than ``1 / factor`` pixels at the right and bottom
        edges, dropped), exactly so for ``factor = 1 / k`` with k an integer
        (:func:`torchhmc.observe.observation.fit_images`). ``factor`` 1 is the rig itself.
        """
        if not factor > 0:
            raise ValueError(f"scale factor {factor}, expected > 0")
        if factor == 1.0:
            return self
        sizes = tuple(
            (max(1, math.floor(w * factor + 1e-9)), max(1, math.floor(h * factor + 1e-9)))
            for w, h in self.image_sizes
        )
        K = self.K.double().clone()
        K[:, :2, :] *= factor
        K[:, :2, 2] += 0.5 * (factor - 1.0)
        return replace(self, K=K.to(self.K.dtype), image_sizes=sizes)

    def to_camera(self, points: torch.Tensor) -> torch.Tensor:
        """World points (..., P, 3), metres -> camera-frame points (..., C, P, 3), metres."""
        return torch.einsum("cij,...pj->...cpi", self.R, points) + self.t[:, None, :]

    def project(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Project world points (..., P, 3), metres, into every camera.

        Returns pixels (..., C, P, 2) and depth (..., C, P), metres along the
        optical axis. Points at or behind a camera (depth <= 0) get finite but
        meaningless pixels: mask them with ``depth > 0``.
        """
        cam = self.to_camera(points)
        depth = cam[..., 2]
        z = depth.clamp(min=1e-6)
        x = cam[..., 0] / z
        y = cam[..., 1] / z
        u, v = self.distort_normalized(x, y)
        return torch.stack([u, v], dim=-1), depth

    def distort_normalized(
        self, x: torch.Tensor, y: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Normalised image coordinates (..., C, P) each -> distorted pixels u, v (..., C, P)."""
        return distort_to_pixels(x, y, self.K, self.dist)


def canvas_size(sizes: Sequence[tuple[int, int]]) -> tuple[int, int]:
    """(width, height) of the canvas holding images of ``sizes`` (W, H) at its top-left."""
    return max(w for w, _ in sizes), max(h for _, h in sizes)


def distort_to_pixels(
    x: torch.Tensor, y: torch.Tensor, K: torch.Tensor, dist: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """OpenCV's radial-tangential model: normalised coordinates x, y (..., C, P)
    -> pixels u, v (..., C, P), for intrinsics K (C, 3, 3) and dist (C, 5)."""
    k1, k2, p1, p2, k3 = (dist[:, i, None] for i in range(5))
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xy = x * y
    xd = x * radial + 2.0 * p1 * xy + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * xy
    fx, skew, cx = K[:, 0, 0, None], K[:, 0, 1, None], K[:, 0, 2, None]
    fy, cy = K[:, 1, 1, None], K[:, 1, 2, None]
    return fx * xd + skew * yd + cx, fy * yd + cy


def check_rig(rig: Rig, source: str = "<rig>") -> Rig:
    """Reject a physically impossible rig; each error names the source and the camera's field."""
    c = rig.num_cameras
    shapes = {"K": (c, 3, 3), "dist": (c, 5), "R": (c, 3, 3), "t": (c, 3)}
    if c == 0:
        raise CalibrationError(source, "cameras", "no camera found, expected at least one")
    if len(rig.image_sizes) != c:
        raise CalibrationError(source, "image_sizes", f"got {len(rig.image_sizes)}, expected {c}")
    repeated = sorted({n for n in rig.names if rig.names.count(n) > 1})
    if repeated:
        # files, videos and masks are found by camera name: two cameras of one name
        # would read one camera's images twice
        raise CalibrationError(
            source, "names", f"camera name {repeated[0]!r} repeats, expected unique names"
        )
    for key, shape in shapes.items():
        got = tuple(getattr(rig, key).shape)
        if got != shape:
            raise CalibrationError(source, key, f"shape {got}, expected {shape}")
    for i, name in enumerate(rig.names):
        K, R = rig.K[i].double(), rig.R[i].double()
        if not bool(
            torch.isfinite(K).all() & torch.isfinite(R).all() & torch.isfinite(rig.t[i]).all()
        ):
            raise CalibrationError(source, f"{name}", "non-finite number in K, R or t")
        if not (K[0, 0] > 0 and K[1, 1] > 0):
            raise CalibrationError(
                source, f"{name}.K", f"focal length ({K[0, 0]:.6g}, {K[1, 1]:.6g}), expected > 0"
            )
        err = (R @ R.T - torch.eye(3, dtype=R.dtype)).abs().max()
        if err > 1e-4 or torch.det(R) < 0:
            raise CalibrationError(
                source,
                f"{name}.R",
                f"not a rotation (|R R^T - I| = {err:.2e}, det = {torch.det(R):.4f}), "
                "expected orthonormal with det +1",
            )
        w, h = rig.image_sizes[i]
        if w <= 0 or h <= 0:
            raise CalibrationError(source, f"{name}.size", f"({w}, {h}), expected positive")
    return rig


def make_rig(
    names: Sequence[str],
    K: torch.Tensor,
    dist: torch.Tensor,
    R: torch.Tensor,
    t: torch.Tensor,
    image_sizes: Sequence[tuple[int, int]],
    source: str = "<rig>",
    dtype: torch.dtype = torch.float32,
) -> Rig:
    """A checked rig from per-camera arrays (see :class:`Rig`); dist may have 4 or 5 entries."""
    dist = torch.as_tensor(dist, dtype=torch.float64)
    if dist.ndim == 2 and dist.shape[1] == 4:
        dist = torch.cat([dist, torch.zeros(dist.shape[0], 1, dtype=dist.dtype)], dim=1)
    rig = Rig(
        names=tuple(str(n) for n in names),
        K=torch.as_tensor(K, dtype=torch.float64),
        dist=dist,
        R=torch.as_tensor(R, dtype=torch.float64),
        t=torch.as_tensor(t, dtype=torch.float64),
        image_sizes=tuple((int(w), int(h)) for w, h in image_sizes),
    )
    converted = check_rig(rig, source).to(dtype=dtype)
    for key in ("K", "dist", "R", "t"):
        if not bool(torch.isfinite(getattr(converted, key)).all()):
            # finite in float64 but not in the rig's dtype (e.g. a focal of 1e308)
            raise CalibrationError(
                source, key, f"a value is not finite in {dtype}, expected sensible numbers"
            )
    return converted


def look_at_rotation(position: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """World-to-camera rotation (3, 3) of a level camera at ``position`` looking at ``target``.

    World z is up; the camera's X (right) stays horizontal, its Y points down.
    """
    forward = target - position
    forward = forward / forward.norm()
    up = torch.tensor([0.0, 0.0, 1.0], dtype=position.dtype)
    right = torch.linalg.cross(forward, up)
    if right.norm() < 1e-8:
        raise ValueError("look_at: camera looks straight up or down; the roll is undefined")
    right = right / right.norm()
    down = torch.linalg.cross(forward, right)
    return torch.stack([right, down, forward])


def rodrigues_to_matrix(rvec: torch.Tensor) -> torch.Tensor:
    """Rodrigues vectors (..., 3), radians -> rotation matrices (..., 3, 3), via kornia."""
    flat = rvec.reshape(-1, 3)
    return kornia.geometry.conversions.axis_angle_to_rotation_matrix(flat).reshape(*rvec.shape, 3)


def matrix_to_rodrigues(R: torch.Tensor) -> torch.Tensor:
    """Rotation matrices (..., 3, 3) -> Rodrigues vectors (..., 3), radians, via kornia."""
    flat = R.reshape(-1, 3, 3)
    return kornia.geometry.conversions.rotation_matrix_to_axis_angle(flat).reshape(*R.shape[:-1])
