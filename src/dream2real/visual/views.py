"""Training / evaluation views of one radiance field, and the rays they supervise.

Mask-based alpha (the paper's trick for clean object NeRFs): a pixel inside the
object's mask is supervised as the object's colour with alpha 1; a pixel
outside it as *empty* (alpha 0), but only along the part of its ray in front of
the surface the depth camera saw there. Behind that surface we know nothing
(the object may be hidden by an occluder), so an occluded object is not carved
away. A background field instead ignores the pixels of the excluded objects.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from dream2real.errors import UserError
from dream2real.scan.camera import Intrinsics
from dream2real.visual.rays import camera_rays, ray_box


@dataclass
class Views:
    """Posed RGB(-D) views with per-pixel masks (what a field is trained or scored on)."""

    images: np.ndarray  # (V, H, W, 3) uint8
    masks: np.ndarray  # (V, H, W) bool: the field's pixels (object) / all pixels (background)
    poses: np.ndarray  # (V, 4, 4) camera-to-world, OpenCV axes
    intr: Intrinsics
    depths: np.ndarray | None = None  # (V, H, W) float metres, 0 = no reading
    ignore: np.ndarray | None = None  # (V, H, W) bool: pixels not supervised at all

    def __post_init__(self) -> None:
        v = len(self.images)
        h, w = self.intr.height, self.intr.width
        if self.images.shape != (v, h, w, 3) or self.images.dtype != np.uint8:
            raise UserError(f"images must be (V, {h}, {w}, 3) uint8 to match the intrinsics, "
                            f"got {self.images.shape} {self.images.dtype}")
        if self.masks.shape != (v, h, w):
            raise UserError(f"masks must be (V, H, W) = {(v, h, w)}, got {self.masks.shape}")
        if self.poses.shape != (v, 4, 4):
            raise UserError(f"poses must be (V, 4, 4) = {(v, 4, 4)}, got {self.poses.shape}")
        for name in ("depths", "ignore"):
            a = getattr(self, name)
            if a is not None and a.shape != (v, h, w):
                raise UserError(f"{name} must be (V, H, W) = {(v, h, w)}, got {a.shape}")
        if v == 0:
            raise UserError("no views to train on")

    def __len__(self) -> int:
        return len(self.images)

    def subset(self, idx) -> Views:
        idx = np.asarray(idx)
        return Views(self.images[idx], self.masks[idx], self.poses[idx], self.intr,
                     None if self.depths is None else self.depths[idx],
                     None if self.ignore is None else self.ignore[idx])


@dataclass
class RayBatch:
    origins: torch.Tensor  # (R, 3)
    dirs: torch.Tensor  # (R, 3) unnormalised, t = z-depth
    t_near: torch.Tensor  # (R,)
    t_far: torch.Tensor  # (R,) already capped in front of the observed surface for empty rays
    rgb: torch.Tensor  # (R, 3) in [0, 1]
    alpha: torch.Tensor  # (R,) target opacity (mask)
    depth: torch.Tensor  # (R,) observed z-depth, 0 = none

    def __len__(self) -> int:
        return len(self.origins)

    def take(self, idx: torch.Tensor) -> RayBatch:
        return RayBatch(*(getattr(self, f)[idx] for f in ("origins", "dirs", "t_near", "t_far", "rgb", "alpha",
                                                          "depth")))


def supervised_rays(views: Views, lo: np.ndarray, hi: np.ndarray, near: float, stop_before: float,
                    cap_empty: bool = True) -> RayBatch:
    """All rays of ``views`` that cross the box [lo, hi], with their targets.

    ``cap_empty``: rays outside the mask end ``stop_before`` metres in front of
    their observed surface (mask-based alpha with occlusion handled, see module doc).
    """
    lo_t, hi_t = torch.as_tensor(lo, dtype=torch.float32), torch.as_tensor(hi, dtype=torch.float32)
    parts: list[list[torch.Tensor]] = []
    for i in range(len(views)):
        o, d = camera_rays(views.intr, views.poses[i])
        tn, tf, hit = ray_box(o, d, lo_t, hi_t, near)
        m = torch.from_numpy(views.masks[i].reshape(-1).astype(bool))
        dep = torch.from_numpy(np.zeros(m.shape, np.float32) if views.depths is None
                               else views.depths[i].reshape(-1).astype(np.float32))
        keep = hit.clone()
        if views.ignore is not None:
            keep &= ~torch.from_numpy(views.ignore[i].reshape(-1).astype(bool))
        if cap_empty:
            tf = torch.where((~m) & (dep > 0), torch.minimum(tf, dep - stop_before), tf)
            keep &= tf > tn  # an empty ray whose surface lies before the box says nothing about it
        rgb = torch.from_numpy(views.images[i].reshape(-1, 3).astype(np.float32) / 255.0)
        parts.append([o[keep], d[keep], tn[keep], tf[keep], rgb[keep], m[keep].float(), dep[keep]])
    cols = [torch.cat([p[k] for p in parts]) for k in range(7)]
    return RayBatch(*cols)


def masked_points(views: Views, stride: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Back-projected depth of the masked pixels: (N, 3) points and (N, 3) colours in [0, 1]."""
    from dream2real.scan.camera import backproject

    if views.depths is None:
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32)
    pts, cols = [], []
    for i in range(len(views)):
        d = np.where(views.masks[i], views.depths[i], 0.0)
        if views.ignore is not None:
            d = np.where(views.ignore[i], 0.0, d)
        p, idx = backproject(d, views.intr, views.poses[i], stride=stride)
        pts.append(p.astype(np.float32))
        cols.append(views.images[i].reshape(-1, 3)[idx].astype(np.float32) / 255.0)
    return np.concatenate(pts), np.concatenate(cols)
