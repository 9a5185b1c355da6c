"""under: centred below the reference, the moved box's top under its bottom."""

from __future__ import annotations

import numpy as np

from dream2real.imagination.relations.base import RelationContext, register_relation
from dream2real.imagination.relations.geometry import gauss, sigmoid


@register_relation("under")
def under(ctx: RelationContext) -> np.ndarray:
    r, c, hi = ctx.ref, ctx.c, ctx.hi
    d = np.linalg.norm(c[:, :2] - r.center[:2], axis=1)
    return gauss(d, max(0.4 * float(r.half[:2].min()), 0.01)) * sigmoid(r.lo[2] - hi[:, 2], 0.01)
