"""Shared geometry of the offline relation scorer: reference boxes, smooth score terms, footprints,
principal axes, amodal centres and the upright preference.

Everything here is a pure function of arrays; the relation functions (one module each in this
package) combine these terms into a graded score in [0, 1].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class RefBox:
    centroid: np.ndarray  # (3,)
    lo: np.ndarray
    hi: np.ndarray

    @property
    def half(self) -> np.ndarray:
        return 0.5 * (self.hi - self.lo)

    @property
    def center(self) -> np.ndarray:
        return 0.5 * (self.hi + self.lo)


def gauss(x, s):
    """Unnormalised Gaussian exp(-x^2 / 2 s^2): 1 at x = 0."""
    return np.exp(-0.5 * (np.asarray(x) / s) ** 2)


def sigmoid(x, s):
    """Logistic step of width s: 0.5 at x = 0, toward 1 for x > 0."""
    return 1.0 / (1.0 + np.exp(-np.clip(np.asarray(x) / s, -50, 50)))


def principal_axes(q: np.ndarray) -> np.ndarray:
    from dream2real.imagination.poses import principal_axes as _principal_axes

    return _principal_axes(q)


def horizontal(v: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Unit x-y direction of v, or ``fallback`` when v is (nearly) vertical."""
    h = np.asarray(v[:2], float)
    n = np.linalg.norm(h)
    return h / n if n > 1e-6 else fallback


def amodal_offset(points: np.ndarray, cameras: np.ndarray) -> np.ndarray:
    """Offset from the points' centroid to the centre of the whole object, for an elongated object.

    A scan sees an object from the cameras' side only, so its centroid (and box) lie toward the
    cameras. For an elongated object (longest extent > 1.8 x the next) with a round cross-section
    (a bottle, a can), the cross-section's short extent is the cut-off one: it is extended to the
    long one on the side away from the cameras. Returns (3,) in the world frame (zero otherwise).
    """
    pts = np.asarray(points, np.float64)
    if len(pts) < 10:
        return np.zeros(3)
    c = pts.mean(0)
    q = pts - c
    A = principal_axes(q)
    pr = q @ A
    lo, hi = pr.min(0), pr.max(0)
    ext = hi - lo
    if ext[0] < 1.8 * ext[1]:
        return np.zeros(3)
    view = cameras - c
    view /= np.maximum(np.linalg.norm(view, axis=1, keepdims=True), 1e-9)
    toward = view.mean(0) @ A  # mean direction to the cameras, principal frame
    new_lo, new_hi = lo.copy(), hi.copy()
    for ax in (1, 2):
        other = 3 - ax
        if ext[ax] < ext[other]:
            if toward[ax] >= 0:
                new_lo[ax] = hi[ax] - ext[other]
            else:
                new_hi[ax] = lo[ax] + ext[other]
    centre = 0.5 * (new_lo + new_hi)
    centre[0] = 0.0  # along the axis the centroid is kept (the ends are seen)
    return A @ centre


def footprint(points: np.ndarray) -> np.ndarray | None:
    """Counter-clockwise convex hull (M, 2) of the points' x-y, or None when degenerate."""
    from scipy.spatial import ConvexHull, QhullError

    xy = np.asarray(points, np.float64)[:, :2]
    if len(xy) < 3:
        return None
    try:
        h = ConvexHull(xy)
    except (QhullError, ValueError):
        return None
    return xy[h.vertices]  # scipy gives 2-D hull vertices counter-clockwise


