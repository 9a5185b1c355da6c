"""Fitting fields from a scan and per-view labels (a SceneModel's, or simulator masks in evaluation)."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from dream2real.errors import UserError
from dream2real.visual.views import Views, masked_points


def load_views(scan, labels: np.ndarray, view_ids: Iterable[int] | None = None, poses: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Read (images, depths, labels, poses) of the chosen views of a scan; ``poses`` (all views) replaces the
    scan's, e.g. a SceneModel's, which are in its support-aligned frame when the scan's world z is not up."""
    ids = list(range(scan.num_views)) if view_ids is None else list(view_ids)
    if labels.shape[0] != scan.num_views:
        raise UserError(f"labels have {labels.shape[0]} views but the scan has {scan.num_views}")
    imgs = np.stack([scan.rgb(i) for i in ids])
    deps = np.stack([scan.depth(i) for i in ids])
    return imgs, deps, np.asarray(labels)[ids], np.asarray(scan.poses if poses is None else poses)[ids]


def object_views(scan, labels: np.ndarray, object_id: int, view_ids: Iterable[int] | None = None,
                 poses: np.ndarray | None = None) -> Views:
    """Views of one object: its mask is ``labels == object_id``."""
    imgs, deps, labs, poses = load_views(scan, labels, view_ids, poses)
    return Views(imgs, labs == object_id, poses, scan.intrinsics, deps)


def background_views(scan, labels: np.ndarray, exclude: Iterable[int], view_ids: Iterable[int] | None = None,
                     poses: np.ndarray | None = None) -> Views:
    """Views of everything but the ``exclude`` objects, whose pixels are not supervised."""
    imgs, deps, labs, poses = load_views(scan, labels, view_ids, poses)
    ex = np.isin(labs, list(exclude))
    return Views(imgs, ~ex, poses, scan.intrinsics, deps, ignore=ex)


def points_bbox(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if not len(points):
        raise UserError("no depth points for this object: is it visible in any view with depth?")
    return points.min(0), points.max(0)


def fit_object_nerf(scene_model, scan, object_id: int, cfg=None, view_ids: Iterable[int] | None = None,
                    backend: str = "voxel-nerf"):
    """Object field from a perception SceneModel: its labels, its points' box, its signed distance."""
    from dream2real.visual import VISUAL_MODELS
    from dream2real.visual.voxel_nerf import VoxelNerfConfig

    obj = scene_model.object(object_id)
    views = object_views(scan, scene_model.labels, object_id, view_ids, scene_model.poses)
    lo, hi = (np.array(x, np.float64) for x in obj.bbox)
    # the underside is never seen: let the box reach down to the support plane (a x + b y + c z + d = 0)
    a, b, c, d = np.asarray(scene_model.support_plane, float)
    if abs(c) > 0.5:
        cx, cy = obj.centroid[:2]
        lo[2] = min(lo[2], -(a * cx + b * cy + d) / c)
    if backend == "voxel-nerf":
        from dream2real.visual.voxel_nerf import train_voxel_nerf

        return train_voxel_nerf(views.images, views.masks, views.poses, views.intr, lo, hi, obj.sdf,
                                cfg or VoxelNerfConfig(), depths=views.depths)
    return VISUAL_MODELS.create(backend).fit(views, lo, hi, obj.sdf)


def fit_background_nerf(scan, labels: np.ndarray, exclude: Iterable[int], cfg=None,
                        bbox: tuple[np.ndarray, np.ndarray] | None = None, view_ids: Iterable[int] | None = None,
                        z_range: tuple[float, float] | None = None, poses: np.ndarray | None = None):
    """Background field: every pixel but those of ``exclude``; the box defaults to the observed points'
    1st-99th percentiles (robust to stray far readings), optionally clipped in z."""
    from dream2real.visual.voxel_nerf import background_config, train_voxel_nerf

    views = background_views(scan, labels, exclude, view_ids, poses)
    pts, cols = masked_points(views, stride=2)
    if bbox is None:
        if not len(pts):
            raise UserError("no depth points to bound the background field; pass bbox explicitly")
        lo, hi = np.percentile(pts, 1, axis=0), np.percentile(pts, 99, axis=0)
        if z_range is not None:
            lo[2], hi[2] = max(lo[2], z_range[0]), min(hi[2], z_range[1])
        bbox = (lo, hi)
    return train_voxel_nerf(views.images, views.masks, views.poses, views.intr, bbox[0], bbox[1], None,
                            cfg or background_config(), depths=views.depths, ignore=views.ignore,
                            init_points=pts, init_colors=cols, background=True)
