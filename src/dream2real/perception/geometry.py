"""RGB-D geometry for perception: point maps, normals, support planes (fitted, never assumed).

Everything is vectorised over pixels. The support plane is the dominant plane of
the first view (a RANSAC fit refined by least squares), with its normal pointing
toward the camera, so one-frame real scans (camera at the origin, y down) work
the same as simulated ones (z up). Further horizontal surfaces parallel to it
(a shelf's boards, a felt cloth) are found as height peaks of upward-facing
points and treated as support too.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from dream2real.errors import ScanError
from dream2real.scan.camera import Intrinsics


@dataclass
class View:
    """One RGB-D frame prepared for perception (world frame)."""

    index: int
    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 metres, 0 = hole
    pose: np.ndarray  # (4, 4) camera-to-world
    points: np.ndarray  # (H, W, 3) float32 world points (garbage where not valid)
    normals: np.ndarray  # (H, W, 3) float32 world normals facing the camera (0 where unknown)
    valid: np.ndarray  # (H, W) bool: depth reading present

    @property
    def shape(self) -> tuple[int, int]:
        return self.depth.shape  # type: ignore[return-value]

    @property
    def centre(self) -> np.ndarray:
        return self.pose[:3, 3]


def point_map(depth: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """(H, W, 3) camera-frame points of a z-depth image."""
    h, w = depth.shape
    u = (np.arange(w, dtype=np.float32) - np.float32(intr.cx)) / np.float32(intr.fx)
    v = (np.arange(h, dtype=np.float32) - np.float32(intr.cy)) / np.float32(intr.fy)
    z = depth.astype(np.float32)
    return np.stack([u[None, :] * z, v[:, None] * z, z], axis=-1)


def normal_map(ch: np.ndarray, valid: np.ndarray, k: int) -> np.ndarray:
    """Camera-frame normals from central differences over +-k pixels; 0 where a neighbour is missing.

    Normals are flipped to face the camera (n . p < 0). ``ch`` is the point map as (3, H, W) channels, so that
    every step is arithmetic on contiguous images; the result is (H, W, 3).
    """
    h, w = valid.shape
    n = np.zeros((h, w, 3), np.float32)
    if h <= 2 * k or w <= 2 * k:
        return n
    dx = ch[:, k:-k, 2 * k:] - ch[:, k:-k, :-2 * k]
    dy = ch[:, 2 * k:, k:-k] - ch[:, :-2 * k, k:-k]
    ok = valid[k:-k, 2 * k:] & valid[k:-k, :-2 * k] & valid[2 * k:, k:-k] & valid[:-2 * k, k:-k] & valid[k:-k, k:-k]
    # the cross product dx x dy, component by component (np.cross's formula)
    c = np.stack([dx[1] * dy[2] - dx[2] * dy[1], dx[2] * dy[0] - dx[0] * dy[2], dx[0] * dy[1] - dx[1] * dy[0]])
    c /= np.maximum(np.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]), 1e-12)
    # face the camera (flip where n . p > 0) and 0 where a neighbour is missing, in one pass
    mid = ch[:, k:-k, k:-k]
    flip = c[0] * mid[0] + c[1] * mid[1] + c[2] * mid[2] > 0
    c *= np.where(ok, np.where(flip, np.float32(-1), np.float32(1)), np.float32(0))
    n[k:-k, k:-k] = np.moveaxis(c, 0, -1)
    return n


def fill_small_holes(depth: np.ndarray, k: int = 2) -> np.ndarray:
    """Fill missing readings from their valid neighbours where those agree (smooth surface, no depth edge).

    Real sensors drop pixels on dark, shiny or grazing surfaces; small gaps would cut
    objects apart and spoil normals. Holes next to depth edges are left empty.
    """
    valid = depth > 0
    if valid.all() or not valid.any():
        return depth
    size = 2 * k + 1
    cnt = ndimage.uniform_filter(valid.astype(np.float32), size) * size * size
    tot = ndimage.uniform_filter(depth, size) * size * size
    hi = ndimage.maximum_filter(depth, size)
    lo = ndimage.minimum_filter(np.where(valid, depth, np.inf), size)
    mean = tot / np.maximum(cnt, 1)
    ok = ~valid & (cnt >= 0.3 * size * size) & np.isfinite(lo) & (hi - lo < 0.01 + 0.01 * mean)
    out = depth.copy()
    out[ok] = mean[ok]
    return out


def shift(x: np.ndarray, o: int, axis: int) -> np.ndarray:
    """``x`` moved by ``o`` pixels along ``axis`` (out[i] = x[i - o]), edges repeated rather than wrapped."""
    i = np.clip(np.arange(x.shape[axis]) - o, 0, x.shape[axis] - 1)
    return np.take(x, i, axis=axis)


def edges_blurred(depth: np.ndarray, r: int = 2, big: float = 0.03) -> bool:
    """Whether the sensor smears depth edges: most depth changes of ``big`` over ``2r`` pixels are spread over
    several pixels rather than made in one step. Spread: 65-80% on the shared RealSense frames, 20-35% in
    rendered (exact) depth."""
    z = depth.astype(np.float32)
    v = z > 0
    sharp, total = 0, 0
    for axis in (0, 1):
        zs = [shift(z, -i, axis) for i in range(-r, r + 1)]
        ok = np.all([shift(v, -i, axis) for i in range(-r, r + 1)], 0)
        span = np.abs(zs[-1] - zs[0])
        step = np.max([np.abs(zs[i + 1] - zs[i]) for i in range(2 * r)], 0)
        sel = ok & (span > big)
        sharp += int(np.sum(step[sel] > 0.8 * span[sel]))
        total += int(sel.sum())
    return total > 200 and sharp < 0.5 * total


def make_view(index: int, rgb: np.ndarray, depth: np.ndarray, pose: np.ndarray, intr: Intrinsics) -> View:
    depth = np.nan_to_num(depth.astype(np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    depth[depth < 0] = 0
    depth = fill_small_holes(depth)
    valid = depth > 0
    pc = point_map(depth, intr)
    k = max(1, int(round(intr.width / 320)))
    # smooth the point map over valid pixels for normals only (sensor noise and 1 mm quantisation)
    wsum = ndimage.uniform_filter(valid.astype(np.float32), 2 * k + 1)
    den = np.maximum(wsum, 1e-6)
    pcs = np.stack([ndimage.uniform_filter(pc[..., i] * valid, 2 * k + 1) / den for i in range(3)])
    nc = normal_map(pcs, valid & (wsum > 0.99), k)
    R, t = pose[:3, :3].astype(np.float32), pose[:3, 3].astype(np.float32)
    pw = pc @ R.T
    pw += t
    nw = nc @ R.T
    return View(index, rgb, depth, pose, pw.astype(np.float32, copy=False), nw.astype(np.float32, copy=False), valid)


# ------------------------------------------------------------------ planes


def fit_plane_lsq(pts: np.ndarray) -> np.ndarray:
    """Least-squares plane: the normal is the scatter matrix's least eigenvector (the smallest singular
    vector of the centred points, from a 3x3 eigenproblem instead of an SVD of all N points)."""
    c = pts.mean(0)
    q = pts - c
    _, vec = np.linalg.eigh((q.T @ q).astype(np.float64))
    n = vec[:, 0].astype(pts.dtype)
    return np.append(n, -n @ c)


def ransac_plane(pts: np.ndarray, thr: float, rng: np.random.Generator,
                 iters: int = 300) -> tuple[np.ndarray, np.ndarray]:
    """Dominant plane of (N, 3) points: (plane (4,), inlier mask). Batched hypotheses, no Python loop per point."""
    n = len(pts)
    if n < 3:
        raise ScanError("too few depth readings to find a support plane")
    sub = pts if n <= 20000 else pts[rng.choice(n, 20000, replace=False)]
    idx = rng.integers(0, len(sub), size=(iters, 3))
    a, b, c = sub[idx[:, 0]], sub[idx[:, 1]], sub[idx[:, 2]]
    nrm = np.cross(b - a, c - a)
    ln = np.linalg.norm(nrm, axis=1)
    good = ln > 1e-9
    nrm, a = nrm[good] / ln[good, None], a[good]
    if not len(nrm):
        raise ScanError("depth points are degenerate (all on a line); cannot find a support plane")
    d = -np.sum(nrm * a, axis=1)
    best, best_count = 0, -1
    for s in range(0, len(nrm), 64):  # chunks keep memory at 64 x 20000
        dist = np.abs(sub @ nrm[s:s + 64].T + d[s:s + 64])
        counts = (dist < thr).sum(0)
        j = int(np.argmax(counts))
        if counts[j] > best_count:
            best, best_count = s + j, int(counts[j])
    plane = np.append(nrm[best], d[best])
    for _ in range(3):  # refine on all points
        inl = np.abs(pts @ plane[:3] + plane[3]) < thr
        if inl.sum() < 3:
            break
        plane = fit_plane_lsq(pts[inl])
    inl = np.abs(pts @ plane[:3] + plane[3]) < thr
    return plane, inl


def orient_plane(plane: np.ndarray, toward: np.ndarray) -> np.ndarray:
    """Flip the plane so ``toward`` (e.g. the camera centre) is on its positive side."""
    plane = plane / np.linalg.norm(plane[:3])
    return -plane if plane[:3] @ toward + plane[3] < 0 else plane


def plane_basis(normal: np.ndarray) -> np.ndarray:
    """(2, 3) orthonormal in-plane axes."""
    a = np.array([1.0, 0, 0]) if abs(normal[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = np.cross(normal, a)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(normal, e1)])


@dataclass
class SupportSurface:
    """A horizontal surface parallel to the main support: the plane at ``height`` above it, within a 2-D hull."""

    height: float
    hull: np.ndarray  # (K, 2) convex hull in the main plane's in-plane coordinates
    area: float


@dataclass
class Support:
    plane: np.ndarray  # (4,) unit normal toward the camera of the first view
    thr: float  # inlier distance used (metres)
    sigma: float  # robust noise estimate of plane residuals
    basis: np.ndarray  # (2, 3)
    hull: np.ndarray  # (K, 2) hull of the main plane's inliers (where the table is)
    surfaces: list[SupportSurface] = field(default_factory=list)  # further parallel surfaces (shelf boards)
    z_ref: float = 1.0  # median range of the table's inliers, where sigma was measured

    def threshold(self, depth: np.ndarray | float) -> np.ndarray:
        """Support inlier distance at a given range: sensor noise grows about as depth squared."""
        z = np.asarray(depth, np.float32)
        return np.maximum(np.float32(self.thr), np.float32(3.0 * self.sigma) * (z / np.float32(self.z_ref)) ** 2)

    @property
    def raised(self) -> float:
        """Height above the table from which a background surface is a raised one (a shelf's board, a cloth's
        rail), not the table: twice the inlier distance, and at least 8 mm, so the floor of a tray or a
        placemat a few mm up, seen now that thin objects are foreground, is not furniture."""
        return max(2.0 * self.thr, 0.008)

    def height(self, pts: np.ndarray) -> np.ndarray:
        return pts @ self.plane[:3].astype(np.float32) + np.float32(self.plane[3])

    def to_plane2d(self, pts: np.ndarray) -> np.ndarray:
        return pts @ self.basis.T.astype(np.float32)

    def background_mask(self, view: View) -> np.ndarray:
        """Pixels that are support surface, or below the support (floor): not objects."""
        h = self.height(view.points)
        cosang = view.normals @ self.plane[:3].astype(np.float32)
        bg = ~view.valid | (h < self.threshold(view.depth))
        # faces up, or normal unknown; loose, since normals smear where an object stands on the surface
        flat = (cosang > 0.5) | (np.abs(view.normals).sum(-1) == 0)
        if self.surfaces:
            p2 = self.to_plane2d(view.points)
            for s in self.surfaces:
                near = np.abs(h - s.height) < self.thr
                cand = near & flat & view.valid
                if cand.any():
                    inside = np.zeros_like(cand)
                    inside[cand] = points_in_hull(p2[cand], s.hull, margin=0.01)
                    bg |= inside
        return bg


def points_in_hull(p: np.ndarray, hull: np.ndarray, margin: float = 0.0, many: bool | None = None) -> np.ndarray:
    """(N,) whether 2-D points lie inside a convex polygon (counter-clockwise), grown by ``margin``.

    ``many`` (default: more than 20,000 points) picks shapely's test, whose margin rounds the corners, over
    the edge-by-edge one, whose margin does not; a caller testing part of a larger set passes the set's."""
    if len(hull) < 3:
        return np.zeros(len(p), bool)
    if many is None:
        many = len(p) > 20000
    if many:  # shapely's vectorised test is much faster than edge-by-edge numpy
        import shapely

        poly = shapely.Polygon(hull)
        if margin:
            poly = poly.buffer(margin)
        return shapely.contains_xy(poly, p[:, 0].astype(np.float64), p[:, 1].astype(np.float64))
    a = hull
    b = np.roll(hull, -1, axis=0)
    e = b - a
    ln = np.linalg.norm(e, axis=1)
    # signed distance to each edge's line, positive inside for counter-clockwise order
    cross = (e[:, 0][None] * (p[:, 1][:, None] - a[:, 1][None]) - e[:, 1][None] * (p[:, 0][:, None] - a[:, 0][None]))
    return np.all(cross / np.maximum(ln, 1e-12)[None] >= -margin, axis=1)


