"""Spatial predicates as success regions: relations, supports, orientations and their conjunction.

Each region type here is registered in :data:`dream2real.benchmark.success.REGIONS` (with the
parameters it accepts in ``PARAMS``) and judges the moved object's candidate pose against the
simulator's ground truth, like the original regions in :mod:`dream2real.benchmark.success`.
Directions follow the egocentric convention of :mod:`dream2real.benchmark.frame` (the robot at
-x looking toward +x: left = +y, right = -y, front = -x, behind = +x). Distances are in metres,
angles in degrees.

Shared vocabulary:

- an object's *footprint* is the convex hull of its placed true mesh projected on x-y, and its
  *centre* is its position (the mesh's bounding-box centre);
- two footprints *overlap* when their intersection has an area of at least 1e-5 m²;
- "rests on a surface at height z" is :func:`~dream2real.benchmark.success.rests_on` with the
  ``support_tolerance`` (default 0.015) and ``sink_tolerance`` (default 0.03) parameters, and
  "the surface a reference stands on" is the height of its lowest point.

Every region returns an :class:`~dream2real.benchmark.success.Outcome` whose detail holds the
measured quantities (JSON-able); invalid parameters raise
:class:`~dream2real.benchmark.success.TaskError`.
"""

from __future__ import annotations

import functools
import json
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from dream2real.benchmark.frame import DIRECTIONS
from dream2real.benchmark.success import (
    PARAMS,
    REGIONS,
    Outcome,
    TaskError,
    _bottom,
    _catalogue_kind,
    _level_of,
    footprint,
    gt_object,
    gt_tagged,
    obj_vertices,
    placed_vertices,
    region,
    rests_on,
    support_levels,
)

OVERLAP_AREA = 1e-5  # m²: footprints that share less than this do not overlap
REST = {"support_tolerance", "sink_tolerance"}
VERTICAL = {"up": (0.0, 0.0, 1.0), "down": (0.0, 0.0, -1.0)}
PARTS = {"handle": (1.0, 0.0, 0.0), "opening": (0.0, 0.0, 1.0)}  # the catalogue's conventions


# ---------------------------------------------------------------------------- parameters
def _clean(v: Any) -> Any:
    """``v`` with numpy values made plain (and floats rounded), recursively: JSON-able."""
    if isinstance(v, dict):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, np.ndarray):
        return _clean(v.tolist())
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return round(float(v), 5)
    return v


def _out(ok: bool, **detail: Any) -> Outcome:
    return Outcome(bool(ok), _clean(detail))


def _need(p: dict[str, Any], key: str) -> Any:
    if key not in p or p[key] is None:
        raise TaskError(f"success region {p.get('type')!r} needs {key!r}")
    return p[key]


def _num(p: dict[str, Any], key: str, default: float | None = None, lo: float | None = 0.0,
         hi: float | None = None) -> float:
    v = _need(p, key) if default is None else p.get(key, default)
    try:
        if isinstance(v, bool):
            raise TypeError
        x = float(v)
    except (TypeError, ValueError):
        raise TaskError(f"success region {p.get('type')!r}: {key!r} must be a number, got {v!r}") from None
    if not np.isfinite(x) or (lo is not None and x < lo) or (hi is not None and x > hi):
        bounds = f"in [{lo}, {hi}]" if hi is not None else f">= {lo}"
        raise TaskError(f"success region {p.get('type')!r}: {key!r} must be a finite number {bounds}, got {v!r}")
    return x


def _rest_p(p: dict[str, Any]) -> dict[str, float]:
    return {"support_tolerance": _num(p, "support_tolerance", 0.015),
            "sink_tolerance": _num(p, "sink_tolerance", 0.03)}


def _direction(p: dict[str, Any], key: str = "direction", vertical: bool = False) -> tuple[str, np.ndarray]:
    name = _need(p, key)
    table = {**DIRECTIONS, **VERTICAL} if vertical else DIRECTIONS
    if name not in table:
        raise TaskError(f"success region {p.get('type')!r}: {key!r} must be one of {', '.join(table)}, "
                        f"got {name!r}")
    return str(name), np.asarray(table[name], float)


