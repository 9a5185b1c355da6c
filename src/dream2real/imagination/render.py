"""Batched point-splat rendering of imagined arrangements (torch, CPU or GPU).

The background (support + the relevant objects, the movable removed from its scanned place;
distractors hidden unless asked) is splatted once per view into a depth + colour buffer. Each
candidate then only splats the moved object's points (B poses at once, one ``scatter_reduce``
z-buffer pass) and composites them over the background with a depth test. The points come from
the chosen visual model (``dream2real.visual.points``: mesh, points, one_view or baked nerf fields).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from dream2real.errors import UserError
from dream2real.perception.model import SceneModel
from dream2real.scan.camera import Intrinsics

BG_COLOR = (0.5, 0.5, 0.5)  # where nothing was scanned
# splat footprint = ceil(scale * point spacing in pixels): the object's is paid per candidate, the
# background's once per view, so the background's can afford to close every gap between its points
OBJECT_SPLAT_SCALE = 0.6
BACKGROUND_SPLAT_SCALE = 1.2


def square_intrinsics(intr: Intrinsics, size: int) -> Intrinsics:
    """Centre-crop the scan camera to a square and scale it to ``size`` pixels (no distortion)."""
    s = min(intr.width, intr.height)
    cx = intr.cx - (intr.width - s) / 2.0
    cy = intr.cy - (intr.height - s) / 2.0
    return Intrinsics(s, s, intr.fx, intr.fy, cx, cy).scaled(size, size)


def pack_rgb(colors: np.ndarray) -> np.ndarray:
    """(N, 3) floats in [0, 1] -> (N,) int32 with bytes R, G, B, 0 (little-endian), so a packed
    buffer viewed as uint8 is already an RGBA image: no per-channel arithmetic per render."""
    c = np.clip(np.rint(np.asarray(colors, np.float32) * 255), 0, 255).astype(np.uint32)
    return (c[:, 0] | (c[:, 1] << 8) | (c[:, 2] << 16)).view(np.int32)


def _spacing(points: np.ndarray, k: int = 8) -> float:
    """Typical distance between surface points, from the radius holding ``k`` neighbours (k = pi r^2 / s^2).

    Not the nearest-neighbour distance: a surface fused twice, slightly apart (misregistered views),
    has near-duplicate points, whose tiny nearest-neighbour distance would shrink the splats into holes.
    """
    from scipy.spatial import cKDTree

    if len(points) <= k:
        return 0.005
    sample = points[np.linspace(0, len(points) - 1, min(len(points), 2000)).astype(int)]
    d, _ = cKDTree(points).query(sample, k=k + 1)
    return float(np.median(d[:, k]) * math.sqrt(math.pi / k))


@dataclass
class _View:
    K: np.ndarray  # fx, fy, cx, cy
    w2c: np.ndarray  # (4, 4)
    depth: object  # torch (S*S,)
    color: object  # torch (S*S, 3)
    radius: int  # splat footprint (pixels) of the movable at its typical depth


class PointRenderer:
    """Renders candidate poses of ``movable`` over a background of ``visible`` objects and the support.

    ``visual`` picks the point model (:data:`dream2real.visual.points.POINT_MODELS`): ``mesh``,
    ``points``, ``one_view`` or ``nerf`` (voxel-nerf fields, trained on first use and cached in the
    scan; ``nerf`` overrides their config, ``nerf_cache=False`` neither reads nor writes the cache).
    ``point_sets`` (object id -> world-frame points and colours, 0 = the support) replaces the visual
    model's points of those ids, e.g. with fields a caller trained itself.
    """

    def __init__(self, model: SceneModel, movable: int, visible: list[int], size: int = 224,
                 views: tuple[int, ...] = (0,), visual: str = "mesh", device: str = "cpu",
                 nerf: dict[str, Any] | None = None, nerf_cache: bool = True,
                 point_sets: dict[int, tuple[np.ndarray, np.ndarray]] | None = None) -> None:
        import torch

        from dream2real.visual.points import scene_points

        self.torch = torch
        self.size = int(size)
        self.device = torch.device(device)
        bad = [v for v in views if not 0 <= v < len(model.poses)]
        if bad:
            raise UserError(f"camera view(s) {bad} do not exist: the scan has {len(model.poses)} views (0-based)")
        bg_ids = [0] + [i for i in dict.fromkeys(visible) if i != movable]
        given = dict(point_sets or {})
        sets = {**scene_points(model, [i for i in [movable, *bg_ids] if i not in given], visual, nerf, nerf_cache),
                **given}
        mp, mc = sets[movable]
        # the object frame is perception's (scanned centroid, world axes) whatever the visual model
        self.centroid = model.object(movable).centroid.astype(np.float32)
        self.q = torch.as_tensor(np.asarray(mp, np.float32) - self.centroid, device=self.device)
        self.qc = torch.as_tensor(pack_rgb(mc), device=self.device)
        bgp = np.concatenate([sets[i][0] for i in bg_ids]).astype(np.float32)
        bgc = np.concatenate([sets[i][1] for i in bg_ids]).astype(np.float32)
        mov_sp = _spacing(np.asarray(mp))
        bg_sp = _spacing(bgp) if len(bgp) else mov_sp
        self.views: list[_View] = []
        for v in views:
            intr = square_intrinsics(model.intrinsics, self.size)
            w2c = np.linalg.inv(model.poses[v])
            K = np.array([intr.fx, intr.fy, intr.cx, intr.cy], np.float32)
            zc = float((w2c[:3, :3] @ self.centroid + w2c[:3, 3])[2])
            radius = int(np.clip(math.ceil(OBJECT_SPLAT_SCALE * mov_sp * intr.fx / max(zc, 1e-3)), 1, 4))
            view = _View(K, w2c.astype(np.float32), None, None, radius)
            depth, color = self._splat_background(view, bgp, bgc, bg_sp)
            view.depth, view.color = depth, color
            self.views.append(view)

    def _project(self, view: _View, pc):
        fx, fy, cx, cy = (float(x) for x in view.K)
        z = pc[..., 2]
        zs = z.clamp(min=1e-6)
        return fx * pc[..., 0] / zs + cx, fy * pc[..., 1] / zs + cy, z

    def _splat(self, u, v, z, col, radius: int, batch: int, depth=None, color=None):
        """Z-buffered splat of (B, P) points with a radius x radius footprint.

        ``depth``/``color`` (B*S*S) start as the background, so the depth test against it is the
        same min-reduction and only the object's winning pixels are written.
        """
        torch = self.torch
        S = self.size
        sh = (radius - 1) / 2.0
        ui0 = torch.floor(u - sh + 0.5).long()
        vi0 = torch.floor(v - sh + 0.5).long()
        bidx = torch.arange(batch, device=self.device).view(-1, 1) * (S * S)
        colb = col.expand(batch, -1)
        lins, zs, cols = [], [], []
        for dx in range(radius):
            for dy in range(radius):
                ui, vi = ui0 + dx, vi0 + dy
                ok = (ui >= 0) & (ui < S) & (vi >= 0) & (vi < S) & (z > 1e-3)
                lins.append((bidx + vi * S + ui)[ok])
                zs.append(z[ok])
                cols.append(colb[ok])
        lin, zz, cc = (torch.cat(x) if len(x) > 1 else x[0] for x in (lins, zs, cols))
        if depth is None:
            depth = torch.full((batch * S * S,), float("inf"), device=self.device)
        if color is None:
            color = torch.zeros((batch * S * S,), dtype=torch.int32, device=self.device)
        depth.scatter_reduce_(0, lin, zz, reduce="amin", include_self=True)
        win = zz <= depth[lin]
        color.scatter_(0, lin[win], cc[win])  # ties at equal depth: any winner (both are the nearest)
        return depth, color

    def _splat_background(self, view: _View, pts: np.ndarray, cols: np.ndarray, spacing: float):
        torch = self.torch
        S = self.size
        bgc = int(pack_rgb(np.array([BG_COLOR]))[0])
        if not len(pts):
            return (torch.full((S * S,), float("inf"), device=self.device),
                    torch.full((S * S,), bgc, dtype=torch.int32, device=self.device))
        p = torch.as_tensor(pts, device=self.device)
        R = torch.as_tensor(view.w2c[:3, :3], device=self.device)
        t = torch.as_tensor(view.w2c[:3, 3], device=self.device)
        pc = p @ R.T + t
        u, v, z = self._project(view, pc)
        zmed = float(z[z > 0].median()) if bool((z > 0).any()) else 1.0
        radius = int(np.clip(math.ceil(BACKGROUND_SPLAT_SCALE * spacing * float(view.K[0]) / max(zmed, 1e-3)), 1, 5))
        color = torch.full((S * S,), bgc, dtype=torch.int32, device=self.device)
        depth, color = self._splat(u[None], v[None], z[None], torch.as_tensor(pack_rgb(cols), device=self.device)[None],
                                   radius, 1, None, color)
        return depth, color

    def render(self, poses: np.ndarray):
        """(B, V, 3, S, S) uint8 images for (B, 4, 4) object-frame poses (see :mod:`.poses`)."""
        torch = self.torch
        S = self.size
        T = torch.as_tensor(np.asarray(poses, np.float32), device=self.device)
        B = T.shape[0]
        ims = []
        for view in self.views:
            w2c = torch.as_tensor(view.w2c, device=self.device)
            M = w2c @ T  # object frame -> camera
            pc = torch.einsum("bij,pj->bpi", M[:, :3, :3], self.q) + M[:, None, :3, 3]
            u, v, z = self._project(view, pc)
            depth, color = self._splat(u, v, z, self.qc[None], view.radius, B, view.depth.repeat(B),
                                       view.color.repeat(B))
            ims.append(color.view(torch.uint8).view(B, S, S, 4)[..., :3].permute(0, 3, 1, 2))
        return ims[0].unsqueeze(1) if len(ims) == 1 else torch.stack(ims, 1)  # one view: no copy

    def render_background(self, view: int = 0):
        """(3, S, S) uint8 image of the background alone."""
        S = self.size
        return self.views[view].color.view(self.torch.uint8).view(S, S, 4)[..., :3].permute(2, 0, 1)
