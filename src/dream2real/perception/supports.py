"""Support levels: the horizontal, upward-facing surfaces of an object that something could stand on.

A shelf's boards, a cabinet's levels and top, a tray's floor, a box's lid: found from the fused surface
points alone (no labels), so "the top shelf" or "the bottom level of the cabinet" can be grounded in any
scene. A level is a height where many points face up over an area, with free space right above them
(a vertical panel's points have more of the panel above; a board's top face does not).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CELL = 0.01  # metres: the x-y raster the area is counted on
MIN_AREA = 0.008  # square metres: smaller flat patches (a rim, a handle's top) are not somewhere to stand
UP_NORMAL = 0.85  # a point faces up when its normal's z is above this


@dataclass(frozen=True)
class Level:
    z: float  # height of the surface (world z, metres)
    hull: np.ndarray  # (M, 2) counter-clockwise convex hull of the surface in x-y
    area: float  # square metres of occupied cells
    covered: bool = False  # another level of the same furniture lies above it (a shelf board, not the top)

    @property
    def centre(self) -> np.ndarray:
        return self.hull.mean(0)

    def to_dict(self) -> dict:
        lo, hi = self.hull.min(0), self.hull.max(0)
        return {"z": round(self.z, 4), "area": round(self.area, 4), "covered": self.covered,
                "bounds": [round(float(v), 4) for v in (*lo, *hi)]}

    def contains(self, xy: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """(N,) whether points (N, 2) lie inside the hull grown by ``margin`` (on the inner side of every edge
        line of the counter-clockwise hull, moved out by the margin)."""
        p = np.atleast_2d(np.asarray(xy, float))
        a, b = self.hull, np.roll(self.hull, -1, axis=0)
        e = b - a
        n = np.linalg.norm(e, axis=1)
        keep = n > 1e-12
        a, e, n = a[keep], e[keep], n[keep]
        side = (e[None, :, 0] * (p[:, None, 1] - a[None, :, 1]) - e[None, :, 1] * (p[:, None, 0] - a[None, :, 0])) / n
        return np.all(side >= -margin, axis=1)


def support_levels(points: np.ndarray, normals: np.ndarray | None, floor: float = 0.0,
                   bin_size: float = 0.006, min_area: float = MIN_AREA) -> list[Level]:
    """The object's levels, lowest first (heights within ``bin_size`` x 2 merge; none at the ``floor``)."""
    from scipy.spatial import ConvexHull, QhullError

    P = np.asarray(points, np.float64)
    if len(P) < 20:
        return []
    up = np.ones(len(P), bool) if normals is None or len(normals) != len(P) else \
        np.asarray(normals, np.float64)[:, 2] > UP_NORMAL
    if up.sum() < 10:
        return []
    z = P[:, 2]
    zb = np.floor((z - z.min()) / bin_size).astype(np.int64)
    counts = np.bincount(zb[up], minlength=int(zb.max()) + 1)
    # candidate heights: local peaks of the up-facing points' histogram
    peaks = [k for k in range(len(counts)) if counts[k] >= 15 and counts[k] == counts[max(0, k - 2):k + 3].max()]
    cells = np.floor(P[:, :2] / CELL).astype(np.int64)
    code = (cells[:, 0] - cells[:, 0].min()) * 100_003 + (cells[:, 1] - cells[:, 1].min())
    out: list[Level] = []
    for k in peaks:
        band = up & (np.abs(zb - k) <= 1)
        zk = float(np.median(z[band]))
        if zk - floor < 0.01:  # the part resting on the table is no level of the object
            continue
        above = (z > zk + 0.01) & (z < zk + 0.04)  # free space right above a level
        keep = ~np.isin(code[band], code[above])
        pts = P[band][keep][:, :2]
        # each connected patch of the raster is a surface of its own (a board, a lid), not one hull over all
        for patch in _patches(pts):
            area = len(np.unique(np.floor(patch / CELL).astype(np.int64), axis=0)) * CELL * CELL
            if area < min_area or len(patch) < 10:
                continue
            try:
                hull = patch[ConvexHull(patch).vertices]
            except (QhullError, ValueError):
                continue
            out.append(Level(zk, hull, area))
    out.sort(key=lambda lv: lv.z)
    merged: list[Level] = []
    for lv in out:  # a face found at two neighbouring peaks: keep the larger
        same = [m for m in merged if abs(lv.z - m.z) < 2 * bin_size and _overlaps(lv, m)]
        if same:
            if lv.area > same[0].area:
                merged[merged.index(same[0])] = lv
            continue
        merged.append(lv)
    out = merged
    return out


def _patches(xy: np.ndarray) -> list[np.ndarray]:
    """The points split into 8-connected patches of the CELL raster."""
    from scipy import ndimage

    if not len(xy):
        return []
    cells = np.floor(xy / CELL).astype(np.int64)
    lo = cells.min(0)
    idx = cells - lo
    grid = np.zeros(idx.max(0) + 1, bool)
    grid[idx[:, 0], idx[:, 1]] = True
    lab, n = ndimage.label(grid, structure=np.ones((3, 3)))
    which = lab[idx[:, 0], idx[:, 1]]
    return [xy[which == k] for k in range(1, n + 1)]


