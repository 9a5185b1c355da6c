"""on: centred over the reference, the moved box's bottom resting on its top."""

from __future__ import annotations

import numpy as np

from dream2real.imagination.relations.base import RelationContext, register_relation
from dream2real.imagination.relations.geometry import gauss


@register_relation("on")
def on(ctx: RelationContext) -> np.ndarray:
    r, c, lo = ctx.ref, ctx.c, ctx.lo
    d = np.linalg.norm(c[:, :2] - r.center[:2], axis=1)
    return gauss(d, max(0.4 * float(r.half[:2].min()), 0.01)) * gauss(lo[:, 2] - r.hi[2], 0.015)
