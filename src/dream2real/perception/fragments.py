"""Object-level clean-up of a first-view segmentation: edge slivers and the insides of round containers.

Pixel links (:mod:`dream2real.perception.segment`) decide locally; some mistakes only show
on whole segments:

- a real sensor smears depth across an object's silhouette, so a band of table pixels
  beside it rises a centimetre or two above the plane: a thin, low *sliver* next to a
  taller object. It is neither object nor table, and is dropped;
- looking into a bowl or mug, its inside is seen over the near rim, a depth step away from
  the outer wall; where the rim is thin and blurred the inside and the outside become two
  segments. Together their top edges trace one circle or rectangle (the rim of a bowl, a box),
  both lie within it, and one of them faces inward or up: that pair is one container. A can standing in a bowl is
  not: it rises above the rim or breaks the circle, and its surface faces outward;
- an object standing on another (a can on a tin) meets it at a concave crease with little
  colour change, so the links do not cut there. The lower one's top shows as a flat ledge
  well above the table at the foot of a tall surface rising from it: the segment is cut at
  the ledge's height when what rises above it is tall, a good share of the segment, and
  stands within the lower part's footprint (a drill's body overhangs its battery; a
  bottle's shoulders slope and its cap is small; a bowl's floor lies low).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from dream2real.perception.geometry import Support, View, convex_hull_2d, points_in_hull


def refine_objects(view: View, support: Support, lab: np.ndarray, blurred: bool) -> tuple[np.ndarray, list[list[int]]]:
    """Drop edge slivers (``blurred`` sensors only) and merge container insides into their walls.

    Returns the new compact label image and, per new object, the old labels it is made of.
    """
    lab = lab.copy()
    n = int(lab.max())
    if n == 0:
        return lab, []
    w = lab.shape[1]
    k = max(1, int(round(w / 320)))
    groups = {i: [i] for i in range(1, n + 1)}
    stats = _Stats(view, support)
    if blurred:
        for a in _slivers(lab, stats, k):
            lab[lab == a] = 0
            groups.pop(a)
    merged = True
    while merged:  # few objects: re-pair after every merge, the merged shape decides the next
        merged = False
        for a, b in _adjacent_pairs(lab, k):
            if _one_container(lab, stats, a, b):
                lab[lab == b] = a
                groups[a] += groups.pop(b)
                stats.forget(a, b)
                merged = True
                break
    order = sorted(groups)
    remap = np.zeros(n + 1, lab.dtype)
    remap[order] = np.arange(1, len(order) + 1)
    lab, groups = remap[lab], [groups[i] for i in order]
    for i in range(1, len(groups) + 1):  # a split piece comes from the same old labels as its segment
        top = _stacked_top(lab == i, stats, k)
        if top is not None:
            lab[top] = len(groups) + 1
            groups.append(list(groups[i - 1]))
    return lab, groups


class _Stats:
    """Per-segment points, heights, table-plane footprints and normals (cached until a merge)."""

    def __init__(self, view: View, support: Support) -> None:
        self.view, self.support = view, support
        self._cache: dict[int, tuple[np.ndarray, ...]] = {}
        self.h_all = support.height(view.points)
        self.p2_all = support.to_plane2d(view.points)

    def get(self, lab: np.ndarray, i: int) -> tuple[np.ndarray, ...]:
        if i not in self._cache:
            m = lab == i
            self._cache[i] = (m, self.view.points[m], self.h_all[m], self.p2_all[m], self.view.normals[m])
        return self._cache[i]

    def forget(self, *ids: int) -> None:
        for i in ids:
            self._cache.pop(i, None)


def _adjacent_pairs(lab: np.ndarray, k: int) -> list[tuple[int, int]]:
    """Pairs of labels within ``k + 1`` pixels of each other in the image (a blur gap of unlabelled pixels)."""
    r = k + 1
    h, w = lab.shape
    pad = np.pad(lab, r)
    found = []
    for dy in range(0, r + 1):  # half the window: each offset and its mirror give the same pairs
        for dx in range(-r, r + 1):
            if dy == 0 and dx <= 0:
                continue
            o = pad[r + dy:r + dy + h, r + dx:r + dx + w]
            sel = (lab > 0) & (o > 0) & (o != lab)
            found.append(np.stack([np.minimum(lab[sel], o[sel]), np.maximum(lab[sel], o[sel])], 1))
    pairs = np.unique(np.concatenate(found), axis=0) if found else np.zeros((0, 2), int)
    return [(int(x), int(y)) for x, y in pairs]


def _slivers(lab: np.ndarray, stats: _Stats, k: int) -> list[int]:
    """Segments that are thin (gone under an erosion of radius 2k), low (under 70% of the height of a taller
    neighbour they touch) and smaller than it: depth smeared off that neighbour's silhouette."""
    out = []
    disk = _disk(2 * k)
    sl = ndimage.find_objects(lab)
    for i, s in enumerate(sl, start=1):
        if s is None:
            continue
        m = lab[s] == i
        if ndimage.binary_erosion(np.pad(m, 2 * k), disk).sum() >= 0.2 * m.sum():
            continue
        _, _, h, _, _ = stats.get(lab, i)
        ys, xs = s
        r = 3 * k
        y0, x0 = max(0, ys.start - r), max(0, xs.start - r)
        sub = lab[y0:ys.stop + r, x0:xs.stop + r]
        ring = ndimage.binary_dilation(sub == i, iterations=r) & (sub > 0) & (sub != i)
        for j in np.unique(sub[ring]):
            _, _, hj, _, _ = stats.get(lab, int(j))
            if len(hj) > len(h) and float(h.max()) < 0.7 * float(hj.max()):
                out.append(i)
                break
    return out


