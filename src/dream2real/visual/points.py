"""Coloured point sets of a SceneModel's objects: what imagination's batched point splatter renders.

Visual models (``POINT_MODELS``), all returned as world-frame (N, 3) points and (N, 3) colours in [0, 1]:

- ``points``: perception's fused surface points (``ObjectModel.points/colors``);
- ``one_view``: the first view's points only (the paper's D2R-One-View ablation);
- ``mesh``: perception's TSDF mesh, sampled every ``MESH_SPACING`` with barycentric vertex colours
  (a continuous surface at the render's resolution, no training);
- ``nerf``: voxel-nerf fields trained from the scan's images and masks (mask-based alpha), baked to
  their visible shell. The support (id 0) comes from a background field with every object's pixels
  ignored. Fields are trained on first use and cached under ``SCAN/visual_fields/``, keyed by the
  scene model's labels, camera poses, object geometry and the field config, so a rebuilt scene
  model or another config retrains instead of reusing a stale field.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dream2real.errors import UserError

if TYPE_CHECKING:
    from dream2real.perception.model import ObjectModel, SceneModel
    from dream2real.visual.voxel_nerf import VoxelNerfConfig, VoxelRadianceField

POINT_MODELS = ("points", "one_view", "mesh", "nerf")
MESH_SPACING = 0.0015  # metres between mesh samples: finer than a 224-px render's pixel at tabletop range
MESH_MAX_POINTS = 400_000
CACHE_DIR = "visual_fields"
CACHE_VERSION = 1

PointSet = tuple[np.ndarray, np.ndarray]


def mesh_points(obj: ObjectModel, spacing: float = MESH_SPACING, max_points: int = MESH_MAX_POINTS) -> PointSet:
    """An object's coloured TSDF mesh as points on a barycentric lattice in every triangle (its fused
    points if it has no mesh). A lattice, not random samples: random ones leave gaps that a one-pixel
    splat does not close, through which the grey fill and back faces show as speckle."""
    tris = np.asarray(obj.mesh_triangles)
    if tris is None or len(tris) == 0:
        return np.asarray(obj.points, np.float32), np.asarray(obj.colors, np.float32)
    v = np.asarray(obj.mesh_vertices, np.float64)[tris]  # (T, 3 corners, 3)
    c = np.asarray(obj.mesh_colors, np.float64)[tris]
    edge = np.linalg.norm(v - np.roll(v, 1, axis=1), axis=2).max(1)
    n = np.maximum(np.ceil(edge / spacing), 1).astype(int)
    total = ((n + 1) * (n + 2) // 2).sum()
    if total > max_points:  # a coarser lattice for very large surfaces (roughly: n is rounded up)
        n = np.maximum(np.ceil(edge / (spacing * np.sqrt(total / max_points))), 1).astype(int)
    pts, cols = [], []
    for k in np.unique(n):  # triangles of equal subdivision at once
        i, j = np.triu_indices(k + 1)  # i <= j: barycentric (1 - j/k, (j - i)/k, i/k)
        b = np.stack([1 - j / k, (j - i) / k, i / k], 1)
        sel = n == k
        pts.append(np.einsum("kc,tcd->tkd", b, v[sel]).reshape(-1, 3))
        cols.append(np.einsum("kc,tcd->tkd", b, c[sel]).reshape(-1, 3))
    p, col = np.concatenate(pts), np.concatenate(cols)
    # neighbouring triangles share their edges' lattice points: keep one of each (a quarter-spacing grid key)
    key = np.round(p / (spacing / 4)).astype(np.int64)
    key -= key.min(0)
    _, first = np.unique((key[:, 0] << 42) | (key[:, 1] << 21) | key[:, 2], return_index=True)
    first.sort()
    return p[first].astype(np.float32), np.clip(col[first], 0, 1).astype(np.float32)


def _hash(*parts: Any) -> str:
    h = hashlib.sha1()
    for p in parts:
        h.update(np.ascontiguousarray(p).tobytes() if isinstance(p, np.ndarray) else
                 json.dumps(p, sort_keys=True, default=str).encode())
    return h.hexdigest()[:16]


def _notice(msg: str) -> None:
    if os.environ.get("DREAM2REAL_QUIET", "") not in ("1", "true"):
        print(f"note: {msg}", file=sys.stderr, flush=True)


def _support_box(model: SceneModel) -> tuple[np.ndarray, np.ndarray]:
    pts = np.asarray(model.support.points)
    if not len(pts):
        raise UserError("the scene model has no support points to bound its background field")
    return np.percentile(pts, 0.5, axis=0), np.percentile(pts, 99.5, axis=0)


def _background_config(model: SceneModel, overrides: dict[str, Any]) -> VoxelNerfConfig:
    from dream2real.visual.voxel_nerf import background_config

    # 300 steps, not 600: 25.2 dB held-out on the shopping table instead of 25.6, in half the (long) time
    cfg = background_config(**{"steps": 300, **overrides})
    lo, hi = _support_box(model)
    ext = hi - lo + 2 * cfg.margin
    # a large support (a shelf) gets coarser voxels instead of a refusal
    vs = max(cfg.voxel_size or 0.005, float(np.prod(ext) / (0.9 * cfg.max_voxels)) ** (1 / 3))
    return dataclasses.replace(cfg, voxel_size=vs)


def scene_fields(model: SceneModel, ids: list[int], nerf: dict[str, Any] | None = None, cache: bool = True
                 ) -> dict[int, VoxelRadianceField]:
    """voxel-nerf fields of objects ``ids`` (0 = the support), from the cache or trained now.

    ``nerf`` overrides :class:`VoxelNerfConfig` fields of every field (e.g. ``steps``).
    """
    import torch

    from dream2real.scan.format import load_scan
    from dream2real.visual.scene import fit_background_nerf, fit_object_nerf
    from dream2real.visual.voxel_nerf import VoxelNerfConfig, VoxelRadianceField

    nerf = dict(nerf or {})
    try:
        VoxelNerfConfig(**nerf)
    except TypeError as exc:
        raise UserError(f"nerf visual model: {exc}") from None
    root = Path(model.scan_root)
    scan = None
    base = _hash(CACHE_VERSION, model.labels, np.asarray(model.poses, np.float64))
    out: dict[int, VoxelRadianceField] = {}
    for i in ids:
        obj = model.support if i == 0 else model.object(i)
        cfg = _background_config(model, nerf) if i == 0 else VoxelNerfConfig(**nerf)
        key = _hash(base, i, np.asarray(obj.points, np.float32), dataclasses.asdict(cfg))
        path = root / CACHE_DIR / f"{'support' if i == 0 else f'object_{i:03d}'}-{key}.npz"
        if cache and path.is_file():
            try:
                out[i] = VoxelRadianceField.load(path)
                continue
            except (OSError, ValueError, KeyError) as exc:
                _notice(f"cached field {path} unusable ({exc}); retraining")
        if scan is None:
            try:
                scan = load_scan(root)
            except UserError as exc:
                raise UserError(f"visual model 'nerf' trains on the scan's images, which could not be read: "
                                f"{exc}") from None
        t = time.perf_counter()
        _notice(f"training the {obj.name!r} voxel-nerf field (first use of visual model 'nerf'; cached after)")
        threads = torch.get_num_threads()
        # one thread: these small tensors barely scale, extra OpenMP workers spin (4x the time on a loaded
        # 2-core machine), and the field is then the same whatever the machine's core count
        torch.set_num_threads(1)
        try:
            if i == 0:
                field = fit_background_nerf(scan, model.labels, [o.id for o in model.objects], cfg,
                                            bbox=_support_box(model), poses=model.poses)
            else:
                field = fit_object_nerf(model, scan, i, cfg)
        finally:
            torch.set_num_threads(threads)
        _notice(f"{obj.name!r} field trained in {time.perf_counter() - t:.0f} s")
        if cache:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(".tmp.npz")
            field.save(tmp)
            os.replace(tmp, path)  # readers never see a half-written field
        out[i] = field
    return out


def scene_points(model: SceneModel, ids: list[int], visual: str, nerf: dict[str, Any] | None = None,
                 cache: bool = True) -> dict[int, PointSet]:
    """World-frame coloured points of objects ``ids`` (0 = the support) under visual model ``visual``."""
    if visual not in POINT_MODELS:
        raise UserError(f"visual model must be one of {', '.join(POINT_MODELS)}, got {visual!r}")
    objs = {i: model.support if i == 0 else model.object(i) for i in ids}
    if visual == "nerf":
        fields = scene_fields(model, list(ids), nerf, cache)
        return {i: f.bake_points() for i, f in fields.items()}
    out: dict[int, PointSet] = {}
    for i, o in objs.items():
        if visual == "mesh":
            out[i] = mesh_points(o)
        elif visual == "one_view" and o.first_view_points is not None and len(o.first_view_points):
            out[i] = np.asarray(o.first_view_points, np.float32), np.asarray(o.first_view_colors, np.float32)
        else:
            out[i] = np.asarray(o.points, np.float32), np.asarray(o.colors, np.float32)
    return out
