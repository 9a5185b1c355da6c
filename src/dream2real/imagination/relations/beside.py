"""beside: the moved box's centre 2 cm plus its own half-size from the reference's rim, on its level."""

from __future__ import annotations

import numpy as np

from dream2real.imagination.relations.base import RelationContext, register_relation
from dream2real.imagination.relations.geometry import gauss, level, rim_distance


@register_relation("beside")
def beside(ctx: RelationContext) -> np.ndarray:
    r, lo, hi = ctx.ref, ctx.lo, ctx.hi
    # the rim is the reference's footprint (the convex hull of its points), so a round bowl is not
    # treated as its box: diagonal goals would be too far from the rim
    centre = 0.5 * (lo + hi)[:, :2]
    half = 0.25 * ((hi - lo)[:, 0] + (hi - lo)[:, 1])
    return gauss(rim_distance(centre, ctx.geometry.hulls[0], r) - half - 0.02, 0.02) * level(lo, r)
