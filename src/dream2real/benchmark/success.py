"""Ground-truth success regions in 3D, computed from the simulator's ``scene.json``.

Every check takes the scan's ground truth (the privileged record of where the
simulator put each object) and the movable object's *predicted true pose*: its
true scanned pose moved by the method's goal transform. Nothing here reads the
method's own scene model, so a method cannot pass by fooling itself.

Region types (``REGIONS``; the ``success:`` mapping of a task file names one and
its parameters, in metres and degrees):

- ``inside``: the object's centre lies in the container's interior (round bowls:
  inner radius at the rim; boxes/baskets: inner walls), between its floor and rim.
- ``beside``: the centre is outside the reference's footprint, ``min_distance`` to
  ``max_distance`` from it horizontally, and the object rests on the same surface.
- ``pattern_gap``: the centre is within ``tolerance`` (x-y) of the missing lattice
  position of a pattern, found by fitting the pattern's template to the remaining
  pattern members, and at the members' height.
- ``upright_on``: the object's axis is within ``max_tilt_deg`` of vertical (cap up),
  it rests on a level of ``support``, and it satisfies ``relation``: ``row``,
  ``in_front_of`` or ``near`` (or ``none``).
"""

from __future__ import annotations

import functools
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from dream2real.errors import UserError
from dream2real.registry import Registry


class TaskError(UserError):
    """A task file is invalid or does not fit the scene it names."""


@dataclass
class Outcome:
    success: bool
    detail: dict[str, Any] = field(default_factory=dict)  # the measured quantities, for the results store

    def to_dict(self) -> dict[str, Any]:
        return {"success": bool(self.success), **_jsonable(self.detail)}


def _jsonable(d: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, np.ndarray):
            v = np.round(v.astype(float), 5).tolist()
        elif isinstance(v, (np.floating, float)):
            v = round(float(v), 5)
        elif isinstance(v, np.bool_):
            v = bool(v)
        out[k] = v
    return out


RegionFn = Callable[[dict[str, Any], dict[str, Any], str, np.ndarray, np.ndarray], Outcome]
REGIONS: Registry[RegionFn] = Registry("success region")
# parameters each region type accepts (validated when task files load) and which name scene objects
PARAMS: dict[str, set[str]] = {}
OBJECT_PARAMS = ("container", "reference", "support")


def region(name: str, params: set[str]) -> Callable[[RegionFn], RegionFn]:
    PARAMS[name] = params | {"type"}
    return REGIONS.register(name)


# ---------------------------------------------------------------------------- ground-truth helpers
def gt_object(gt: dict[str, Any], name: str) -> dict[str, Any]:
    for o in gt["objects"]:
        if o["name"] == name:
            return o
    raise TaskError(f"the scan's ground truth has no object {name!r}; objects: "
                    + ", ".join(o["name"] for o in gt["objects"]))


def gt_tagged(gt: dict[str, Any], tag: str) -> list[dict[str, Any]]:
    return [o for o in gt["objects"] if tag in o.get("tags", [])]


@functools.lru_cache(maxsize=64)
def _mesh_vertices(shape_json: str) -> np.ndarray:
    from dream2real.sim.assets import generate

    return np.asarray(generate(json.loads(shape_json)).mesh.vertices, float)


def local_vertices(shape: dict[str, Any]) -> np.ndarray:
    """The true mesh's vertices in its own frame (centred at its bounding-box centre)."""
    return _mesh_vertices(json.dumps(shape, sort_keys=True))


def placed_vertices(shape: dict[str, Any], position: np.ndarray, quat: np.ndarray) -> np.ndarray:
    R = Rotation.from_quat(quat).as_matrix()
    return local_vertices(shape) @ R.T + np.asarray(position, float)


def obj_vertices(o: dict[str, Any]) -> np.ndarray:
    return placed_vertices(o["shape"], np.asarray(o["position"]), np.asarray(o["quaternion"]))


def footprint(vertices: np.ndarray):
    """Convex hull of the vertices' x-y projection (a shapely polygon)."""
    from shapely.geometry import MultiPoint

    return MultiPoint(vertices[:, :2]).convex_hull