def _names(p: dict[str, Any], key: str, n_min: int, n_max: int | None = None) -> list[str]:
    v = _need(p, key)
    if (not isinstance(v, (list, tuple)) or not all(isinstance(x, str) for x in v) or len(v) < n_min
            or (n_max is not None and len(v) > n_max) or len(set(v)) != len(v)):
        count = f"exactly {n_min}" if n_max == n_min else f"at least {n_min}"
        raise TaskError(f"success region {p.get('type')!r}: {key!r} must be a list of {count} distinct object "
                        f"names, got {v!r}")
    return list(v)


# ---------------------------------------------------------------------------- geometry
def _angle(u: np.ndarray, v: np.ndarray) -> float:
    """Degrees between two vectors (180 when either is zero: no direction at all)."""
    nu, nv = float(np.linalg.norm(u)), float(np.linalg.norm(v))
    if nu < 1e-9 or nv < 1e-9:
        return 180.0
    return float(np.degrees(np.arccos(np.clip(float(np.dot(u, v)) / (nu * nv), -1.0, 1.0))))


def _point(xy: np.ndarray):
    from shapely.geometry import Point

    return Point(float(xy[0]), float(xy[1]))


def _overlap(a, b) -> float:
    return float(a.intersection(b).area)


@functools.lru_cache(maxsize=64)
def _mesh(shape_json: str) -> tuple[np.ndarray, np.ndarray]:
    from dream2real.sim.assets import generate

    mesh = generate(json.loads(shape_json)).mesh
    return np.asarray(mesh.vertices, float), np.asarray(mesh.faces, int)


def surface_under(o: dict[str, Any], xy: np.ndarray) -> float | None:
    """Height of the highest point of ``o``'s true mesh on the vertical line through ``xy`` (None: misses)."""
    V, F = _mesh(json.dumps(o["shape"], sort_keys=True))
    V = V @ Rotation.from_quat(o["quaternion"]).as_matrix().T + np.asarray(o["position"], float)
    tri = V[F]  # (n, 3, 3)
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    e1, e2, q = b[:, :2] - a[:, :2], c[:, :2] - a[:, :2], np.asarray(xy, float)[:2] - a[:, :2]
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    ok = np.abs(det) > 1e-12  # skip triangles seen edge-on from above
    det = np.where(ok, det, 1.0)
    u = (q[:, 0] * e2[:, 1] - q[:, 1] * e2[:, 0]) / det
    v = (e1[:, 0] * q[:, 1] - e1[:, 1] * q[:, 0]) / det
    hit = ok & (u >= -1e-9) & (v >= -1e-9) & (u + v <= 1 + 1e-9)
    if not hit.any():
        return None
    z = a[:, 2] + u * (b[:, 2] - a[:, 2]) + v * (c[:, 2] - a[:, 2])
    return float(z[hit].max())


class _Moved:
    """The moved object at its candidate pose: placed vertices, footprint, lowest point, centre."""

    def __init__(self, gt: dict[str, Any], movable: str, pos: np.ndarray, quat: np.ndarray) -> None:
        self.obj = gt_object(gt, movable)
        self.vertices = placed_vertices(self.obj["shape"], pos, quat)
        self.fp = footprint(self.vertices)
        self.bottom = float(self.vertices[:, 2].min())
        self.xy = np.asarray(pos[:2], float)
        self.rotation = Rotation.from_quat(quat).as_matrix()


def _ref(gt: dict[str, Any], p: dict[str, Any], key: str = "reference") -> dict[str, Any]:
    name = _need(p, key)
    if not isinstance(name, str):
        raise TaskError(f"success region {p.get('type')!r}: {key!r} must be an object name, got {name!r}")
    return gt_object(gt, name)


def _others(gt: dict[str, Any], names: list[str], movable: str, p: dict[str, Any]) -> list[dict[str, Any]]:
    if movable in names:
        raise TaskError(f"success region {p.get('type')!r}: the moved object {movable!r} cannot be its own reference")
    return [gt_object(gt, n) for n in names]


def _reference(gt: dict[str, Any], p: dict[str, Any], movable: str) -> dict[str, Any]:
    return _others(gt, [_ref(gt, p)["name"]], movable, p)[0]


