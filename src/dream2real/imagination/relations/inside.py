"""inside: centred in the reference's footprint, below its rim, low in it."""

from __future__ import annotations

import numpy as np

from dream2real.imagination.relations.base import RelationContext, register_relation
from dream2real.imagination.relations.geometry import gauss, sigmoid


@register_relation("inside")
def inside(ctx: RelationContext) -> np.ndarray:
    r, c, lo = ctx.ref, ctx.c, ctx.lo
    d = np.linalg.norm(c[:, :2] - r.center[:2], axis=1)
    s = max(0.3 * float(r.half[:2].min()), 0.01)
    below_rim = sigmoid(r.hi[2] - c[:, 2], 0.01)
    low = gauss(lo[:, 2] - r.lo[2], max(0.5 * float(r.hi[2] - r.lo[2]), 0.01))
    return gauss(d, s) * below_rim * (0.5 + 0.5 * low)