def convex_hull_2d(p: np.ndarray) -> tuple[np.ndarray, float]:
    from scipy.spatial import ConvexHull, QhullError

    if len(p) < 3:
        return np.zeros((0, 2)), 0.0
    try:
        h = ConvexHull(p)
    except (QhullError, ValueError):
        return np.zeros((0, 2)), 0.0
    return p[h.vertices], float(h.volume)  # scipy orders 2-D hull vertices counter-clockwise


def _largest_component(mask: np.ndarray) -> np.ndarray:
    lab, n = ndimage.label(mask)
    if n <= 1:
        return mask
    sizes = np.bincount(lab.ravel(), minlength=n + 1)[1:]  # pixels per component (ndimage.sum's, faster)
    return lab == (1 + int(np.argmax(sizes)))


def find_support(view: View, min_height: float, rng: np.random.Generator | None = None) -> Support:
    """Fit the main support plane and further parallel support surfaces in ``view``."""
    rng = rng or np.random.default_rng(0)
    pts = view.points[view.valid]
    if len(pts) < 500:
        raise ScanError(f"view {view.index} has only {len(pts)} depth readings; cannot find the support plane "
                        "(is the depth image empty or all holes?)")
    z_med = float(np.median(view.depth[view.valid]))
    # RANSAC tolerance grows with range: sensor noise and quantisation of real depth grow ~ z^2
    thr = max(min_height, 0.0025 + 0.0025 * z_med * z_med)
    plane, inl = ransac_plane(pts, thr, rng)
    plane = orient_plane(plane, view.centre)
    cands = [(plane, inl)]
    # a second parallel plane closer to the camera with comparable support (table above a floor)
    rest = ~inl
    if rest.sum() > 1000:
        p2, inl2 = ransac_plane(pts[rest], thr, rng)
        p2 = orient_plane(p2, view.centre)
        if abs(p2[:3] @ plane[:3]) > 0.97 and inl2.sum() > 0.5 * inl.sum() and (p2[3] - plane[3]) < -0.1 \
                and p2[:3] @ plane[:3] > 0:
            full = np.zeros(len(pts), bool)
            full[np.flatnonzero(rest)[inl2]] = True
            cands.append((p2, full))
            plane, inl = p2, full
    frac = inl.mean()
    if frac < 0.08:
        raise ScanError(f"no support plane found in view {view.index} (best plane holds {frac:.0%} of the depth "
                        "points); perception needs a table or other flat support in view")
    res = pts[inl] @ plane[:3] + plane[3]
    sigma = float(1.4826 * np.median(np.abs(res - np.median(res))))
    # final inlier distance: a few sigma of the real noise, at least min_height
    thr_f = max(min_height, 3.0 * sigma)
    basis = plane_basis(plane[:3])
    inl_img = np.zeros(view.shape, bool)
    inl_img[view.valid] = np.abs(pts @ plane[:3] + plane[3]) < max(thr_f, 0.5 * thr)
    table = _largest_component(inl_img)
    hull, _ = convex_hull_2d((view.points[table] @ basis.T)[:: max(1, int(table.sum() // 20000))])
    z_in = view.depth[view.valid][inl]
    sup = Support(plane.astype(np.float64), float(thr_f), sigma, basis, hull, z_ref=float(np.median(z_in)))
    sup.surfaces = _find_surfaces(view, sup)
    return sup


def extend_table_hull(views: list[View], support: Support, per_view: int = 20000) -> None:
    """Grow ``support.hull`` (the table's extent, first measured in the first view) by the table seen in every
    view: an object standing on a part of the table the first view does not show is still over the table.
    As in :func:`find_support`, the table in a view is its largest connected patch of plane inliers (other
    surfaces at the table's height, beyond it, are not the table)."""
    n = support.plane[:3].astype(np.float32)
    parts = [support.hull] if len(support.hull) else []
    for v in views:
        h = support.height(v.points)
        on = _largest_component(v.valid & (np.abs(h) < support.thr) & ((v.normals @ n) > 0.9))
        if on.sum() < 500:
            continue
        idx = np.flatnonzero(on)
        p2 = support.to_plane2d(v.points.reshape(-1, 3)[idx[:: max(1, len(idx) // per_view)]]).astype(np.float64)
        # the hull of the union is the hull of the views' hulls: each view is reduced to its own first
        hv, _ = convex_hull_2d(p2)
        parts.append(hv if len(hv) >= 3 else p2)
    if parts:
        hull, _ = convex_hull_2d(np.concatenate(parts))
        if len(hull) >= 3:
            support.hull = hull


def support_frame(view: View, support: Support, max_tilt_deg: float = 10.0) -> np.ndarray | None:
    """The (4, 4) transform from ``view``'s world frame to a support-aligned one, or None if its z is up already.

    Imagination samples poses on a grid whose z is up (yaws about z, heights above the table), so a scan
    whose world is a camera frame (a one-frame capture, camera at the origin: y down, z forward) is
    perceived in a frame with z along the support's normal, the origin on the support where the first
    view's optical axis meets it, and x along that axis projected onto the support (away from the camera).
    """
    n = support.plane[:3].astype(np.float64)
    if n[2] >= np.cos(np.deg2rad(max_tilt_deg)):
        return None
    c = view.pose[:3, 3].astype(np.float64)
    f = view.pose[:3, 2].astype(np.float64)  # optical axis (OpenCV: camera z)
    x = f - (f @ n) * n
    if np.linalg.norm(x) < 1e-6:  # looking straight down: the image's up direction is "forward"
        x = -view.pose[:3, 1].astype(np.float64)
        x = x - (x @ n) * n
    x /= np.linalg.norm(x)
    denom = f @ n
    t = -(c @ n + float(support.plane[3])) / denom if abs(denom) > 1e-6 else 0.0
    origin = c + max(t, 0.0) * f
    origin = origin - (origin @ n + float(support.plane[3])) * n  # on the plane
    R = np.stack([x, np.cross(n, x), n])  # rows: the new axes in world coordinates
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = -R @ origin
    return T


def transform_view(view: View, T: np.ndarray) -> View:
    """``view`` with its world frame moved by the rigid transform ``T`` (new-from-old)."""
    R, t = T[:3, :3].astype(np.float32), T[:3, 3].astype(np.float32)
    return View(view.index, view.rgb, view.depth, T @ view.pose, (view.points @ R.T + t).astype(np.float32),
                (view.normals @ R.T).astype(np.float32), view.valid)


def _find_surfaces(view: View, sup: Support) -> list[SupportSurface]:
    """Height peaks of upward-facing points above the support, big enough to be furniture, not object tops."""
    h = sup.height(view.points)
    up = view.valid & (h > sup.raised) & ((view.normals @ sup.plane[:3].astype(np.float32)) > 0.95)
    if up.sum() < 200:
        return []
    bin_w = max(sup.thr, 0.003)
    hv = h[up]
    edges = np.arange(hv.min(), hv.max() + 2 * bin_w, bin_w)
    if len(edges) < 2:
        return []
    hist, _ = np.histogram(hv, edges)
    out: list[SupportSurface] = []
    order = np.argsort(-hist)
    used = np.zeros(len(hist), bool)
    p2 = sup.to_plane2d(view.points)
    for b in order[:6]:
        if used[max(0, b - 2): b + 3].any() or hist[b] < 200:
            continue
        used[b] = True
        lo, hi = edges[max(0, b - 1)], edges[min(len(edges) - 1, b + 2)]
        sel = up & (h >= lo) & (h < hi)
        sel = _largest_component(sel)
        hull, area = convex_hull_2d(p2[sel][:: max(1, int(sel.sum() // 5000))])
        if len(hull) < 3:
            continue
        ext = np.ptp(hull, axis=0)
        # furniture-sized: at least 0.05 m^2 and 0.25 m long (a cookie box top is neither)
        if area >= 0.05 and ext.max() >= 0.25:
            out.append(SupportSurface(float(np.median(h[sel])), hull, area))
    return out