def _overlaps(a: Level, b: Level) -> bool:
    alo, ahi, blo, bhi = a.hull.min(0), a.hull.max(0), b.hull.min(0), b.hull.max(0)
    return bool(np.all(np.minimum(ahi, bhi) > np.maximum(alo, blo)))


def mark_covered(levels: list[Level], overlap: float = 0.1) -> list[Level]:
    """The levels with ``covered`` set where a higher one overlaps at least ``overlap`` of their x-y box (a
    shelf's top is often seen only at its front edge, from below its height)."""
    out = []
    for i, lv in enumerate(levels):
        lo, hi = lv.hull.min(0), lv.hull.max(0)
        area = float(np.prod(np.maximum(hi - lo, 1e-9)))
        cov = False
        for other in levels[i + 1:]:
            if other.z - lv.z < 0.03:
                continue
            olo, ohi = other.hull.min(0), other.hull.max(0)
            inter = np.maximum(np.minimum(hi, ohi) - np.maximum(lo, olo), 0.0)
            cov = cov or float(np.prod(inter)) >= overlap * area
        out.append(Level(lv.z, lv.hull, lv.area, cov))
    return out


def scene_levels(model) -> dict[int, list[Level]]:
    """Per object id: the levels it offers, lowest first: its own (a box's lid, a tray's floor) and, for
    furniture segmented into the background (a shelf's boards), the background's raised levels under its
    footprint. Deterministic, so the language and imagination stages see the same levels."""
    cache = model.__dict__.get("_levels_cache")  # computed once per scene model
    if cache is not None:
        return cache
    from dream2real.perception.model import support_height

    floor = support_height(model)
    bg = _background_levels(model)
    out: dict[int, list[Level]] = {}
    for o in model.objects:
        own = support_levels(o.points, o.normals, floor) if len(o.points) else []
        xy = np.asarray(o.centroid[:2], float)
        under = [lv for lv in bg if bool(lv.contains(xy[None], 0.02)[0]) and lv.z <= float(o.points[:, 2].min()) + 0.01]
        levels = sorted(own + under, key=lambda lv: lv.z)
        merged: list[Level] = []
        for lv in levels:
            if merged and lv.z - merged[-1].z < 0.012:
                if lv.area > merged[-1].area:
                    merged[-1] = lv
                continue
            merged.append(lv)
        out[o.id] = mark_covered(merged)
    model.__dict__["_levels_cache"] = out
    return out


def _background_levels(model) -> list[Level]:
    cache = model.__dict__.get("_bg_levels_cache")
    if cache is None:
        from dream2real.perception.model import support_height

        floor = support_height(model)
        sup = model.support
        cache = support_levels(sup.points, sup.normals, floor) if len(sup.points) else []
        model.__dict__["_bg_levels_cache"] = cache
    return cache


def _box_overlap(a: Level, b: Level) -> float:
    """Overlap of two levels' x-y boxes as a share of the smaller box."""
    alo, ahi, blo, bhi = a.hull.min(0), a.hull.max(0), b.hull.min(0), b.hull.max(0)
    inter = float(np.prod(np.maximum(np.minimum(ahi, bhi) - np.maximum(alo, blo), 0.0)))
    small = min(float(np.prod(np.maximum(ahi - alo, 1e-9))), float(np.prod(np.maximum(bhi - blo, 1e-9))))
    return inter / small


def furniture_levels(model, overlap: float = 0.5) -> dict[int, list[Level]]:
    """Per object id: every level of the piece of furniture its levels belong to, lowest first.

    Furniture is mostly segmented into the background, and what perception keeps of it as objects are pieces
    (a side panel, a board's edge) that each see some of its levels: the ones under them
    (:func:`scene_levels`). Named as furniture ("the top shelf"), such a piece stands for the whole unit:
    its levels are extended by every background level whose x-y box overlaps, by at least ``overlap`` of the
    smaller box, a level already in the set (boards stacked over one footprint), until none is added.
    """
    cache = model.__dict__.get("_furniture_cache")
    if cache is not None:
        return cache
    bg = _background_levels(model)
    out: dict[int, list[Level]] = {}
    for oid, levels in scene_levels(model).items():
        stack = list(levels)
        grown = True
        while grown:
            grown = False
            for lv in bg:
                if any(abs(lv.z - m.z) < 0.012 for m in stack):
                    continue
                if any(_box_overlap(lv, m) >= overlap for m in stack):
                    stack.append(lv)
                    grown = True
        stack.sort(key=lambda lv: lv.z)
        out[oid] = mark_covered(stack) if len(stack) > len(levels) else levels
    model.__dict__["_furniture_cache"] = out
    return out


def object_base(model, obj) -> float | None:
    """World z of the object's lowest point: its solid's (the carved underside, which observed points stop short
    of), but not below a surface it stands on (the carving cannot see under it, into a shelf's board)."""
    from dream2real.perception.model import solid_points

    if not len(obj.points):
        return None
    seen = float(obj.points[:, 2].min())
    under = [v.z for v in scene_levels(model).get(obj.id, []) if v.z <= seen + 0.005]
    return max(float(solid_points(obj)[:, 2].min()), max(under, default=-np.inf))