# ---------------------------------------------------------------------------- directional relations
def _directional(name: str, word: str) -> None:
    d = np.asarray(DIRECTIONS[word], float)

    def fn(p: dict[str, Any], gt: dict[str, Any], movable: str, pos: np.ndarray, quat: np.ndarray) -> Outcome:
        ref = _reference(gt, p, movable)
        max_gap, max_angle = _num(p, "max_gap", 0.15), _num(p, "max_angle_deg", 45.0, 0.0, 180.0)
        rp = _rest_p(p)
        m = _Moved(gt, movable, pos, quat)
        fp_r = footprint(obj_vertices(ref))
        overlap = _overlap(m.fp, fp_r)
        gap = float(m.fp.distance(fp_r))
        angle = _angle(m.xy - np.asarray(ref["position"][:2], float), d)
        surface = _bottom(ref)
        on_surface = rests_on(m.bottom, surface, rp)
        ok = overlap < OVERLAP_AREA and gap <= max_gap and angle <= max_angle and on_surface
        return _out(ok, direction=word, overlap_area=overlap, overlapping=overlap >= OVERLAP_AREA, gap=gap,
                    angle_deg=angle, bottom_z=m.bottom, surface_z=surface, on_surface=on_surface)

    fn.__name__ = f"_{name}"
    fn.__doc__ = (f"``{name}``: the object is {word.replace('front', 'in front of')} of ``reference`` "
                  f"(direction {tuple(DIRECTIONS[word])} in x-y, see :mod:`dream2real.benchmark.frame`).\n\n"
                  "Its footprint does not overlap the reference's, the gap between the footprints is at most "
                  "``max_gap`` (0.15), the direction from the reference's centre to its centre is within "
                  "``max_angle_deg`` (45) of the relation's direction, and it rests on the surface the reference "
                  "stands on.")
    region(name, {"reference", "max_gap", "max_angle_deg"} | REST)(fn)


for _name, _word in (("left_of", "left"), ("right_of", "right"), ("in_front_of", "front"), ("behind", "behind")):
    _directional(_name, _word)


# ---------------------------------------------------------------------------- on top of
@region("on_top_of", {"reference"} | REST)
def _on_top_of(p: dict[str, Any], gt: dict[str, Any], movable: str, pos: np.ndarray, quat: np.ndarray) -> Outcome:
    """``on_top_of``: the object stands on ``reference``.

    Its centre (x-y) is inside the reference's footprint and its lowest point rests on the
    reference's top (the highest point of its placed mesh); for a reference whose catalogue kind
    has an ``interior`` (a plate, a bowl, a box) resting on the reference's own surface right
    under the object's centre (its floor) counts as well.
    """
    ref = _reference(gt, p, movable)
    rp = _rest_p(p)
    m = _Moved(gt, movable, pos, quat)
    rv = obj_vertices(ref)
    top = float(rv[:, 2].max())
    inside = bool(footprint(rv).contains(_point(m.xy)))
    on_top = rests_on(m.bottom, top, rp)
    cat = _catalogue_kind(ref["shape"].get("type"))
    floor = surface_under(ref, m.xy) if cat is not None and cat.interior is not None else None
    on_floor = floor is not None and rests_on(m.bottom, floor, rp)
    return _out(inside and (on_top or on_floor), centre_inside=inside, bottom_z=m.bottom, top_z=top,
                on_top=on_top, floor_z=floor, on_floor=on_floor)


