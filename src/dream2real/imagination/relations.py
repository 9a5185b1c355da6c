"""Offline geometric scoring of a TaskSpec's spatial relation on imagined arrangements.

Every relation is a graded score in [0, 1] (smooth, so the search and the smoothing see a
landscape rather than a 0/1 plateau), computed from the moved object's bounding box at the
candidate pose and the references' centroids/boxes from the SceneModel. Directions follow the
first scan camera: *front* is toward it (smaller horizontal distance; for a near-overhead camera,
toward the bottom of its image, where the robot stands), *left/right* as seen in its image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dream2real.errors import UserError
from dream2real.perception.model import SceneModel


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


def _g(x, s):
    return np.exp(-0.5 * (np.asarray(x) / s) ** 2)


def _sig(x, s):
    return 1.0 / (1.0 + np.exp(-np.clip(np.asarray(x) / s, -50, 50)))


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
    A = _principal_axes(q)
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


def _footprint(points: np.ndarray) -> np.ndarray | None:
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


def _principal_axes(q: np.ndarray) -> np.ndarray:
    from dream2real.imagination.poses import principal_axes

    return principal_axes(q)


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
    pref = _g(tilt, np.deg2rad(15)) * _sig(0.5 - rel_c, 0.02)
    return floor + (1.0 - floor) * pref


class RelationGeometry:
    """Precomputed references and camera directions for one task."""

    def __init__(self, model: SceneModel, relation_type: str, references: list[int]) -> None:
        self.type = relation_type
        try:
            objs = [model.object(i) for i in references]
        except KeyError as exc:
            raise UserError(f"the relation refers to object id {exc} which is not in the scene model") from None
        if not objs and relation_type not in ("row", "triangle", "x_shape"):
            raise UserError(f"relation {relation_type!r} needs a reference object")
        self.refs = [RefBox(o.centroid.astype(np.float64), *(b.astype(np.float64) for b in o.bbox)) for o in objs]
        self.cameras = np.array([p[:3, 3] for p in model.poses], np.float64).reshape(-1, 3)
        if relation_type == "row":  # line up whole objects, not their seen sides
            for r, o in zip(self.refs, objs, strict=True):
                r.centroid = r.centroid + amodal_offset(o.points, self.cameras)
        self.all_refs = list(self.refs)
        self.hulls = [_footprint(o.points) for o in objs[:1]] + [None] * max(0, len(objs) - 1)
        if relation_type in ("row", "triangle", "x_shape") and len(self.refs) > 2:
            self.refs = self._pattern_members(self.refs)
        cam = model.poses[0]
        eye = cam[:3, 3]
        axis = cam[:3, 2]
        self.right = self._horizontal(cam[:3, 0], np.array([0.0, -1.0]))
        self.overhead = abs(axis[2]) > np.cos(np.deg2rad(30))
        down = self._horizontal(cam[:3, 1], np.array([-1.0, 0.0]))
        self.eye = eye
        self.image_down = down

    def references_stand(self) -> bool:
        """A row of references that are taller than wide (bottles standing): the movable should stand too."""
        if self.type != "row" or not self.refs:
            return False
        ext = np.mean([r.hi - r.lo for r in self.refs], axis=0)
        return bool(ext[2] > 1.2 * ext[:2].max())

    @staticmethod
    def _horizontal(v: np.ndarray, fallback: np.ndarray) -> np.ndarray:
        h = np.asarray(v[:2], float)
        n = np.linalg.norm(h)
        return h / n if n > 1e-6 else fallback

    def front_dir(self, ref: RefBox) -> np.ndarray:
        if self.overhead:
            return self.image_down
        return self._horizontal(self.eye[:2] - ref.centroid[:2], self.image_down)

    # ------------------------------------------------------------------ scoring
    def score(self, c: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Scores of N candidates: moved centroid c (N, 3) and moved bbox lo/hi (N, 3)."""
        fn = getattr(self, f"_{self.type}", None)
        if fn is None:
            raise UserError(f"the offline relations scorer does not handle relation {self.type!r}; use --scorer clip")
        return np.clip(np.asarray(fn(c, lo, hi), np.float64), 0.0, 1.0)

    def _level(self, lo, ref: RefBox, s=0.012):
        """Resting at the reference's level (same support; a goal floating a grid step above it scores less)."""
        return _g(lo[:, 2] - ref.lo[2], s)

    def _gap(self, lo, hi, ref: RefBox):
        """Signed horizontal gap between boxes (negative when footprints overlap)."""
        gx = np.maximum(ref.lo[0] - hi[:, 0], lo[:, 0] - ref.hi[0])
        gy = np.maximum(ref.lo[1] - hi[:, 1], lo[:, 1] - ref.hi[1])
        pos = np.sqrt(np.maximum(gx, 0) ** 2 + np.maximum(gy, 0) ** 2)
        return np.where((gx < 0) & (gy < 0), np.maximum(gx, gy), pos)

    def _inside(self, c, lo, hi):
        r = self.refs[0]
        d = np.linalg.norm(c[:, :2] - r.center[:2], axis=1)
        s = max(0.3 * float(r.half[:2].min()), 0.01)
        below_rim = _sig(r.hi[2] - c[:, 2], 0.01)
        low = _g(lo[:, 2] - r.lo[2], max(0.5 * float(r.hi[2] - r.lo[2]), 0.01))
        return _g(d, s) * below_rim * (0.5 + 0.5 * low)

    def _on(self, c, lo, hi):
        r = self.refs[0]
        d = np.linalg.norm(c[:, :2] - r.center[:2], axis=1)
        return _g(d, max(0.4 * float(r.half[:2].min()), 0.01)) * _g(lo[:, 2] - r.hi[2], 0.015)

    def _under(self, c, lo, hi):
        r = self.refs[0]
        d = np.linalg.norm(c[:, :2] - r.center[:2], axis=1)
        return _g(d, max(0.4 * float(r.half[:2].min()), 0.01)) * _sig(r.lo[2] - hi[:, 2], 0.01)

    def _rim_distance(self, xy: np.ndarray, k: int = 0) -> np.ndarray:
        """Signed horizontal distance of points (N, 2) to reference k's footprint (the convex hull of its
        points in x-y; negative inside). Falls back to its box when it has too few points."""
        hull = self.hulls[k]
        if hull is None:
            r = self.refs[k]
            lo, hi = r.lo[:2], r.hi[:2]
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

    def _beside(self, c, lo, hi):
        r = self.refs[0]
        # the moved object's centre 2 cm plus its own half-size from the reference's rim (its footprint, so
        # a round bowl is not treated as its box: diagonal goals would be too far from the rim)
        centre = 0.5 * (lo + hi)[:, :2]
        half = 0.25 * ((hi - lo)[:, 0] + (hi - lo)[:, 1])
        return _g(self._rim_distance(centre) - half - 0.02, 0.02) * self._level(lo, r)

    def _near(self, c, lo, hi):
        r = self.refs[0]
        g = self._gap(lo, hi, r)
        return np.exp(-np.maximum(g, 0) / 0.06) * _sig(g + 0.005, 0.004) * self._level(lo, r)

    def _directional(self, c, lo, hi, direction: np.ndarray, r: RefBox):
        # box centres on both sides: the half extents below are the boxes' (a centroid lies toward the cameras)
        rel = 0.5 * (lo + hi)[:, :2] - r.center[:2]
        a = rel @ direction
        lat = rel @ np.array([-direction[1], direction[0]])
        half_sum = np.abs(direction) @ r.half[:2] + np.abs((hi - lo)[:, :2] * 0.5) @ np.abs(direction)
        width = max(float(np.abs(np.array([-direction[1], direction[0]])) @ r.half[:2]), 0.02)
        return _g(a - half_sum - 0.015, 0.02) * _g(lat, width) * self._level(lo, r)

    def _in_front_of(self, c, lo, hi):
        r = self.refs[0]
        return self._directional(c, lo, hi, self.front_dir(r), r)

    def _behind(self, c, lo, hi):
        r = self.refs[0]
        return self._directional(c, lo, hi, -self.front_dir(r), r)

    def _right_of(self, c, lo, hi):
        return self._directional(c, lo, hi, self.right, self.refs[0])

    def _left_of(self, c, lo, hi):
        return self._directional(c, lo, hi, -self.right, self.refs[0])

    def _between(self, c, lo, hi):
        if len(self.refs) < 2:
            return self._near(c, lo, hi)
        a, b = self.refs[0].centroid[:2], self.refs[1].centroid[:2]
        mid, ab = 0.5 * (a + b), b - a
        L = max(float(np.linalg.norm(ab)), 1e-3)
        u = ab / L
        rel = c[:, :2] - mid
        along, lat = rel @ u, rel @ np.array([-u[1], u[0]])
        return _g(along, 0.2 * L) * _g(lat, 0.025) * self._level(lo, self.refs[0])

    # ------------------------------------------------------------------ patterns
    @staticmethod
    def _pattern_members(refs: list[RefBox]) -> list[RefBox]:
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

    def _spacing(self) -> float:
        P = np.array([r.centroid[:2] for r in self.refs])
        if len(P) < 2:
            return 0.05
        d = np.linalg.norm(P[:, None] - P[None], axis=-1)
        d[np.eye(len(P), dtype=bool)] = np.inf
        return float(np.median(d.min(1)))

    def _row(self, c, lo, hi):
        if len(self.refs) < 2:
            return self._beside(c, lo, hi)
        P = np.array([r.centroid for r in self.refs])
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
        ext_ref = np.mean([r.hi - r.lo for r in self.refs], axis=0)
        ext = hi - lo
        shape = _g(np.linalg.norm(ext - ext_ref, axis=1), 0.2 * float(np.linalg.norm(ext_ref)) + 1e-3)
        level = RefBox(m, np.array([0, 0, np.mean([r.lo[2] for r in self.refs])]), m)
        return _g(dist, 0.3 * d) * shape * self._level(lo, level)

    def _symmetric(self, c, k: int):
        """Completes a k-fold rotationally symmetric pattern with the references (in x-y)."""
        P = np.array([r.centroid[:2] for r in self.refs])
        d = self._spacing()
        n = len(c)
        out = np.empty(n)
        ang = 2 * np.pi / k
        rot = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
        zref = np.mean([r.centroid[2] for r in self.refs])
        for s in range(0, n, 4096):
            cc = c[s:s + 4096, :2]
            S = np.concatenate([np.broadcast_to(P, (len(cc), *P.shape)), cc[:, None]], axis=1)  # (b, n+1, 2)
            m = S.mean(1, keepdims=True)
            Sr = (S - m) @ rot.T + m
            dist = np.linalg.norm(Sr[:, :, None] - S[:, None], axis=-1).min(2)
            out[s:s + 4096] = dist.mean(1)
        return np.exp(-out / (0.15 * d)) * _g(c[:, 2] - zref, 0.02)

    def _lattice_gaps(self, k: int) -> tuple[np.ndarray, float] | None:
        """Empty site(s) of the pattern fitted on a lattice to the references, and the spacing.

        ``k`` = 3: hollow triangle on a triangular lattice (sides at 60 degrees); ``k`` = 4: an X of two
        perpendicular diagonals on a square lattice. Spacing = the median nearest-neighbour distance;
        orientation = the circular mean of the nearest-neighbour directions (mod 60 / 90 degrees);
        the lattice origin is the reference with the most others on the lattice through it. Then every
        size and placement of the template on the lattice is tried: the best covers the most on-lattice
        references with one site left empty (references off the lattice or off the template, such as
        stray balls, are ignored). None when fewer than 3 references fit.
        """
        P = np.array([r.centroid[:2] for r in self.refs])
        if len(P) < 3:
            return None
        d = self._spacing()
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

    def _pattern(self, c, k: int):
        if not hasattr(self, "_gaps_cache"):
            self._gaps_cache = {}
        if k not in self._gaps_cache:
            self._gaps_cache[k] = self._lattice_gaps(k)
        fit = self._gaps_cache[k]
        if fit is None:
            return self._symmetric(c, k)
        gaps, d = fit
        zref = np.mean([r.centroid[2] for r in self.refs])
        dist = np.linalg.norm(c[:, None, :2] - gaps[None], axis=-1).min(1)
        return _g(dist, 0.25 * d) * _g(c[:, 2] - zref, 0.02)

    def _triangle(self, c, lo, hi):
        return self._pattern(c, 3)

    def _x_shape(self, c, lo, hi):
        return self._pattern(c, 4)
