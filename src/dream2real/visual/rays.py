"""Camera rays in the OpenCV pinhole model, and ray / box intersection (torch).

Ray directions are *not* normalised: ``d = R @ ((u - cx) / fx, (v - cy) / fy, 1)``,
so the ray parameter ``t`` of a point is its z-depth in that camera. Rendered
depth is then directly comparable with scan depth images.
"""

from __future__ import annotations

import numpy as np
import torch

from dream2real.scan.camera import Intrinsics


def camera_rays(intr: Intrinsics, cam_to_world: np.ndarray, stride: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
    """Rays of every ``stride``-th pixel, row-major: (H*W, 3) origins and directions (float32)."""
    vs, us = np.mgrid[0:intr.height:stride, 0:intr.width:stride]
    d_cam = np.stack([(us - intr.cx) / intr.fx, (vs - intr.cy) / intr.fy, np.ones(us.shape)], -1).reshape(-1, 3)
    T = np.asarray(cam_to_world, np.float64)
    dirs = d_cam @ T[:3, :3].T
    origins = np.broadcast_to(T[:3, 3], dirs.shape)
    return torch.from_numpy(np.ascontiguousarray(origins, np.float32)), torch.from_numpy(dirs.astype(np.float32))


def ray_box(origins: torch.Tensor, dirs: torch.Tensor, lo: torch.Tensor, hi: torch.Tensor,
            near: float = 0.0) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Slab test. Returns (t_near, t_far, hit) per ray; t_near is clamped to ``near``."""
    safe = torch.where(dirs.abs() < 1e-9, torch.full_like(dirs, 1e-9), dirs)
    t0 = (lo - origins) / safe
    t1 = (hi - origins) / safe
    tn = torch.minimum(t0, t1).amax(-1).clamp_min(near)
    tf = torch.maximum(t0, t1).amin(-1)
    return tn, tf, tf > tn


def transform_rays(origins: torch.Tensor, dirs: torch.Tensor, world_to_field: np.ndarray
                   ) -> tuple[torch.Tensor, torch.Tensor]:
    """Express rays in a field's own frame (a rigid transform keeps t, hence depth, unchanged)."""
    M = torch.from_numpy(np.asarray(world_to_field, np.float32))
    return origins @ M[:3, :3].T + M[:3, 3], dirs @ M[:3, :3].T
