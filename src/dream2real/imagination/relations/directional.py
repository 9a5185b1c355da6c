"""in front of / behind / left of / right of: 1.5 cm past the reference's box along a direction.

Directions follow the first scan camera: *front* is toward it (for a near-overhead camera, toward
the bottom of its image, where the robot stands), *left / right* as seen in its image.
"""

from __future__ import annotations

import numpy as np

from dream2real.imagination.relations.base import RelationContext, register_relation
from dream2real.imagination.relations.geometry import RefBox, gauss, level, sigmoid


def directional(ctx: RelationContext, direction: np.ndarray, r: RefBox) -> np.ndarray:
    """The moved box past ``r``'s box along ``direction`` (x-y unit), centred on it across."""
    lo, hi = ctx.lo, ctx.hi
    # box centres on both sides: the half extents below are the boxes' (a centroid lies toward the cameras)
    rel = 0.5 * (lo + hi)[:, :2] - r.center[:2]
    a = rel @ direction
    lat = rel @ np.array([-direction[1], direction[0]])
    half_sum = np.abs(direction) @ r.half[:2] + np.abs((hi - lo)[:, :2] * 0.5) @ np.abs(direction)
    width = max(float(np.abs(np.array([-direction[1], direction[0]])) @ r.half[:2]), 0.02)
    # and toward the direction from the reference's centre: "behind the book" is not far off to its side
    within = sigmoid(a - np.abs(lat) - 0.01, 0.01)
    return gauss(a - half_sum - 0.015, 0.02) * gauss(lat, width) * within * level(lo, r)


@register_relation("in_front_of")
def in_front_of(ctx: RelationContext) -> np.ndarray:
    r = ctx.ref
    return directional(ctx, ctx.geometry.front_dir(r), r)


@register_relation("behind")
def behind(ctx: RelationContext) -> np.ndarray:
    r = ctx.ref
    return directional(ctx, -ctx.geometry.front_dir(r), r)


@register_relation("right_of")
def right_of(ctx: RelationContext) -> np.ndarray:
    return directional(ctx, ctx.geometry.right, ctx.ref)


@register_relation("left_of")
def left_of(ctx: RelationContext) -> np.ndarray:
    return directional(ctx, -ctx.geometry.right, ctx.ref)