def to_local(o: dict[str, Any], p: np.ndarray) -> np.ndarray:
    R = Rotation.from_quat(o["quaternion"]).as_matrix()
    return R.T @ (np.asarray(p, float) - np.asarray(o["position"], float))


def pose_matrix(position: np.ndarray, quat: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(quat).as_matrix()
    T[:3, 3] = position
    return T


# ---------------------------------------------------------------------------- inside
def _catalogue_kind(type_name: Any):
    """The catalogue's :class:`~dream2real.sim.catalogue.Kind` for a shape type, or None if it has none."""
    from dream2real.sim.catalogue import kind as catalogue_kind

    try:
        return catalogue_kind(str(type_name))
    except KeyError:
        return None


def container_interior(o: dict[str, Any]) -> tuple[str, tuple[float, ...]]:
    """('round', (r,)) or ('rect', (half_x, half_y)) of the container's interior, in its frame.

    The catalogue's ``interior`` of the object's kind when it has one, else a fallback by shape type.
    """
    shape, size = o["shape"], np.asarray(o["size"], float)
    kind = shape.get("type")
    cat = _catalogue_kind(kind)
    if cat is not None and cat.interior is not None:
        form, dims = cat.interior(shape)
        return str(form), tuple(float(d) for d in dims)
    if kind == "bowl":
        return "round", (float(shape.get("radius", 0.09)) - float(shape.get("thickness", 0.006)),)
    if kind in ("metal_box", "basket"):
        wall = float(shape.get("wall", 0.005 if kind == "metal_box" else 0.008))
        ext = np.asarray(shape.get("extents", size), float)
        return "rect", (ext[0] / 2 - wall, ext[1] / 2 - wall)
    if kind in ("mug", "can"):
        return "round", (float(shape.get("radius", size[0] / 2)) * 0.9,)
    # an unknown container: its bounding box less a tenth
    return "rect", (size[0] * 0.45, size[1] * 0.45)


@region("inside", {"container", "margin"})
def _inside(p: dict[str, Any], gt: dict[str, Any], movable: str, pos: np.ndarray, quat: np.ndarray) -> Outcome:
    c = gt_object(gt, p["container"])
    local = to_local(c, pos)
    kind, dims = container_interior(c)
    margin = float(p.get("margin", 0.0))
    half_h = float(c["size"][2]) / 2
    if kind == "round":
        radial = float(np.hypot(local[0], local[1]))
        in_plan = radial <= dims[0] - margin
        detail: dict[str, Any] = {"radial": radial, "inner_radius": dims[0]}
    else:
        in_plan = abs(local[0]) <= dims[0] - margin and abs(local[1]) <= dims[1] - margin
        detail = {"local_xy": local[:2], "inner_half": np.array(dims)}
    # between the floor and the rim (the mesh is centred on its bounding box)
    in_height = -half_h <= local[2] <= half_h
    detail.update(height_above_floor=local[2] + half_h, rim_height=2 * half_h, in_plan=bool(in_plan),
                  below_rim=bool(in_height))
    return Outcome(bool(in_plan and in_height), detail)


# ---------------------------------------------------------------------------- beside
def rests_on(bottom: float, surface: float, p: dict[str, Any]) -> bool:
    """Whether an object whose lowest point is at ``bottom`` rests on a surface at height ``surface``.

    Asymmetric on purpose: up to ``support_tolerance`` (1.5 cm) above the surface, and
    up to ``sink_tolerance`` (3 cm) below it. Scans never see an object's underside, so
    a method's idea of the lowest point is too high and its goal sinks the true object a
    little into the support; placing it there leaves it resting on that surface. A goal
    that floats, or stands on something else, is still rejected.
    """
    d = bottom - surface
    return -float(p.get("sink_tolerance", 0.03)) <= d <= float(p.get("support_tolerance", 0.015))


@region("beside", {"reference", "min_distance", "max_distance", "support_tolerance", "sink_tolerance"})
def _beside(p: dict[str, Any], gt: dict[str, Any], movable: str, pos: np.ndarray, quat: np.ndarray) -> Outcome:
    from shapely.geometry import Point

    ref = gt_object(gt, p["reference"])
    m = gt_object(gt, movable)
    fp = footprint(obj_vertices(ref))
    pt = Point(float(pos[0]), float(pos[1]))
    outside = not fp.contains(pt)
    dist = float(fp.exterior.distance(pt))
    lo, hi = float(p.get("min_distance", 0.02)), float(p.get("max_distance", 0.10))
    bottom = float(placed_vertices(m["shape"], pos, quat)[:, 2].min())
    ref_bottom = _bottom(ref)
    on_surface = rests_on(bottom, ref_bottom, p)
    ok = outside and lo <= dist <= hi and on_surface
    return Outcome(ok, {"outside": outside, "distance": dist, "bottom_z": bottom, "reference_bottom_z": ref_bottom,
                        "on_surface": on_surface})


# ---------------------------------------------------------------------------- pattern gap
def _tpl_int(t: dict[str, Any], key: str, default: int, lo: int) -> int:
    v = t.get(key, default)
    if isinstance(v, bool) or not isinstance(v, (int, np.integer, float)) or int(v) != v or int(v) < lo:
        raise TaskError(f"template kind {t.get('kind')!r}: {key!r} must be an integer >= {lo}, got {v!r}")
    return int(v)


def _tpl_len(t: dict[str, Any], key: str, default: Any) -> tuple[float, float]:
    """A positive length, or (for ``grid`` spacing) a pair of them, as (x, y)."""
    v = t.get(key, default)
    try:
        arr = np.asarray(v, float).reshape(-1)
    except (TypeError, ValueError):
        arr = np.array([np.nan])
    if arr.size not in (1, 2) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise TaskError(f"template kind {t.get('kind')!r}: {key!r} must be a positive length, got {v!r}")
    return (float(arr[0]), float(arr[-1]))


def pattern_template(t: dict[str, Any]) -> np.ndarray:
    """Lattice points (x-y) of a pattern template.

    Kinds: ``triangle_outline`` {side, spacing}, ``x`` {arm, spacing}, ``points`` {points},
    ``line`` {n, spacing}, ``triangle`` (filled triangular lattice, rows of 1..side) {side, spacing},
    ``square_outline`` {side, spacing}, ``grid`` {rows, cols, spacing (scalar or [sx, sy])},
    ``circle`` {n, radius}.
    """
    if not isinstance(t, dict):
        raise TaskError(f"a pattern template must be a mapping with a 'kind', got {t!r}")
    kind = t.get("kind")
    if kind == "line":
        n, s = _tpl_int(t, "n", 5, 3), _tpl_len(t, "spacing", 0.05)[0]
        return np.stack([np.arange(n) * s, np.zeros(n)], 1)
    if kind == "triangle":
        n, s = _tpl_int(t, "side", 3, 2), _tpl_len(t, "spacing", 0.05)[0]
        pts = [[(j - r / 2) * s, -r * s * np.sqrt(3) / 2] for r in range(n) for j in range(r + 1)]
        return np.array(pts)
    if kind == "square_outline":
        n, s = _tpl_int(t, "side", 3, 2), _tpl_len(t, "spacing", 0.05)[0]
        pts = [[i * s, j * s] for i in range(n) for j in range(n) if i in (0, n - 1) or j in (0, n - 1)]
        return np.array(pts, float)
    if kind == "grid":
        rows, cols = _tpl_int(t, "rows", 3, 1), _tpl_int(t, "cols", 3, 1)
        if rows * cols < 3:
            raise TaskError("template kind 'grid' needs at least 3 positions (rows * cols >= 3)")
        sx, sy = _tpl_len(t, "spacing", 0.05)
        return np.array([[c * sx, r * sy] for r in range(rows) for c in range(cols)], float)
    if kind == "circle":
        n, r = _tpl_int(t, "n", 6, 3), _tpl_len(t, "radius", 0.1)[0]
        a = 2 * np.pi * np.arange(n) / n
        return np.stack([r * np.cos(a), r * np.sin(a)], 1)
    if kind == "triangle_outline":
        n, s = int(t.get("side", 5)), float(t.get("spacing", 0.045))
        L = (n - 1) * s
        corners = np.array([[0.0, 0.0], [L, 0.0], [L / 2, L * np.sqrt(3) / 2]])
        pts = [corners[k] + i / (n - 1) * (corners[(k + 1) % 3] - corners[k]) for k in range(3) for i in range(n - 1)]
        return np.array(pts)
    if kind == "x":
        n, s = int(t.get("arm", 5)), t.get("spacing", 0.042)
        sx, sy = (float(s), float(s)) if np.isscalar(s) else (float(s[0]), float(s[1]))
        k = np.arange(n) - (n - 1) / 2
        pts = np.concatenate([np.stack([k * sx, k * sy], 1), np.stack([k * sx, -k * sy], 1)])
        return np.unique(np.round(pts, 9), axis=0)
    if kind == "points":
        pts = np.asarray(t.get("points"), float)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 3:
            raise TaskError("template kind 'points' needs 'points': a list of at least 3 [x, y] pairs")
        return pts
    raise TaskError(f"unknown pattern template kind {kind!r}; use triangle_outline, x, points, line, triangle, "
                    "square_outline, grid or circle")


def lattice_gaps(observed: np.ndarray, template: np.ndarray, tol: float = 0.01) -> np.ndarray:
    """Template positions left empty after fitting the template rigidly (x-y) to the observed points.

    Correspondences are unknown, so each hypothesis pairs the first observed point
    and its nearest neighbour with a template pair at the same distance; the fit
    that matches every observed point to a distinct template point with the least
    residual wins. Returns the (k, 2) unmatched template points in the world.
    """
    obs = np.asarray(observed, float)
    if len(obs) < 2:
        raise TaskError("a pattern needs at least two remaining members to locate its gap")
    d_obs = np.linalg.norm(obs[1:] - obs[0], axis=1)
    j = int(np.argmin(d_obs)) + 1
    a, b = obs[0], obs[j]
    dab = float(np.linalg.norm(b - a))
    ang_obs = np.arctan2(*(b - a)[::-1])
    tpl_d = np.linalg.norm(template[:, None] - template[None], axis=-1)
    best: tuple[float, np.ndarray] | None = None
    for k, l in zip(*np.nonzero(np.abs(tpl_d - dab) < max(tol / 2, 0.002)), strict=True):
        if k == l:
            continue
        th = ang_obs - np.arctan2(*(template[l] - template[k])[::-1])
        R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        placed = template @ R.T + (a - R @ template[k])
        dist = np.linalg.norm(obs[:, None] - placed[None], axis=-1)
        nearest = dist.argmin(1)
        res = dist[np.arange(len(obs)), nearest]
        if res.max() > tol or len(set(nearest.tolist())) != len(obs):
            continue
        if best is None or res.sum() < best[0]:
            best = (float(res.sum()), np.delete(placed, nearest, axis=0))
    if best is None:
        raise TaskError(f"the {len(obs)} pattern members do not fit the task's template "
                        f"({len(template)} positions) within {tol * 100:.1f} cm")
    return best[1]


@region("pattern_gap", {"tag", "template", "tolerance", "z_tolerance", "fit_tolerance"})
def _pattern_gap(p: dict[str, Any], gt: dict[str, Any], movable: str, pos: np.ndarray, quat: np.ndarray) -> Outcome:
    members = [o for o in gt_tagged(gt, p["tag"]) if o["name"] != movable]
    if not members:
        raise TaskError(f"no object in the scene is tagged {p['tag']!r}")
    obs = np.array([o["position"] for o in members], float)
    gaps = lattice_gaps(obs[:, :2], pattern_template(p["template"]), float(p.get("fit_tolerance", 0.01)))
    if len(gaps) != 1:
        raise TaskError(f"the pattern tagged {p['tag']!r} has {len(gaps)} empty positions, expected exactly 1")
    gap = np.array([*gaps[0], obs[:, 2].mean()])
    dxy = float(np.linalg.norm(np.asarray(pos[:2]) - gap[:2]))
    dz = float(abs(pos[2] - gap[2]))
    ok = dxy <= float(p.get("tolerance", 0.015)) and dz <= float(p.get("z_tolerance", 0.02))
    return Outcome(ok, {"gap": gap, "xy_error": dxy, "z_error": dz})


# ---------------------------------------------------------------------------- upright on a support
def support_levels(o: dict[str, Any]) -> list[tuple[float, Any]]:
    """(top z, x-y polygon) of each surface an object offers to stand on, bottom level first.

    A kind with catalogue ``levels`` (furniture) offers those: each level's rectangle, given in
    the object's frame (x-y about its bounding-box centre, height above its base), placed by the
    object's pose; the level's z is its height above the base plus the base's z (position z minus
    half the size in z, for an upright object). Any other object offers its top.
    """
    from shapely.geometry import Polygon

    shape = o["shape"]
    # The shelf keeps its original rectangle (the full depth, back panel included; the catalogue's stops
    # t / 2 short of the back) so that its levels, and judged results, are unchanged.
    if shape.get("type") != "shelf":
        cat = _catalogue_kind(shape.get("type"))
        if cat is not None and cat.levels is not None:
            R = Rotation.from_quat(o["quaternion"]).as_matrix()
            c = np.asarray(o["position"], float)
            base = -float(o["size"][2]) / 2  # the base, in the bounding-box-centred frame
            out = []
            for h, (x0, y0, x1, y1) in cat.levels(shape):
                z = base + float(h)
                corners = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], float) @ R.T + c
                out.append((float(corners[:, 2].mean()), Polygon(corners[:, :2])))
            return out
    if shape.get("type") == "shelf":
        D, W, H = (float(shape.get(k, d)) for k, d in (("depth", 0.2), ("width", 0.6), ("height", 0.42)))
        t = float(shape.get("board", 0.02))
        R = Rotation.from_quat(o["quaternion"]).as_matrix()
        c = np.asarray(o["position"], float)
        hw = W / 2 - t  # between the side panels
        corners = np.array([[-D / 2, -hw, 0], [D / 2, -hw, 0], [D / 2, hw, 0], [-D / 2, hw, 0]]) @ R.T + c
        base = c[2] - H / 2
        return [(base + float(z) + t, Polygon(corners[:, :2])) for z in shape.get("levels", [0.0, 0.22])]
    return [(float(o["aabb_max"][2]), footprint(obj_vertices(o)))]


