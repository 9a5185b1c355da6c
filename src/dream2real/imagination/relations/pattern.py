"""triangle / X: the empty site of the pattern the references form, fitted on a lattice.

Falls back to completing a 3- / 4-fold rotationally symmetric pattern when fewer than 3 references
fit the lattice.
"""

from __future__ import annotations

import numpy as np

from dream2real.imagination.relations.base import RelationContext, register_relation
from dream2real.imagination.relations.geometry import RefBox, gauss, spacing


def lattice_gaps(refs: list[RefBox], k: int) -> tuple[np.ndarray, float] | None:
    """Empty site(s) of the pattern fitted on a lattice to the references, and the spacing.

    ``k`` = 3: hollow triangle on a triangular lattice (sides at 60 degrees); ``k`` = 4: an X of two
    perpendicular diagonals on a square lattice. Spacing = the median nearest-neighbour distance;
    orientation = the circular mean of the nearest-neighbour directions (mod 60 / 90 degrees);
    the lattice origin is the reference with the most others on the lattice through it. Then every
    size and placement of the template on the lattice is tried: the best covers the most on-lattice
    references with one site left empty (references off the lattice or off the template, such as
    stray balls, are ignored). None when fewer than 3 references fit.
    """
    P = np.array([r.centroid[:2] for r in refs])
    if len(P) < 3:
        return None
    d = spacing(refs)
    D = P[:, None] - P[None]
    dist = np.linalg.norm(D, axis=-1)
    np.fill_diagonal(dist, np.inf)
    near = dist <= 1.25 * d
    vecs = D.transpose(1, 0, 2)[near]  # neighbour vectors (j - i)
    sym = 6 if k == 3 else 4
    ang = np.arctan2(vecs[:, 1], vecs[:, 0]) * sym
    theta = float(np.arctan2(np.sin(ang).sum(), np.cos(ang).sum())) / sym
    step = np.pi / 3 if k == 3 else np.pi / 2
    B = d * np.array([[np.cos(theta), np.cos(theta + step)], [np.sin(theta), np.sin(theta + step)]])
    Binv = np.linalg.inv(B)
    tol = 0.3  # lattice units
    best_o, best_n = 0, -1
    for i in range(len(P)):
        f = (P - P[i]) @ Binv.T
        n = int((np.linalg.norm((f - np.round(f)) @ B.T, axis=1) <= tol * d).sum())
        if n > best_n:
            best_o, best_n = i, n
    f = (P - P[best_o]) @ Binv.T
    on = np.linalg.norm((f - np.round(f)) @ B.T, axis=1) <= tol * d
    if on.sum() < 3:
        return None
    origin = P[best_o] + ((f[on] - np.round(f[on])) @ B.T).mean(0)  # refine with all inliers
    idx = np.round((P[on] - origin) @ Binv.T).astype(int)
    occupied = {tuple(v) for v in idx.tolist()}
    templates = []
    if k == 3:
        for m in range(2, 12):
            tri = [(i, j) for i in range(m) for j in range(m - i) if i == 0 or j == 0 or i + j == m - 1]
            templates += [tri, [(-i, -j) for i, j in tri]]
    else:
        for a in range(1, 8):
            templates.append(sorted({(t, 0) for t in range(-a, a + 1)} | {(0, t) for t in range(-a, a + 1)}))
    lo_i, hi_i = idx.min(0), idx.max(0)
    best_key, gaps = None, None
    for tpl in templates:
        T = np.array(tpl)
        for ox in range(int(lo_i[0] - T[:, 0].max()), int(hi_i[0] - T[:, 0].min()) + 1):
            for oy in range(int(lo_i[1] - T[:, 1].max()), int(hi_i[1] - T[:, 1].min()) + 1):
                sites = [(x + ox, y + oy) for x, y in tpl]
                empty = [st for st in sites if st not in occupied]
                if not empty:
                    continue
                covered = len(sites) - len(empty)
                key = (covered - max(len(empty) - 1, 0), -len(empty))
                if best_key is None or key > best_key:
                    best_key, gaps, members = key, empty, set(sites) - set(empty)
    if gaps is None or best_key[0] < 2:
        return None
    # refine: a similarity transform (rotation, scale, shift) of the ideal lattice onto the members
    sel = np.array([tuple(v) in members for v in idx.tolist()])
    Q = idx[sel] @ B.T
    X = P[on][sel]
    qm, xm = Q.mean(0), X.mean(0)
    u, sv, vt = np.linalg.svd((X - xm).T @ (Q - qm))
    Rr = u @ np.diag([1.0, np.sign(np.linalg.det(u @ vt))]) @ vt
    scale = float(sv.sum() / max(((Q - qm) ** 2).sum(), 1e-12)) if len(Q) > 1 else 1.0
    G = np.array(gaps, float) @ B.T
    return xm + scale * (G - qm) @ Rr.T, d


def symmetric(ctx: RelationContext, k: int) -> np.ndarray:
    """Completes a k-fold rotationally symmetric pattern with the references (in x-y)."""
    refs, c = ctx.refs, ctx.c
    P = np.array([r.centroid[:2] for r in refs])
    d = spacing(refs)
    n = len(c)
    out = np.empty(n)
    ang = 2 * np.pi / k
    rot = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
    zref = np.mean([r.centroid[2] for r in refs])
    for s in range(0, n, 4096):
        cc = c[s:s + 4096, :2]
        S = np.concatenate([np.broadcast_to(P, (len(cc), *P.shape)), cc[:, None]], axis=1)  # (b, n+1, 2)
        m = S.mean(1, keepdims=True)
        Sr = (S - m) @ rot.T + m
        dist = np.linalg.norm(Sr[:, :, None] - S[:, None], axis=-1).min(2)
        out[s:s + 4096] = dist.mean(1)
    return np.exp(-out / (0.15 * d)) * gauss(c[:, 2] - zref, 0.02)


def lattice_pattern(ctx: RelationContext, k: int) -> np.ndarray:
    """Distance to the lattice fit's empty site (fitted once per task), at the references' height."""
    fit = ctx.geometry.cached(("lattice_gaps", k), lambda: lattice_gaps(ctx.refs, k))
    if fit is None:
        return symmetric(ctx, k)
    gaps, d = fit
    c = ctx.c
    zref = np.mean([r.centroid[2] for r in ctx.refs])
    dist = np.linalg.norm(c[:, None, :2] - gaps[None], axis=-1).min(1)
    return gauss(dist, 0.25 * d) * gauss(c[:, 2] - zref, 0.02)


@register_relation("triangle", pattern=True)
def triangle(ctx: RelationContext) -> np.ndarray:
    return lattice_pattern(ctx, 3)


@register_relation("x_shape", pattern=True)
def x_shape(ctx: RelationContext) -> np.ndarray:
    return lattice_pattern(ctx, 4)
