"""row: the next slot at either end of the line of references, on their level, shaped like them.

The references' (and the moved object's) centres are amodal for a row (:func:`amodal_offset`, applied
by :class:`RelationGeometry` and the relations scorer). One reference: beside.
"""

from __future__ import annotations

import numpy as np

from dream2real.imagination.relations.base import RelationContext, register_relation
from dream2real.imagination.relations.beside import beside
from dream2real.imagination.relations.geometry import RefBox, gauss, level


@register_relation("row", pattern=True)
def row(ctx: RelationContext) -> np.ndarray:
    refs, c, lo, hi = ctx.refs, ctx.c, ctx.lo, ctx.hi
    if len(refs) < 2:
        return beside(ctx)
    P = np.array([r.centroid for r in refs])
    m = P.mean(0)
    _, _, vt = np.linalg.svd(P[:, :2] - m[:2])
    u = vt[0]
    order = np.argsort((P[:, :2] - m[:2]) @ u)
    P = P[order]
    steps = np.diff(P, axis=0)
    step = steps.mean(0)
    d = max(float(np.linalg.norm(step[:2])), 1e-3)
    ends = np.stack([P[0] - step, P[-1] + step])
    dist = np.linalg.norm(c[:, None, :2] - ends[None, :, :2], axis=-1).min(1)
    ext_ref = np.mean([r.hi - r.lo for r in refs], axis=0)
    ext = hi - lo
    shape = gauss(np.linalg.norm(ext - ext_ref, axis=1), 0.2 * float(np.linalg.norm(ext_ref)) + 1e-3)
    on_level = RefBox(m, np.array([0, 0, np.mean([r.lo[2] for r in refs])]), m)
    return gauss(dist, 0.3 * d) * shape * level(lo, on_level)
