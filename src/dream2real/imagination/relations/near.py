"""near: a small positive gap between the boxes (decaying over 6 cm), on the reference's level."""

from __future__ import annotations

import numpy as np

from dream2real.imagination.relations.base import RelationContext, register_relation
from dream2real.imagination.relations.geometry import box_gap, level, sigmoid


@register_relation("near")
def near(ctx: RelationContext) -> np.ndarray:
    r, lo, hi = ctx.ref, ctx.lo, ctx.hi
    g = box_gap(lo, hi, r)
    return np.exp(-np.maximum(g, 0) / 0.06) * sigmoid(g + 0.005, 0.004) * level(lo, r)
