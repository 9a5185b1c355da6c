"""Lens distortion (OpenCV k1 k2 p1 p2 k3), undistortion remaps and colour-to-depth registration."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from dream2real.errors import ScanError
from dream2real.scan.camera import Intrinsics, backproject

_DIST_LIST_KEYS = ("distortion", "dist_coeffs", "distortion_coefficients", "coeffs", "D")
_DIST_NAMED = ("k1", "k2", "p1", "p2", "k3")


def parse_distortion(d: dict[str, Any], where: str) -> tuple[float, float, float, float, float] | None:
    """OpenCV (k1, k2, p1, p2[, k3]) from a list under a usual key or from named k1..k3/p1/p2 entries."""
    try:
        key = next((k for k in _DIST_LIST_KEYS if k in d), None)
        if key is not None:
            c = [float(v) for v in np.asarray(d[key], dtype=np.float64).reshape(-1)]
            if len(c) not in (4, 5, 8, 12, 14) or any(abs(v) > 1e-12 for v in c[5:]):
                raise ScanError(f"{where}: {key} must be OpenCV's k1 k2 p1 p2 [k3] (the rational and thin-prism "
                                f"terms are not supported); got {len(c)} numbers")
        elif any(k in d for k in _DIST_NAMED):
            c = [float(d.get(k, 0.0) or 0.0) for k in _DIST_NAMED]
        else:
            return None
    except (TypeError, ValueError) as exc:
        raise ScanError(f"{where}: a lens distortion coefficient is not a number ({exc})") from None
    c = (c + [0.0] * 5)[:5]
    if not all(math.isfinite(v) for v in c):
        raise ScanError(f"{where}: lens distortion coefficients must be finite (got {c})")
    return None if all(abs(v) < 1e-12 for v in c) else (c[0], c[1], c[2], c[3], c[4])


def distort(x: np.ndarray, y: np.ndarray, dist: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV's forward lens model (k1, k2, p1, p2, k3) on normalised image coordinates."""
    k1, k2, p1, p2, k3 = dist
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    return (x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y)


def undistort_maps(intr: Intrinsics, dist: tuple[float, ...]) -> np.ndarray:
    """For every pixel of the undistorted image (same intrinsics), where to sample the distorted one: (2, H, W).

    The forward OpenCV model is explicit (undistorted -> distorted), so undistortion is a remap. OpenCV itself
    is not a dependency; scipy's map_coordinates does the sampling.
    """
    v, u = np.mgrid[0:intr.height, 0:intr.width].astype(np.float64)
    xd, yd = distort((u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, dist)
    return np.stack([yd * intr.fy + intr.cy, xd * intr.fx + intr.cx])


def remap(image: np.ndarray, maps: np.ndarray, depth: bool) -> np.ndarray:
    """Sample ``image`` at ``maps`` (rows, cols); outside the image: 0.

    Colour: bilinear. Depth: inverse depth is bilinear (exact for a plane) where the four neighbours are valid,
    within 15 % of each other and coplanar in inverse depth (one surface), else the nearest reading, so no
    depth is invented between an object and what is behind it.
    """
    from scipy.ndimage import map_coordinates

    if not depth:
        chans = [map_coordinates(image[..., c].astype(np.float32), maps, order=1, mode="constant", cval=0.0)
                 for c in range(image.shape[2])]
        return np.clip(np.round(np.stack(chans, axis=-1)), 0, 255).astype(image.dtype)
    near = map_coordinates(image, maps, order=0, mode="constant", cval=0.0)
    h, w = image.shape
    r0, c0 = np.floor(maps[0]).astype(int), np.floor(maps[1]).astype(int)
    fr, fc = maps[0] - r0, maps[1] - c0
    rr, cc = np.clip(r0, 0, h - 2), np.clip(c0, 0, w - 2)
    d00, d01, d10, d11 = image[rr, cc], image[rr, cc + 1], image[rr + 1, cc], image[rr + 1, cc + 1]
    lo = np.minimum(np.minimum(d00, d01), np.minimum(d10, d11))
    hi = np.maximum(np.maximum(d00, d01), np.maximum(d10, d11))
    with np.errstate(divide="ignore", invalid="ignore"):
        i00, i01, i10, i11 = 1 / d00, 1 / d01, 1 / d10, 1 / d11
        inv = (1 - fr) * ((1 - fc) * i00 + fc * i01) + fr * ((1 - fc) * i10 + fc * i11)
        planar = np.abs(i00 + i11 - i01 - i10) <= 0.01 * (i00 + i11)
        lin = 1 / inv
    inside = (r0 >= 0) & (c0 >= 0) & (r0 + 1 < h) & (c0 + 1 < w)
    smooth = inside & (lo > 0) & (hi <= 1.15 * lo) & planar
    return np.where(smooth, lin, near).astype(image.dtype)


@dataclass
class ColorRegistration:
    """Colour from a second camera, resampled onto the depth pixels (what RealSense's ``align`` does).

    Every depth pixel is back-projected, moved into the colour camera by ``depth_to_color``, projected with
    the colour camera's intrinsics (and lens distortion, whose forward model is explicit) and its colour
    sampled bilinearly. Surfaces the colour camera cannot see from its offset (parallax occlusion) keep the
    colour of whatever occludes them, as with the sensor SDKs; pixels without depth or outside the colour
    image are black.
    """

    intr: Intrinsics  # colour camera at the colour images' own size
    dist: tuple[float, ...] | None
    depth_to_color: np.ndarray  # (4, 4)

    def __call__(self, rgb: np.ndarray, depth: np.ndarray, intr_d: Intrinsics) -> np.ndarray:
        pts, idx = backproject(depth, intr_d, self.depth_to_color)  # in colour-camera coordinates
        front = pts[:, 2] > 0
        x, y = pts[front, 0] / pts[front, 2], pts[front, 1] / pts[front, 2]
        if self.dist is not None:
            x, y = distort(x, y, self.dist)
        maps = np.full((2, depth.size), -10.0)  # no depth or behind the colour camera: sampled outside, black
        maps[:, idx[front]] = np.stack([y * self.intr.fy + self.intr.cy, x * self.intr.fx + self.intr.cx])
        return remap(rgb, maps.reshape(2, *depth.shape), depth=False)
