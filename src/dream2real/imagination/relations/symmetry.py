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
            diff = Sr[:, :, None] - S[:, None]
            d2 = diff[..., 0] ** 2 + diff[..., 1] ** 2  # the root of the minimum only: same values, faster
            err = np.sqrt(d2.min(2)).mean(1)
            out[s:s + chunk] = np.minimum(out[s:s + chunk], err)
    return out


def _fit(P: np.ndarray, c: np.ndarray, d: float) -> np.ndarray:
    """(N,) how well candidates ``c`` (N, 2) complete the points ``P`` at spacing ``d``: symmetric, and at about
    the spacing from the nearest point."""
    err = symmetry_error(P, c)
    nn = np.linalg.norm(c[:, None] - P[None], axis=-1).min(1)
    return np.exp(-err / (0.08 * d)) * gauss(nn - d, 0.3 * d)


def pattern_members(P: np.ndarray, better: float = 1.5) -> np.ndarray:
    """Indices of the references that form the pattern: all, or all but one stray.

    An object of the pattern's kind lying near it but off it (a ninth lemon beside a square of eight) breaks
    every symmetry of the set. With five references or more, each is left out in turn and the pattern
    completed on a raster of candidate sites around the references (0.15 of the spacing); a reference is
    dropped when the best completion without it fits ``better`` times as well as the best with all.
    """
    idx = np.arange(len(P))
    if len(P) < 5:
        return idx
    d_all = _spacing(P)
    lo, hi = P.min(0) - 1.5 * d_all, P.max(0) + 1.5 * d_all
    step = 0.15 * d_all
    gx, gy = np.meshgrid(np.arange(lo[0], hi[0] + step, step), np.arange(lo[1], hi[1] + step, step))
    grid = np.stack([gx.ravel(), gy.ravel()], 1)
    nn = np.linalg.norm(grid[:, None] - P[None], axis=-1).min(1)
    grid = grid[np.abs(nn - d_all) < 0.6 * d_all]  # a completion sits about a spacing from its neighbours
    best, keep = float(_fit(P, grid, d_all).max()), idx
    for i in range(len(P)):
        sub = np.delete(idx, i)
        s = float(_fit(P[sub], grid, _spacing(P[sub])).max())
        if s > better * best:
            best, keep = s, sub
    return keep


def _spacing(P: np.ndarray) -> float:
    d = np.linalg.norm(P[:, None] - P[None], axis=-1)
    d[np.eye(len(P), dtype=bool)] = np.inf
    return float(np.median(d.min(1)))


@register_relation("pattern", pattern=True)
def pattern(ctx: RelationContext) -> np.ndarray:
    # box centres, not centroids: a scan sees each object's near side more, and the moved object is often of
    # another kind than the pattern's, so their centroids lean differently
    refs = ctx.refs
    P_all = np.array([r.center[:2] for r in refs])
    keep = ctx.geometry.cached(("pattern_members",), lambda: pattern_members(P_all))
    P = P_all[keep]
    c = 0.5 * (ctx.lo + ctx.hi)
    d = spacing([refs[i] for i in keep])
    zref = float(np.mean([refs[i].lo[2] for i in keep]))
    return _fit(P, c[:, :2], d) * gauss(ctx.lo[:, 2] - zref, 0.015)