# ---------------------------------------------------------------------------- between / centre of
@region("between", {"references", "lateral_tolerance", "t_min", "t_max"} | REST)
def _between(p: dict[str, Any], gt: dict[str, Any], movable: str, pos: np.ndarray, quat: np.ndarray) -> Outcome:
    """``between``: the object is between the two ``references`` [a, b].

    Its centre projects onto the segment from a's centre to b's at a parameter t in
    [``t_min``, ``t_max``] (0.2, 0.8), at most ``lateral_tolerance`` (0.05) from the segment;
    its footprint overlaps neither reference's, and it rests on the surface both stand on.
    """
    refs = _others(gt, _names(p, "references", 2, 2), movable, p)
    lat_tol = _num(p, "lateral_tolerance", 0.05)
    t_min, t_max = _num(p, "t_min", 0.2, 0.0, 1.0), _num(p, "t_max", 0.8, 0.0, 1.0)
    if t_min > t_max:
        raise TaskError(f"success region 'between': t_min {t_min} is above t_max {t_max}")
    rp = _rest_p(p)
    m = _Moved(gt, movable, pos, quat)
    a, b = (np.asarray(o["position"][:2], float) for o in refs)
    seg = b - a
    length = float(np.linalg.norm(seg))
    if length < 1e-6:
        raise TaskError("success region 'between': its two references stand at the same place")
    rel = m.xy - a
    t = float(rel @ seg) / length**2
    lateral = abs(float(seg[0] * rel[1] - seg[1] * rel[0])) / length
    overlaps = [_overlap(m.fp, footprint(obj_vertices(o))) for o in refs]
    surfaces = [_bottom(o) for o in refs]
    on_surface = all(rests_on(m.bottom, s, rp) for s in surfaces)
    ok = t_min <= t <= t_max and lateral <= lat_tol and max(overlaps) < OVERLAP_AREA and on_surface
    return _out(ok, t=t, lateral=lateral, overlap_areas=overlaps, overlapping=max(overlaps) >= OVERLAP_AREA,
                bottom_z=m.bottom, surface_z=surfaces, on_surface=on_surface)


@region("centre_of", {"references", "tolerance"} | REST)
def _centre_of(p: dict[str, Any], gt: dict[str, Any], movable: str, pos: np.ndarray, quat: np.ndarray) -> Outcome:
    """``centre_of``: the object is in the middle of the (at least 3) ``references``.

    Its centre is within max(``tolerance`` (0.05), a quarter of the references' mean distance to
    their centroid) of the centroid of the references' centres (x-y); its footprint overlaps no
    reference's, and it rests on the surface they stand on.
    """
    refs = _others(gt, _names(p, "references", 3), movable, p)
    tol = _num(p, "tolerance", 0.05)
    rp = _rest_p(p)
    m = _Moved(gt, movable, pos, quat)
    pts = np.array([o["position"][:2] for o in refs], float)
    centroid = pts.mean(0)
    radius = max(tol, 0.25 * float(np.linalg.norm(pts - centroid, axis=1).mean()))
    dist = float(np.linalg.norm(m.xy - centroid))
    overlaps = [_overlap(m.fp, footprint(obj_vertices(o))) for o in refs]
    surfaces = [_bottom(o) for o in refs]
    on_surface = all(rests_on(m.bottom, s, rp) for s in surfaces)
    ok = dist <= radius and max(overlaps) < OVERLAP_AREA and on_surface
    return _out(ok, centroid=centroid, distance=dist, allowed_distance=radius, overlap_areas=overlaps,
                overlapping=max(overlaps) >= OVERLAP_AREA, bottom_z=m.bottom, surface_z=surfaces,
                on_surface=on_surface)


# ---------------------------------------------------------------------------- near / next to / away from
def _near(p: dict[str, Any], gt: dict[str, Any], movable: str, pos: np.ndarray, quat: np.ndarray,
          default: float) -> Outcome:
    ref = _reference(gt, p, movable)
    max_d = _num(p, "max_distance", default)
    rp = _rest_p(p)
    m = _Moved(gt, movable, pos, quat)
    fp_r = footprint(obj_vertices(ref))
    overlap = _overlap(m.fp, fp_r)
    gap = float(m.fp.distance(fp_r))
    surface = _bottom(ref)
    on_surface = rests_on(m.bottom, surface, rp)
    ok = overlap < OVERLAP_AREA and gap <= max_d and on_surface
    return _out(ok, gap=gap, max_distance=max_d, overlap_area=overlap, overlapping=overlap >= OVERLAP_AREA,
                bottom_z=m.bottom, surface_z=surface, on_surface=on_surface)


@region("near", {"reference", "max_distance"} | REST)
def _near_region(p: dict[str, Any], gt: dict[str, Any], movable: str, pos: np.ndarray, quat: np.ndarray) -> Outcome:
    """``near``: the footprints are at most ``max_distance`` (0.10) apart and do not overlap, and the
    object rests on the surface ``reference`` stands on."""
    return _near(p, gt, movable, pos, quat, 0.10)