def upright_preference(rotations: np.ndarray, axes: np.ndarray | None, ext_lo: np.ndarray, ext_hi: np.ndarray,
                       floor: float = 0.2) -> np.ndarray:
    """(O,) graded preference for standing the object up, in [floor, 1].

    Upright: the object's longest principal axis (``axes[:, 0]``, scanned pose) is vertical after the
    rotation; stable side up: its centroid is low above its lowest point (a bottle's wide body holds
    more surface points than its neck, so cap-up has the lower centroid). Multiplies the relation score.
    """
    a0 = (np.eye(3) if axes is None else np.asarray(axes, np.float64))[:, 0]
    vert = np.abs(np.einsum("oij,j->oi", rotations, a0)[:, 2]).clip(0.0, 1.0)
    tilt = np.arccos(vert)
    height = ext_hi[:, 2] - ext_lo[:, 2]
    rel_c = -ext_lo[:, 2] / np.maximum(height, 1e-6)  # centroid height above the lowest point / height
    pref = gauss(tilt, np.deg2rad(15)) * sigmoid(0.5 - rel_c, 0.02)
    return floor + (1.0 - floor) * pref


# ---------------------------------------------------------------------- terms the relations share
def level(lo: np.ndarray, ref: RefBox, s: float = 0.012) -> np.ndarray:
    """Resting at the reference's level (same support; a goal floating a grid step above it scores less)."""
    return gauss(lo[:, 2] - ref.lo[2], s)


def box_gap(lo: np.ndarray, hi: np.ndarray, ref: RefBox) -> np.ndarray:
    """Signed horizontal gap between boxes (negative when footprints overlap)."""
    gx = np.maximum(ref.lo[0] - hi[:, 0], lo[:, 0] - ref.hi[0])
    gy = np.maximum(ref.lo[1] - hi[:, 1], lo[:, 1] - ref.hi[1])
    pos = np.sqrt(np.maximum(gx, 0) ** 2 + np.maximum(gy, 0) ** 2)
    return np.where((gx < 0) & (gy < 0), np.maximum(gx, gy), pos)


def rim_distance(xy: np.ndarray, hull: np.ndarray | None, ref: RefBox) -> np.ndarray:
    """Signed horizontal distance of points (N, 2) to a reference's footprint (``hull``, the convex hull
    of its points in x-y; negative inside). Falls back to its box when it has too few points (None)."""
    if hull is None:
        lo, hi = ref.lo[:2], ref.hi[:2]
        gx = np.maximum(lo[0] - xy[:, 0], xy[:, 0] - hi[0])
        gy = np.maximum(lo[1] - xy[:, 1], xy[:, 1] - hi[1])
        pos = np.sqrt(np.maximum(gx, 0) ** 2 + np.maximum(gy, 0) ** 2)
        return np.where((gx < 0) & (gy < 0), np.maximum(gx, gy), pos)
    a, b = hull, np.roll(hull, -1, axis=0)  # counter-clockwise edges
    ab = b - a
    ap = xy[:, None, :] - a[None]
    t = np.clip((ap * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0.0, 1.0)
    d = np.linalg.norm(ap - t[..., None] * ab, axis=-1).min(1)
    inside = np.all(ab[None, :, 0] * ap[..., 1] - ab[None, :, 1] * ap[..., 0] >= 0, axis=1)
    return np.where(inside, -d, d)


def pattern_members(refs: list[RefBox]) -> list[RefBox]:
    """The like objects that form the pattern: the largest group linked at about the typical spacing
    (a parser may name every ball on the table; strays far from the pattern are left out)."""
    P = np.array([r.centroid[:2] for r in refs])
    d = np.linalg.norm(P[:, None] - P[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    link = 1.6 * float(np.median(d.min(1)))
    from scipy.sparse.csgraph import connected_components

    n, lab = connected_components(d <= link, directed=False)
    big = np.bincount(lab).argmax()
    keep = [r for r, lb in zip(refs, lab, strict=True) if lb == big]
    return keep if len(keep) >= 2 else refs


def spacing(refs: list[RefBox]) -> float:
    """Median nearest-neighbour distance of the references' centroids in x-y (5 cm for fewer than 2)."""
    P = np.array([r.centroid[:2] for r in refs])
    if len(P) < 2:
        return 0.05
    d = np.linalg.norm(P[:, None] - P[None], axis=-1)
    d[np.eye(len(P), dtype=bool)] = np.inf
    return float(np.median(d.min(1)))