def _level_of(levels: list[tuple[float, Any]], bottom: float, xy: np.ndarray, p: dict[str, Any]) -> int | None:
    from shapely.geometry import Point

    for i, (z, poly) in enumerate(levels):
        if rests_on(bottom, z, p) and poly.contains(Point(float(xy[0]), float(xy[1]))):
            return i
    return None


def _bottom(o: dict[str, Any]) -> float:
    """Lowest point of the true mesh (PyBullet's AABB is padded by its collision margin)."""
    return float(obj_vertices(o)[:, 2].min())


@region("upright_on", {"support", "relation", "reference", "reference_tag", "max_tilt_deg", "support_tolerance",
                       "sink_tolerance", "allow_inverted", "line_tolerance", "max_gap_ratio", "front", "max_distance",
                       "lateral_tolerance"})
def _upright_on(p: dict[str, Any], gt: dict[str, Any], movable: str, pos: np.ndarray, quat: np.ndarray) -> Outcome:
    m = gt_object(gt, movable)
    axis = Rotation.from_quat(quat).as_matrix()[:, 2]  # the bottle's own axis (base to cap)
    tilt = float(np.degrees(np.arccos(np.clip(axis[2], -1, 1))))
    if p.get("allow_inverted", False):
        tilt = min(tilt, 180.0 - tilt)
    upright = tilt <= float(p.get("max_tilt_deg", 20.0))
    bottom = float(placed_vertices(m["shape"], pos, quat)[:, 2].min())
    levels = support_levels(gt_object(gt, p["support"]))
    level = _level_of(levels, bottom, pos, p)
    detail: dict[str, Any] = {"tilt_deg": tilt, "upright": upright, "bottom_z": bottom, "level": level}
    rel_ok, rel_detail = _relation(p, gt, pos, bottom)
    detail.update(rel_detail, relation_ok=rel_ok)
    return Outcome(bool(upright and level is not None and rel_ok), detail)