@region("next_to", {"reference", "max_distance"} | REST)
def _next_to(p: dict[str, Any], gt: dict[str, Any], movable: str, pos: np.ndarray, quat: np.ndarray) -> Outcome:
    """``next_to``: ``near`` with ``max_distance`` 0.08 by default."""
    return _near(p, gt, movable, pos, quat, 0.08)


@region("away_from", {"reference", "min_distance"} | REST)
def _away_from(p: dict[str, Any], gt: dict[str, Any], movable: str, pos: np.ndarray, quat: np.ndarray) -> Outcome:
    """``away_from``: the object's centre is at least ``min_distance`` (0.25) from ``reference``'s footprint
    (x-y), and the object rests on the table (z = ``table_height``, 0) or on the surface the reference
    stands on."""
    ref = _reference(gt, p, movable)
    min_d = _num(p, "min_distance", 0.25)
    rp = _rest_p(p)
    m = _Moved(gt, movable, pos, quat)
    dist = float(footprint(obj_vertices(ref)).distance(_point(m.xy)))
    table = float(gt.get("table_height", 0.0))
    surface = _bottom(ref)
    on_table, on_ref_surface = rests_on(m.bottom, table, rp), rests_on(m.bottom, surface, rp)
    ok = dist >= min_d and (on_table or on_ref_surface)
    return _out(ok, distance=dist, min_distance=min_d, bottom_z=m.bottom, on_table=on_table,
                reference_surface_z=surface, on_reference_surface=on_ref_surface)


# ---------------------------------------------------------------------------- offset / displaced
@region("offset", {"reference", "direction", "distance", "tolerance", "lateral_tolerance"} | REST)
def _offset(p: dict[str, Any], gt: dict[str, Any], movable: str, pos: np.ndarray, quat: np.ndarray) -> Outcome:
    """``offset``: the object is ``distance`` from ``reference`` toward ``direction`` (left/right/front/behind).

    The gap between the footprints along the direction (the least of the object's hull projected
    on it less the most of the reference's) equals ``distance`` within ``tolerance`` (0.03); the
    object's centre is at most ``lateral_tolerance`` (0.05) plus half the reference's lateral extent
    off the reference's centre across the direction; and it rests on the surface the reference
    stands on.
    """
    ref = _reference(gt, p, movable)
    word, d = _direction(p)
    dist, tol = _num(p, "distance"), _num(p, "tolerance", 0.03)
    lat_tol = _num(p, "lateral_tolerance", 0.05)
    rp = _rest_p(p)
    m = _Moved(gt, movable, pos, quat)
    rv = obj_vertices(ref)[:, :2]
    side = np.array([-d[1], d[0]])
    gap = float((m.vertices[:, :2] @ d).min() - (rv @ d).max())
    lat_r = rv @ side
    half_extent = float(lat_r.max() - lat_r.min()) / 2
    lateral = abs(float((m.xy - np.asarray(ref["position"][:2], float)) @ side))
    surface = _bottom(ref)
    on_surface = rests_on(m.bottom, surface, rp)
    ok = abs(gap - dist) <= tol and lateral <= lat_tol + half_extent and on_surface
    return _out(ok, direction=word, gap=gap, gap_error=gap - dist, lateral=lateral,
                allowed_lateral=lat_tol + half_extent, bottom_z=m.bottom, surface_z=surface, on_surface=on_surface)


