"""Places beyond one reference's side: a support level, the centre of a set, far from, a metric offset,
a displacement from where the object is, and staying put (for a goal that only turns the object)."""

from __future__ import annotations

import numpy as np

from dream2real.imagination.relations.base import RelationContext, register_relation
from dream2real.imagination.relations.geometry import gauss, level, rim_distance, sigmoid


def peak(x: np.ndarray, s: float, wide: float = 6.0) -> np.ndarray:
    """A sharp peak of width ``s`` on a basin ``wide`` times wider: the coarse search finds the basin, the fine
    one the peak."""
    return 0.75 * gauss(x, s) + 0.25 * gauss(x, wide * s)


def _support_level(ctx: RelationContext):
    from dream2real.perception.supports import furniture_levels, scene_levels

    g = ctx.geometry
    owner, idx = g.params.get("support"), g.params.get("level")
    unit = bool(g.params.get("unit"))  # the level indexes the whole piece of furniture's levels

    def find():
        levels = (furniture_levels if unit else scene_levels)(g.model).get(int(owner), [])
        if not levels:
            return None
        return levels[int(idx) if idx is not None else -1]

    return g.cached(("level", owner, idx, unit), find)


def _furniture_hulls(ctx: RelationContext) -> list[np.ndarray]:
    from dream2real.perception.supports import scene_levels

    g = ctx.geometry

    def find():
        out = []
        for levels in scene_levels(g.model).values():
            if any(lv.covered for lv in levels):
                out += [lv.hull for lv in levels]
        return out

    return g.cached("furniture", find)


@register_relation("on_support")
def on_support(ctx: RelationContext) -> np.ndarray:
    """On a level of a piece of furniture (centre well inside it), or on the table away from furniture."""
    from dream2real.imagination.poses import support_height

    g, c, lo = ctx.geometry, ctx.c, ctx.lo
    if int(g.params.get("support", -1)) < 0:  # the table
        z0 = g.cached("table", lambda: support_height(g.model))
        out = gauss(lo[:, 2] - z0, 0.012)
        for hull in _furniture_hulls(ctx):
            out = out * sigmoid(rim_distance(c[:, :2], hull, None) - 0.02, 0.01)  # type: ignore[arg-type]
        return out
    lv = _support_level(ctx)
    if lv is None:
        return np.zeros(len(c))
    inside = sigmoid(-rim_distance(c[:, :2], lv.hull, None) - 0.03, 0.01)  # type: ignore[arg-type]
    return gauss(lo[:, 2] - lv.z, 0.012) * inside


@register_relation("centre_of")
def centre_of(ctx: RelationContext) -> np.ndarray:
    refs = ctx.geometry.all_refs
    P = np.array([r.centroid[:2] for r in refs])
    m = P.mean(0)
    spread = float(np.linalg.norm(P - m, axis=1).mean())
    d = np.linalg.norm(ctx.c[:, :2] - m, axis=1)
    return peak(d, max(0.015, 0.12 * spread)) * level(ctx.lo, refs[0])


@register_relation("away_from")
def away_from(ctx: RelationContext) -> np.ndarray:
    """At least 30 cm from the reference's footprint, rising with distance (a gradient toward further)."""
    g = ctx.geometry
    d = rim_distance(ctx.c[:, :2], g.hulls[0], ctx.ref)
    return sigmoid(d - 0.3, 0.03) * (0.7 + 0.3 * np.clip(d / 0.6, 0, 1)) * level(ctx.lo, ctx.ref, 0.02)


@register_relation("offset")
def offset(ctx: RelationContext) -> np.ndarray:
    """The gap to the reference along a direction equals the distance asked; centred on it across."""
    g, r, lo, hi = ctx.geometry, ctx.ref, ctx.lo, ctx.hi
    d = g.direction(str(g.params.get("direction")), r)
    dist = float(g.params.get("distance", 0.1))
    centre = 0.5 * (lo + hi)[:, :2]
    half = 0.5 * (hi - lo)[:, :2]
    near_side = centre @ d - half @ np.abs(d)
    far_ref = float(r.center[:2] @ d + r.half[:2] @ np.abs(d))
    side = np.array([-d[1], d[0]])
    lat = (centre - r.center[:2]) @ side
    return peak(near_side - far_ref - dist, 0.008) * peak(lat, 0.03, 3.0) * level(lo, r)


def _start(ctx: RelationContext) -> tuple[np.ndarray, float]:
    g = ctx.geometry

    def find():
        from dream2real.imagination.poses import solid_points

        m = g.movable
        return np.asarray(m.centroid, float), float(solid_points(m)[:, 2].min())

    return g.cached("start", find)


@register_relation("displaced")
def displaced(ctx: RelationContext) -> np.ndarray:
    """Moved the distance asked toward a direction from where it stands, on the same support."""
    g = ctx.geometry
    start, low = _start(ctx)
    target = start[:2] + float(g.params.get("distance", 0.1)) * g.direction(str(g.params.get("direction")))
    return peak(np.linalg.norm(ctx.c[:, :2] - target, axis=1), 0.008) * gauss(ctx.lo[:, 2] - low, 0.012)


@register_relation("stay")
def stay(ctx: RelationContext) -> np.ndarray:
    """Near where it is, on the same support: a goal that only turns the object leaves it in place."""
    start, low = _start(ctx)
    d = np.linalg.norm(ctx.c[:, :2] - start[:2], axis=1)
    return (0.3 + 0.7 * gauss(d, 0.1)) * (0.2 + 0.8 * gauss(ctx.lo[:, 2] - low, 0.015))
