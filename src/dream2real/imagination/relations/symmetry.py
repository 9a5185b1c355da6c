"""pattern: the place that completes any symmetric arrangement of the references (a square, a grid, a
circle, a ring, a hexagon, a filled triangle, an X), fitted from the references themselves, not from a
template of sizes.

The completed set (references plus the candidate) should be k-fold rotationally symmetric about its own
centroid for some k; k runs over the divisors of the member count (with or without a member at the
centre), so a 3 x 3 grid missing a corner (4-fold), a 2 x 3 grid (2-fold) and a circle of seven (7-fold)
are all the same fit. The candidate must also sit at about the references' spacing from its nearest one.
"""

from __future__ import annotations

import numpy as np

from dream2real.imagination.relations.base import RelationContext, register_relation
from dream2real.imagination.relations.geometry import gauss, spacing


def _folds(n: int) -> list[int]:
    """k-fold symmetries possible for n points (one may sit at the centre)."""
    return sorted({k for m in (n, n - 1) for k in range(2, m + 1) if m % k == 0})


def symmetry_error(P: np.ndarray, c: np.ndarray, chunk: int = 2048) -> np.ndarray:
    """(N,) the least mean distance, over k, between the completed set rotated by 2 pi / k and itself."""
    n = len(P) + 1
    out = np.full(len(c), np.inf)
    for k in _folds(n):
        a = 2 * np.pi / k
        rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        for s in range(0, len(c), chunk):
            cc = c[s:s + chunk]
            S = np.concatenate([np.broadcast_to(P, (len(cc), *P.shape)), cc[:, None]], axis=1)
            m = S.mean(1, keepdims=True)
            Sr = (S - m) @ rot.T + m
            err = np.linalg.norm(Sr[:, :, None] - S[:, None], axis=-1).min(2).mean(1)
            out[s:s + chunk] = np.minimum(out[s:s + chunk], err)
    return out


@register_relation("pattern", pattern=True)
def pattern(ctx: RelationContext) -> np.ndarray:
    # box centres, not centroids: a scan sees each object's near side more, and the moved object is often of
    # another kind than the pattern's, so their centroids lean differently
    refs = ctx.refs
    P = np.array([r.center[:2] for r in refs])
    c = 0.5 * (ctx.lo + ctx.hi)
    d = spacing(refs)
    err = symmetry_error(P, c[:, :2])
    nn = np.linalg.norm(c[:, None, :2] - P[None], axis=-1).min(1)
    zref = float(np.mean([r.lo[2] for r in refs]))
    return np.exp(-err / (0.08 * d)) * gauss(nn - d, 0.3 * d) * gauss(ctx.lo[:, 2] - zref, 0.015)