@region("displaced", {"direction", "distance", "start", "start_bottom", "tolerance"} | REST)
def _displaced(p: dict[str, Any], gt: dict[str, Any], movable: str, pos: np.ndarray, quat: np.ndarray) -> Outcome:
    """``displaced``: the object moved ``distance`` toward ``direction`` from where it started.

    ``start`` is the object's start position [x, y, z] and ``start_bottom`` its lowest point there
    (both written by the instruction generator; ``start_bottom`` defaults to the lowest point of the
    object at ``start`` in its ground-truth orientation). The centre's x-y error from ``start`` +
    ``distance`` * direction is at most ``tolerance`` (0.03), and the object rests on the surface it
    started on (its lowest point is at ``start_bottom``).
    """
    word, d = _direction(p)
    dist, tol = _num(p, "distance"), _num(p, "tolerance", 0.03)
    start = _need(p, "start")
    try:
        start_arr = np.asarray(start, float).reshape(-1)
    except (TypeError, ValueError):
        start_arr = np.array([np.nan])
    if start_arr.size != 3 or not np.all(np.isfinite(start_arr)):
        raise TaskError(f"success region 'displaced': 'start' must be a position [x, y, z], got {start!r}")
    rp = _rest_p(p)
    m = _Moved(gt, movable, pos, quat)
    if "start_bottom" in p:
        start_bottom = _num(p, "start_bottom", lo=None)
    else:
        start_bottom = float(placed_vertices(m.obj["shape"], start_arr, np.asarray(m.obj["quaternion"]))[:, 2].min())
    target = start_arr[:2] + dist * d
    error = float(np.linalg.norm(m.xy - target))
    moved = float((m.xy - start_arr[:2]) @ d)
    on_surface = rests_on(m.bottom, start_bottom, rp)
    return _out(error <= tol and on_surface, direction=word, target=target, error=error, moved_along=moved,
                bottom_z=m.bottom, start_bottom_z=start_bottom, on_surface=on_surface)


# ---------------------------------------------------------------------------- on a support
def _is_furniture(o: dict[str, Any]) -> bool:
    if "furniture" in o.get("tags", []):
        return True
    cat = _catalogue_kind(o["shape"].get("type"))
    return cat is not None and "furniture" in cat.roles


@region("on_support", {"support", "level"} | REST)
def _on_support(p: dict[str, Any], gt: dict[str, Any], movable: str, pos: np.ndarray, quat: np.ndarray) -> Outcome:
    """``on_support``: the object stands on level ``level`` of ``support`` (an object name, or "table").

    For an object: the object rests on that level of its ``support_levels`` (``level`` counts from
    the bottom, -1 is the top; left out, any level) with its centre inside the level's polygon.
    For "table" (``level`` ignored): its lowest point rests on the table top (``table_height``, 0)
    and its centre is over no furniture's footprint (an object whose catalogue kind has the role
    "furniture", or tagged "furniture").
    """
    support = _need(p, "support")
    if not isinstance(support, str):
        raise TaskError(f"success region 'on_support': 'support' must be an object name or 'table', got {support!r}")
    rp = _rest_p(p)
    m = _Moved(gt, movable, pos, quat)
    if support == "table":
        table = float(gt.get("table_height", 0.0))
        on_table = rests_on(m.bottom, table, rp)
        under = [o["name"] for o in gt["objects"] if o["name"] != movable and _is_furniture(o)
                 and footprint(obj_vertices(o)).contains(_point(m.xy))]
        return _out(on_table and not under, support="table", bottom_z=m.bottom, table_z=table, on_table=on_table,
                    over_furniture=under)
    if support == movable:
        raise TaskError(f"success region 'on_support': the moved object {movable!r} cannot be its own support")
    levels = support_levels(gt_object(gt, support))
    found = _level_of(levels, m.bottom, m.xy, rp)
    detail: dict[str, Any] = {"support": support, "bottom_z": m.bottom, "levels": len(levels), "found_level": found}
    level = p.get("level")
    if level is None:
        return _out(found is not None, **detail)
    if isinstance(level, bool) or not isinstance(level, (int, np.integer)) or not -len(levels) <= level < len(levels):
        raise TaskError(f"success region 'on_support': 'level' must be an integer index in "
                        f"[{-len(levels)}, {len(levels) - 1}] for {support!r} ({len(levels)} levels), got {level!r}")
    idx = int(level) % len(levels)
    z, poly = levels[idx]
    on_level = rests_on(m.bottom, z, rp)
    in_poly = bool(poly.contains(_point(m.xy)))
    return _out(on_level and in_poly, **detail, level=idx, level_z=z, on_level=on_level, centre_in_level=in_poly)


# ---------------------------------------------------------------------------- orientation
def _tilt(p: dict[str, Any]) -> float:
    return _num(p, "max_tilt_deg", 15.0, 0.0, 180.0)