def _relation(p: dict[str, Any], gt: dict[str, Any], pos: np.ndarray, bottom: float) -> tuple[bool, dict[str, Any]]:
    rel = p.get("relation", "none")
    if rel == "none":
        return True, {}
    refs = gt_tagged(gt, p["reference_tag"]) if "reference_tag" in p else [gt_object(gt, p["reference"])]
    if not refs:
        raise TaskError(f"relation {rel!r}: no reference objects found")
    same_level = all(rests_on(bottom, _bottom(o), p) for o in refs)
    xy = np.asarray(pos[:2], float)
    if rel == "row":
        pts = np.array([o["position"][:2] for o in refs], float)
        centre = pts.mean(0)
        u = np.linalg.svd(pts - centre)[2][0]  # the row's direction
        s = (pts - centre) @ u
        spacing = float(np.median(np.diff(np.sort(s)))) if len(s) > 1 else 0.07
        sq = float((xy - centre) @ u)
        off_line = float(abs((xy - centre) @ np.array([-u[1], u[0]])))
        beyond = max(s.min() - sq, sq - s.max())  # > 0 past an end of the row
        ok = (same_level and off_line <= float(p.get("line_tolerance", 0.02)) and beyond > 0
              and beyond <= float(p.get("max_gap_ratio", 1.5)) * spacing)
        return ok, {"same_level": same_level, "off_line": off_line, "beyond_end": beyond, "spacing": spacing}
    ref = refs[0]
    fp = footprint(obj_vertices(ref))
    if rel == "in_front_of":
        f = np.asarray(p.get("front", [-1.0, 0.0]), float)
        f = f / np.linalg.norm(f)
        side = np.array([-f[1], f[0]])
        hull = np.asarray(fp.exterior.coords)
        front_face = float((hull @ f).max())
        ahead = float(xy @ f - front_face)
        lat = hull @ side
        lateral = float(max(lat.min() - xy @ side, xy @ side - lat.max(), 0.0))
        ok = (same_level and 0 < ahead <= float(p.get("max_distance", 0.12))
              and lateral <= float(p.get("lateral_tolerance", 0.03)))
        return ok, {"same_level": same_level, "ahead": ahead, "lateral_offset": lateral}
    if rel == "near":
        from shapely.geometry import Point

        dist = float(fp.distance(Point(float(xy[0]), float(xy[1]))))
        ok = same_level and dist <= float(p.get("max_distance", 0.10))
        return ok, {"same_level": same_level, "distance": dist}
    raise TaskError(f"unknown relation {rel!r} for upright_on; use row, in_front_of, near or none")


RELATIONS = ("none", "row", "in_front_of", "near")


# ---------------------------------------------------------------------------- entry points
def evaluate(success: dict[str, Any], gt: dict[str, Any], movable: str, position: np.ndarray,
             quaternion: np.ndarray) -> Outcome:
    """Test a predicted true pose of ``movable`` against a task's success region."""
    fn = REGIONS.get(success["type"])
    return fn(success, gt, movable, np.asarray(position, float), np.asarray(quaternion, float))


def predicted_true_pose(gt_movable: dict[str, Any], motion: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Apply the predicted world-frame motion (scanned object -> goal) to the object's true scanned pose."""
    T = np.asarray(motion, float) @ pose_matrix(np.asarray(gt_movable["position"]),
                                                        np.asarray(gt_movable["quaternion"]))
    return T[:3, 3].copy(), Rotation.from_matrix(T[:3, :3]).as_quat()


from dream2real.benchmark import predicates  # noqa: E402,F401  (registers its region types)
