"""between: on the segment joining two references' centroids, near its middle (one reference: near)."""

from __future__ import annotations

import numpy as np

from dream2real.imagination.relations.base import RelationContext, register_relation
from dream2real.imagination.relations.geometry import gauss, level
from dream2real.imagination.relations.near import near


@register_relation("between")
def between(ctx: RelationContext) -> np.ndarray:
    refs, c, lo = ctx.refs, ctx.c, ctx.lo
    if len(refs) < 2:
        return near(ctx)
    a, b = refs[0].centroid[:2], refs[1].centroid[:2]
    mid, ab = 0.5 * (a + b), b - a
    L = max(float(np.linalg.norm(ab)), 1e-3)
    u = ab / L
    rel = c[:, :2] - mid
    along, lat = rel @ u, rel @ np.array([-u[1], u[0]])
    return gauss(along, 0.2 * L) * gauss(lat, 0.025) * level(lo, refs[0])