def _axis_angle(quat: np.ndarray) -> float:
    """Degrees between the object's local +z axis, rotated into the world, and world +z."""
    axis = Rotation.from_quat(quat).as_matrix()[:, 2]
    return float(np.degrees(np.arccos(np.clip(axis[2], -1.0, 1.0))))


@region("upright", {"max_tilt_deg"})
def _upright(p: dict[str, Any], gt: dict[str, Any], movable: str, pos: np.ndarray, quat: np.ndarray) -> Outcome:
    """``upright``: the object's local +z axis (base to top) is within ``max_tilt_deg`` (15) of world +z."""
    tol, angle = _tilt(p), _axis_angle(quat)
    return _out(angle <= tol, tilt_deg=angle, deviation_deg=angle)


@region("upside_down", {"max_tilt_deg"})
def _upside_down(p: dict[str, Any], gt: dict[str, Any], movable: str, pos: np.ndarray, quat: np.ndarray) -> Outcome:
    """``upside_down``: the object's local +z axis is within ``max_tilt_deg`` (15) of world -z."""
    tol, angle = _tilt(p), _axis_angle(quat)
    return _out(180.0 - angle <= tol, tilt_deg=angle, deviation_deg=180.0 - angle)


@region("on_side", {"max_tilt_deg"})
def _on_side(p: dict[str, Any], gt: dict[str, Any], movable: str, pos: np.ndarray, quat: np.ndarray) -> Outcome:
    """``on_side``: the object's local +z axis is within ``max_tilt_deg`` (15) of the horizontal plane."""
    tol, angle = _tilt(p), _axis_angle(quat)
    return _out(abs(90.0 - angle) <= tol, tilt_deg=angle, deviation_deg=abs(90.0 - angle))


@region("flat", {"max_tilt_deg"})
def _flat(p: dict[str, Any], gt: dict[str, Any], movable: str, pos: np.ndarray, quat: np.ndarray) -> Outcome:
    """``flat``: the local axis of the object's smallest extent (``size``) is within ``max_tilt_deg`` (15) of
    vertical, either way up (a book or a brick lying on its largest face)."""
    tol = _tilt(p)
    size = np.asarray(gt_object(gt, movable)["size"], float)
    R = Rotation.from_quat(quat).as_matrix()
    axes = [i for i in range(3) if size[i] <= size.min() * (1 + 1e-6) + 1e-12]  # ties: any thinnest axis
    angles = [float(np.degrees(np.arccos(np.clip(abs(R[2, i]), 0.0, 1.0)))) for i in axes]
    k = int(np.argmin(angles))
    return _out(angles[k] <= tol, thin_axis=axes[k], deviation_deg=angles[k])


@region("facing", {"part", "direction", "max_angle_deg"})
def _facing(p: dict[str, Any], gt: dict[str, Any], movable: str, pos: np.ndarray, quat: np.ndarray) -> Outcome:
    """``facing``: the object's ``part`` ("handle": local +x, "opening": local +z) points toward ``direction``.

    ``direction`` is left/right/front/behind (the part's world axis projected on x-y must have a
    norm above 0.5 and be within ``max_angle_deg`` (30) of the direction) or up/down (the axis
    itself within the angle of world +z / -z).
    """
    part = _need(p, "part")
    if part not in PARTS:
        raise TaskError(f"success region 'facing': 'part' must be one of {', '.join(PARTS)}, got {part!r}")
    word, d = _direction(p, vertical=True)
    tol = _num(p, "max_angle_deg", 30.0, 0.0, 180.0)
    axis = Rotation.from_quat(quat).as_matrix() @ np.asarray(PARTS[part], float)
    if word in VERTICAL:
        angle = _angle(axis, d)
        return _out(angle <= tol, part=part, direction=word, axis=axis, angle_deg=angle)
    horizontal = float(np.linalg.norm(axis[:2]))
    angle = _angle(axis[:2], d)
    return _out(horizontal > 0.5 and angle <= tol, part=part, direction=word, axis=axis, horizontal_norm=horizontal,
                angle_deg=angle)