def _disk(r: int) -> np.ndarray:
    y, x = np.mgrid[-r:r + 1, -r:r + 1]
    return x * x + y * y <= r * r


def _one_container(lab: np.ndarray, stats: _Stats, a: int, b: int, joined: float = 0.02) -> bool:
    ma, pa, ha, fa, na = stats.get(lab, a)
    mb, pb, hb, fb, nb = stats.get(lab, b)
    if min(len(pa), len(pb)) < 20:
        return False
    # joined somewhere: a few of one's points (1%, at least 5) within ``joined`` of the other (a rim, not a gap)
    small, big = (pa, pb) if len(pa) < len(pb) else (pb, pa)
    # (bounded: only distances up to ``joined`` matter, and the tree stops searching there)
    d, _ = cKDTree(big).query(small, k=1, distance_upper_bound=joined * 1.001)
    if float(np.partition(d, max(5, len(d) // 100))[max(5, len(d) // 100)]) > joined:
        return False
    # the rim: the union's top band traces one circle in the table plane; both reach it (the inside's wall
    # rises to the rim, as the outer wall does; a short can standing in the bowl does not)
    h = np.concatenate([ha, hb])
    f = np.concatenate([fa, fb]).astype(np.float64)
    band, _ = _top_band(h)
    if band[:len(ha)].sum() < 10 or band[len(ha):].sum() < 10:
        return False
    circ = _fit_circle(f[band])
    if circ is not None:
        c, r = circ

        def within(fp: np.ndarray) -> np.ndarray:
            return np.linalg.norm(fp - c, axis=1) <= r + 0.01
    else:  # a box or a basket: the rim traces a rectangle
        rect = _fit_rectangle(f[band])
        if rect is None:
            return False
        c, corners = rect

        def within(fp: np.ndarray) -> np.ndarray:
            return points_in_hull(fp.astype(np.float64), corners, margin=0.01)
    # both inside the rim (a segment behind the container, touching it, lies outside)
    for fp in (fa, fb):
        if np.mean(within(fp)) < 0.85:
            return False
    # one of them is the inside: faces up (the floor) or toward the rim's axis (the inner wall)
    for fp, n in ((fa, na), (fb, nb)):
        ok = np.abs(n).sum(-1) > 0
        if ok.sum() >= 20:
            inward, up = facing_inside(n[ok], fp[ok], c, stats.support)
            if np.mean(inward | up) >= 0.6:
                return True
    return False


def _top_band(h: np.ndarray) -> tuple[np.ndarray, float]:
    """The points within a centimetre (or a tenth of the height) of the top, and the top's height: the 99th
    percentile, robust to a few noisy high points."""
    top = float(np.percentile(h, 99))
    return (h >= top - max(0.01, 0.1 * top)) & (h <= top), top


def rim_circle(h: np.ndarray, f2: np.ndarray) -> tuple[np.ndarray, float, float] | None:
    """(centre, radius, height) of the rim of an open round container: its top band (heights ``h`` above
    the support) traces a circle in the support plane (``f2``, in-plane coordinates); None otherwise."""
    if len(h) < 20:
        return None
    band, top = _top_band(h)
    circ = _fit_circle(f2[band].astype(np.float64))
    return None if circ is None else (circ[0], circ[1], top)


def facing_inside(n: np.ndarray, f2: np.ndarray, centre: np.ndarray, support: Support
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Per point with normal ``n`` at in-plane position ``f2``: (faces the vertical axis through ``centre``,
    faces up)."""
    up = support.plane[:3].astype(np.float32)
    toward = centre[None, :] - f2
    toward = toward / np.maximum(np.linalg.norm(toward, axis=1, keepdims=True), 1e-9)
    inward = np.sum((n @ support.basis.T.astype(np.float32)) * toward, axis=1) > 0.3
    return inward, n @ up > 0.7


def _fit_circle(p: np.ndarray, min_r: float = 0.02, max_r: float = 0.2) -> tuple[np.ndarray, float] | None:
    """Least-squares circle (Kasa) through 2-D points, or None unless it is a good fit of a plausible rim
    over at least a third of the circumference."""
    if len(p) < 20:
        return None
    A = np.c_[2 * p, np.ones(len(p))]
    sol, *_ = np.linalg.lstsq(A, (p * p).sum(1), rcond=None)
    c = sol[:2]
    r2 = sol[2] + c @ c
    if r2 <= 0:
        return None
    r = float(np.sqrt(r2))
    if not (min_r <= r <= max_r):
        return None
    res = np.linalg.norm(p - c, axis=1) - r
    if float(np.sqrt(np.mean(res * res))) > max(0.004, 0.12 * r):
        return None
    ang = np.sort(np.arctan2(p[:, 1] - c[1], p[:, 0] - c[0]))
    gaps = np.diff(np.r_[ang, ang[0] + 2 * np.pi])
    if 2 * np.pi - gaps.max() < 2 * np.pi / 3:
        return None
    return c, r


def _fit_rectangle(p: np.ndarray, min_side: float = 0.04, max_side: float = 0.5
                   ) -> tuple[np.ndarray, np.ndarray] | None:
    """(centre, (4, 2) counter-clockwise corners) of the rectangle a box's rim traces through 2-D points, or
    None unless the points lie along its edges (not filling it: a rim is a loop) on at least three sides."""
    if len(p) < 20:
        return None
    hull, _ = convex_hull_2d(p)
    if len(hull) < 3:
        return None
    best = None
    for i in range(len(hull)):  # the minimum-area rectangle has a side along a hull edge
        e = hull[(i + 1) % len(hull)] - hull[i]
        n = np.linalg.norm(e)
        if n < 1e-9:
            continue
        u = e / n
        R = np.array([u, [-u[1], u[0]]])
        q = p @ R.T
        lo, hi = q.min(0), q.max(0)
        area = float(np.prod(hi - lo))
        if best is None or area < best[0]:
            best = (area, R, lo, hi)
    _, R, lo, hi = best
    side = hi - lo
    if side.min() < min_side or side.max() > max_side:
        return None
    q = p @ R.T
    # distance of each point to the nearest edge; which edge it is near
    d = np.stack([q[:, 0] - lo[0], hi[0] - q[:, 0], q[:, 1] - lo[1], hi[1] - q[:, 1]], axis=1)
    near = d.min(1)
    tol = max(0.004, 0.1 * float(side.min()))
    if float(np.sqrt(np.mean(near * near))) > tol:
        return None
    edge = d.argmin(1)
    if len({int(k) for k in np.unique(edge[near <= tol]) if (edge[near <= tol] == k).sum() >= 5}) < 3:
        return None
    corners = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]]) @ R
    return corners.mean(0), corners


def _stacked_top(m: np.ndarray, stats: _Stats, k: int, min_ledge: float = 0.025, min_rise: float = 0.05
                 ) -> np.ndarray | None:
    """Pixels of an object standing on another within segment ``m``, or None (see the module's notes).

    The ledge: upward-facing pixels (normals within 25 degrees of the support's), at least ``min_ledge``
    above the table and ``min_rise`` below the segment's top, bunched at one height (the densest
    centimetre); the largest piece more than 1 cm above it that touches it in the image is the upper object.
    """
    n = int(m.sum())
    if n < 200:
        return None
    (sl,) = ndimage.find_objects(m.astype(np.int8))
    sub = m[sl]
    h = stats.h_all[sl][sub]
    up = stats.view.normals[sl][sub] @ stats.support.plane[:3].astype(np.float32)
    top = float(np.percentile(h, 99))
    led = (up > 0.9) & (h > min_ledge) & (h < top - min_rise)
    if led.sum() < 0.02 * n:
        return None
    hist, edges = np.histogram(h[led], bins=np.arange(min_ledge, top, 0.005))
    j = int(np.argmax(hist[:-1] + hist[1:])) if len(hist) > 1 else 0
    led &= (h >= edges[j]) & (h < edges[j] + 0.01)
    if led.sum() < 0.02 * n:
        return None
    hl = float(np.median(h[led]))
    upper, lower = h > hl + 0.01, h < hl + 0.005
    # both parts sizeable: a bottle's cap or a box's lip is a small share; a ledge near an object's foot
    # (a bowl's floor) has little below it
    if upper.mean() < 0.25 or lower.mean() < 0.15:
        return None
    img, ledge_img = np.zeros(sub.shape, bool), np.zeros(sub.shape, bool)
    img[sub], ledge_img[sub] = upper, led
    cc, nc = ndimage.label(img)
    near = ndimage.binary_dilation(ledge_img, _disk(6 * k))  # a blurred sensor rounds the crease over a few px
    touch = np.bincount(cc[near & img], minlength=nc + 1)
    size = np.bincount(cc.ravel(), minlength=nc + 1)
    size[0] = 0
    c = int(np.argmax(size * (touch >= 5 * k)))
    if c == 0 or size[c] < 0.25 * n:
        return None
    piece = cc[sub] == c
    # it stands on the lower part: its footprint within the lower part's (the ledge and the sides below it;
    # not the foot of an overhanging body, level with the ledge)
    f = stats.p2_all[sl][sub].astype(np.float64)
    hull, _ = convex_hull_2d(f[led | (h < hl - 0.005)])
    # (from one view the lid's far side hides behind the upper object: allow a few points beyond it)
    if np.mean(points_in_hull(f[piece], hull, margin=0.01)) < 0.9:
        return None
    out = np.zeros(m.shape, bool)
    out[sl] = cc == c
    return out