# ---------------------------------------------------------------------------- conjunction
def check_subpredicates(p: dict[str, Any]) -> list[dict[str, Any]]:
    """The sub-predicates of an ``all`` region, each checked to be a known type with known parameters."""
    subs = _need(p, "predicates")
    if not isinstance(subs, list) or not subs:
        raise TaskError(f"success region 'all': 'predicates' must be a non-empty list, got {subs!r}")
    for i, s in enumerate(subs):
        if not isinstance(s, dict) or s.get("type") not in PARAMS or s.get("type") not in REGIONS:
            t = s.get("type") if isinstance(s, dict) else s
            raise TaskError(f"success region 'all': predicates[{i}] has unknown type {t!r}; "
                            f"use one of {', '.join(sorted(PARAMS))}")
        bad = set(s) - PARAMS[s["type"]]
        if bad:
            raise TaskError(f"success region 'all': predicates[{i}] ({s['type']!r}) has no parameter(s) "
                            f"{sorted(bad)}; allowed: {sorted(PARAMS[s['type']] - {'type'})}")
        if s["type"] == "all":
            check_subpredicates(s)
    return subs


@region("all", {"predicates"})
def _all(p: dict[str, Any], gt: dict[str, Any], movable: str, pos: np.ndarray, quat: np.ndarray) -> Outcome:
    """``all``: every region in ``predicates`` (a list of ``{type: ..., ...}`` mappings) holds.

    The detail holds each sub-result under ``"<index>:<type>"``.
    """
    subs = check_subpredicates(p)
    results = {f"{i}:{s['type']}": REGIONS.get(s["type"])(s, gt, movable, pos, quat) for i, s in enumerate(subs)}
    return _out(all(r.success for r in results.values()), **{k: r.to_dict() for k, r in results.items()})


# ---------------------------------------------------------------------------- extend a line
@region("extend_line", {"tag", "line_tolerance", "spacing_tolerance"} | REST)
def _extend_line(p: dict[str, Any], gt: dict[str, Any], movable: str, pos: np.ndarray, quat: np.ndarray) -> Outcome:
    """``extend_line``: the object continues the line of the objects tagged ``tag`` (the moved one aside).

    The members must lie within ``line_tolerance`` (0.02) of their fitted line (else the task does
    not fit the scene). The object's centre is within ``line_tolerance`` of that line, beyond one
    end by the members' spacing (median gap) times 1 ± ``spacing_tolerance`` (0.5), and the object
    rests on the surface the members stand on.
    """
    tag = _need(p, "tag")
    line_tol = _num(p, "line_tolerance", 0.02)
    sp_tol = _num(p, "spacing_tolerance", 0.5, 0.0, 1.0)
    rp = _rest_p(p)
    members = [o for o in gt_tagged(gt, tag) if o["name"] != movable]
    if len(members) < 2:
        raise TaskError(f"success region 'extend_line': fewer than two objects other than {movable!r} "
                        f"are tagged {tag!r}")
    pts = np.array([o["position"][:2] for o in members], float)
    centre = pts.mean(0)
    u = np.linalg.svd(pts - centre)[2][0]
    normal = np.array([-u[1], u[0]])
    s = np.sort((pts - centre) @ u)
    spacing = float(np.median(np.diff(s)))
    members_off = float(np.abs((pts - centre) @ normal).max())
    if spacing < 1e-6 or members_off > line_tol:
        raise TaskError(f"success region 'extend_line': the objects tagged {tag!r} do not form a line "
                        f"(off it by up to {members_off * 100:.1f} cm, spacing {spacing * 100:.1f} cm)")
    m = _Moved(gt, movable, pos, quat)
    sq = float((m.xy - centre) @ u)
    off_line = abs(float((m.xy - centre) @ normal))
    beyond = max(s[0] - sq, sq - s[-1])
    surfaces = [_bottom(o) for o in members]
    on_surface = all(rests_on(m.bottom, z, rp) for z in surfaces)
    ok = (off_line <= line_tol and spacing * (1 - sp_tol) <= beyond <= spacing * (1 + sp_tol) and on_surface)
    return _out(ok, off_line=off_line, beyond_end=beyond, spacing=spacing, members_off_line=members_off,
                bottom_z=m.bottom, surface_z=surfaces, on_surface=on_surface)

