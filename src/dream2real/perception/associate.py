"""Association across views by projection (camera poses are known); replaces XMem tracking.

Objects start as the first view's segments, lifted to 3D. Every later view is
clustered the same way; each of its clusters is matched to the objects whose
3D points its pixels land on (a pixel's back-projected point within a few mm of
an object's point), which both grows the objects' point sets with surfaces the
first view did not see and splits clusters where objects touch in that view.
A cluster that matches nothing is a new object (first visible in a later view).
Finally every view is labelled against the fused points: a pixel belongs to the
object whose surface its depth reading lies on, so occlusion is handled by depth.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from dream2real.perception.config import PerceptionConfig, warn
from dream2real.perception.geometry import Support, View
from dream2real.perception.segment import Segmentation, foreground, split_components
from dream2real.scan.camera import Intrinsics
from dream2real.utils.progress import progress

STRUCTURE = -1  # label of scene-structure points in the association trees
Pair = tuple[int, int]  # two object ids, the smaller first


def voxel_down(pts: np.ndarray, size: float, cols: np.ndarray | None = None):
    """Keep one point per voxel (the first), in the voxels' (x, y, z) lexicographic order.

    The voxel's three indices are packed into one int64 whose order is the lexicographic one, so a 1-D
    ``np.unique`` (a stable sort: first occurrences) gives what ``np.unique(axis=0)`` gives, several times
    faster (the row-wise version sorts a structured view).
    """
    if len(pts) == 0:
        return (pts, cols) if cols is not None else pts
    key = np.floor(pts / size).astype(np.int64)
    key -= key.min(0)
    span = key.max(0) + 1
    if float(np.prod(span.astype(np.float64))) < 2.0 ** 62:
        flat = (key[:, 0] * span[1] + key[:, 1]) * span[2] + key[:, 2]
        _, idx = np.unique(flat, return_index=True)
    else:  # a cloud so wide in voxels that the packed key would overflow
        _, idx = np.unique(key, axis=0, return_index=True)
    return (pts[idx], cols[idx]) if cols is not None else pts[idx]


@dataclass
class Association:
    labels: dict[int, np.ndarray]  # view index -> (H, W) int32 object ids (0 = none)
    points: dict[int, np.ndarray]  # object id -> (N, 3) float32 points gathered from all views
    structure: np.ndarray  # (M, 3) scene-structure points (shelf sides and such): part of the support
    border: dict[int, bool]  # object id -> touches the first view's border
    first_seen: dict[int, int] = field(default_factory=dict)  # object id -> first view it was found in


def pose_consistent(ref: View, view: View, intr: Intrinsics, rng: np.random.Generator, tol: float) -> float | None:
    """Share of the reference view's points that ``view``'s depth agrees with (None: too little overlap).

    A point seen in front of the surface ``view`` measured (the ray passes through it)
    contradicts the poses; one behind it is merely occluded.
    """
    idx = np.flatnonzero(ref.valid)
    if len(idx) > 5000:  # (the same sample as drawing from the valid points themselves, without copying them all)
        idx = idx[rng.choice(len(idx), 5000, replace=False)]
    pts = ref.points.reshape(-1, 3)[idx]
    w2c = np.linalg.inv(view.pose)
    pc = pts @ w2c[:3, :3].T.astype(np.float32) + w2c[:3, 3].astype(np.float32)
    z = pc[:, 2]
    ok = z > 1e-3
    u = np.round(intr.fx * pc[ok, 0] / z[ok] + intr.cx).astype(np.int64)
    v = np.round(intr.fy * pc[ok, 1] / z[ok] + intr.cy).astype(np.int64)
    h, w = view.shape
    ins = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    if ins.sum() < 100:
        return None
    d = view.depth[v[ins], u[ins]]
    zz = z[ok][ins]
    has = d > 0
    r = d[has] - zz[has]
    agree = np.abs(r) < tol
    through = r > tol
    if agree.sum() + through.sum() < 100:
        return None
    return float(agree.sum() / (agree.sum() + through.sum()))


def _half(v: View) -> View:
    return View(v.index, v.rgb[::2, ::2], v.depth[::2, ::2], v.pose, v.points[::2, ::2], v.normals[::2, ::2],
                v.valid[::2, ::2])


def _half_intr(intr: Intrinsics) -> Intrinsics:
    # pixel (u, v) of the half image is pixel (2u, 2v) of the full one
    return Intrinsics((intr.width + 1) // 2, (intr.height + 1) // 2, intr.fx / 2, intr.fy / 2, intr.cx / 2,
                      intr.cy / 2)


class _Index:
    """All current object / structure points with their ids, for nearest-surface queries."""

    def __init__(self, points: dict[int, np.ndarray], structure: np.ndarray) -> None:
        parts = [p for p in points.values()] + [structure]
        ids = [np.full(len(p), k, np.int32) for k, p in points.items()] + [np.full(len(structure), STRUCTURE,
                                                                                  np.int32)]
        self.pts = np.concatenate(parts) if parts else np.zeros((0, 3), np.float32)
        self.ids = np.concatenate(ids) if ids else np.zeros(0, np.int32)
        self.tree = cKDTree(self.pts) if len(self.pts) else None
        self._obj_tree: cKDTree | None = None

    @property
    def obj_tree(self) -> cKDTree | None:
        """A tree of the objects' points only (not the structure's), built when first asked for."""
        if self._obj_tree is None:
            obj = self.pts[self.ids > 0]
            self._obj_tree = cKDTree(obj) if len(obj) else None
        return self._obj_tree

    def query(self, q: np.ndarray, dist: float, reach: float = np.inf) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ids within ``dist``, 0 where none), the ids of the nearest point within ``reach`` (0 beyond it), and
        that distance (inf beyond ``reach``).

        A finite ``reach`` lets the tree stop searching early (most pixels of a view are far from every
        object); within it the answers are those of an unbounded search.
        """
        if self.tree is None or not len(q):
            z = np.zeros(len(q), np.int32)
            return z, z, np.full(len(q), np.inf)
        d, i = self.tree.query(q, k=1, workers=-1, distance_upper_bound=max(reach, dist))
        ids = np.append(self.ids, np.int32(0))  # a point with nothing within the bound gets index len(pts)
        near = ids[i]
        return np.where(d < dist, near, 0).astype(np.int32), near.astype(np.int32), d


def associate(views: list[View], support: Support, seg0: Segmentation, intr: Intrinsics, cfg: PerceptionConfig,
              notes: list[str]) -> Association:
    tau = cfg.assign_distance
    grow = 0.05  # how far (metres) one view may extend an object beyond its known surface
    ds = max(cfg.voxel_size * 0.75, 0.002)  # point-set resolution kept for matching
    v0 = views[0]
    points: dict[int, np.ndarray] = {}
    border: dict[int, bool] = {}
    first_seen: dict[int, int] = {}
    for k in range(1, int(seg0.objects.max()) + 1):
        m = seg0.objects == k
        if m.any():
            points[k] = voxel_down(v0.points[m], ds)
            border[k] = seg0.touches_border[k - 1]
            first_seen[k] = v0.index
    structure = voxel_down(v0.points[seg0.structure], ds * 2)
    next_id = max(points, default=0) + 1
    votes: dict[Pair, list[int]] = {}  # pair -> [views joining them where they touch, views cutting them apart]

    for full in progress(views[1:], desc="associating views", total=len(views) - 1):
        # matching needs no full resolution: large views are clustered at half size (4x fewer pixels)
        view, vintr = (_half(full), _half_intr(intr)) if full.shape[1] > 400 else (full, intr)
        fg = foreground(view, support)
        seg = split_components(view, support, vintr, cfg, fg)
        min_new = max(12, int(cfg.min_object_px * view.shape[0] * view.shape[1] / (640 * 480)) * 2)
        index = _Index(points, structure)
        sel = fg.ravel()
        q = view.points.reshape(-1, 3)[sel]
        near, nearest, dist = index.query(q, tau, reach=grow)  # (nearest and dist are used within grow only)
        comp = seg.objects.ravel()[sel]
        struct_px = seg.structure.ravel()[sel]
        new_pts: dict[int, list[np.ndarray]] = {}
        joined, cut = _boundary_votes(view, vintr, fg, near, seg.objects)
        n_comp = int(seg.objects.max())
        for c in range(1, n_comp + 1):
            mc = comp == c
            size = int(mc.sum())
            nc = near[mc]
            matched = nc != 0
            if size == 0 or matched.mean() < 0.2:
                # nothing known here: an object first visible in this view, if it rests on a support
                # (a shelf's roof first seen from above does not)
                if size >= min_new and _rests(q[mc], support):
                    points[next_id] = voxel_down(q[mc], ds)
                    border[next_id] = seg.touches_border[c - 1]
                    first_seen[next_id] = view.index
                    next_id += 1
                continue
            ids, cnt = np.unique(nc[matched], return_counts=True)
            cand = ids[cnt >= 0.15 * matched.sum()]
            if len(cand) == 1 and cand[0] == STRUCTURE:
                new_pts.setdefault(STRUCTURE, []).append(q[mc][~matched])
                continue
            cand = cand[cand != STRUCTURE]
            if not len(cand):
                continue
            # one cluster of this view covers several known objects (a few pixels of each at least): it sees
            # them as one where they meet
            both = ids[(cnt >= 0.15 * matched.sum()) & (cnt >= 8) & (ids != STRUCTURE)].tolist()
            joined.update((a, b) for i, a in enumerate(both) for b in both[i + 1:])
            # unmatched pixels of the cluster grow the candidate object they are nearest to, if they are
            # within a few cm of it: new sides of an object border its known surface, while a cluster that
            # leaked onto the shelf behind a book must not make the shelf part of the book
            un = ~matched
            guess = nearest[mc][un]
            ok = np.isin(guess, cand) & (dist[mc][un] < grow)
            qc = q[mc][un][ok]
            guess = guess[ok]
            for oid in np.unique(guess):
                new_pts.setdefault(int(oid), []).append(qc[guess == oid])
        # structure clusters grow the structure, but never within a few cm of a known object (a cluster
        # that joins a bottle's unseen side to the shelf must not turn the bottle into shelf)
        if struct_px.any():
            ns = near[struct_px]
            if (ns > 0).mean() < 0.5:
                qs = q[struct_px][ns == 0]
                if index.obj_tree is not None and len(qs):
                    d_obj, _ = index.obj_tree.query(qs, k=1, distance_upper_bound=0.03, workers=-1)
                    qs = qs[~np.isfinite(d_obj)]
                new_pts.setdefault(STRUCTURE, []).append(qs)
        for pair in joined:
            votes.setdefault(pair, [0, 0])[0] += 1
        for pair in cut - joined:
            votes.setdefault(pair, [0, 0])[1] += 1
        for oid, lst in new_pts.items():
            add = np.concatenate(lst)
            if oid == STRUCTURE:
                structure = voxel_down(np.concatenate([structure, add]), ds * 2)
            elif oid in points:
                points[oid] = voxel_down(np.concatenate([points[oid], add]), ds)

    merge_by_votes(points, votes, first_seen, border, support)
    # drop objects that stayed tiny (noise found once in a single view)
    for oid in [o for o, p in points.items() if len(p) < 20]:
        del points[oid]
    structure = fold_slivers(points, structure, support, len(views) > 1)
    merge_contained(points, support, first_seen, border)
    join_lying_pieces(points, support, first_seen, border)
    attach_side_parts(points, structure, support, first_seen, border)
    join_feet(points, support, first_seen, border)
    structure = absorb_structure(points, structure)
    labels = label_views(views, support, points, structure, tau)
    # objects never labelled anywhere (swallowed by a neighbour) disappear; renumber 1..K in first-seen order
    present = set()
    for lab in labels.values():
        present.update(np.unique(lab).tolist())
    keep = [o for o in sorted(points, key=lambda o: (first_seen.get(o, 0), o)) if o in present]
    if len(keep) > 254:
        warn(f"{len(keep)} objects found; keeping the 254 largest (label images are 8-bit)", notes)
        keep = sorted(keep, key=lambda o: -len(points[o]))[:254]
    remap = np.zeros(max(points, default=0) + 1, np.int32)
    for new, old in enumerate(keep, start=1):
        remap[old] = new
    labels = {v: remap[lab] for v, lab in labels.items()}
    return Association(labels, {int(remap[o]): points[o] for o in keep}, structure,
                       {int(remap[o]): bool(border.get(o, False)) for o in keep},
                       {int(remap[o]): int(first_seen.get(o, 0)) for o in keep})


def _boundary_votes(view: View, intr: Intrinsics, fg: np.ndarray, near: np.ndarray, comp: np.ndarray,
                    min_pairs: int = 8) -> tuple[set[Pair], set[Pair]]:
    """Where two known objects touch in this view (neighbouring pixels on either's surface, a link's distance
    apart in 3D), does the view's own segmentation join them or cut them apart? The pairs (smaller id first)
    it joins and those it cuts, where the touching boundary is long enough to tell."""
    lab = np.zeros(fg.shape, np.int32)
    lab[fg] = np.maximum(near, 0)
    P = view.points
    n_touch: dict[Pair, int] = {}
    n_joined: dict[Pair, int] = {}
    for a_sl, b_sl in (((slice(None, -1), slice(None)), (slice(1, None), slice(None))),
                       ((slice(None), slice(None, -1)), (slice(None), slice(1, None)))):
        la, lb = lab[a_sl], lab[b_sl]
        m = (la > 0) & (lb > 0) & (la != lb)
        if not m.any():
            continue
        d = np.linalg.norm(P[a_sl][m] - P[b_sl][m], axis=-1)
        t = d < np.maximum(0.005, 4.0 * view.depth[a_sl][m] / intr.fx)  # the links' jump threshold
        x, y = la[m][t], lb[m][t]
        ca, cb = comp[a_sl][m][t], comp[b_sl][m][t]
        key = np.minimum(x, y).astype(np.int64) * 100000 + np.maximum(x, y)
        uk, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
        nj = np.bincount(inv, weights=(ca == cb) & (ca > 0), minlength=len(uk))
        for k_, n_, j_ in zip(uk.tolist(), cnt.tolist(), nj.tolist(), strict=True):
            pair = (k_ // 100000, k_ % 100000)
            n_touch[pair] = n_touch.get(pair, 0) + n_
            n_joined[pair] = n_joined.get(pair, 0) + int(j_)
    joined = {p for p, n in n_touch.items() if n >= min_pairs and n_joined[p] >= 0.8 * n}
    cut = {p for p, n in n_touch.items() if n >= min_pairs and n_joined[p] <= 0.2 * n}
    return joined, cut


def merge_by_votes(points: dict[int, np.ndarray], votes: dict[Pair, list[int]],
                   first_seen: dict[int, int], border: dict[int, bool], support: Support | None = None,
                   min_join: int = 2) -> None:
    """Join objects that the other views see as one where they touch.

    The first view cuts a teddy bear's head from its body at the depth jump under the chin, a plate's far
    half from its near half where a fork lies across it, a mug's side from its front; seen from elsewhere,
    the same surfaces meet without a jump, and those views' links join them. Two objects are one when at
    least ``min_join`` views join them where they touch and more views join than cut them apart (two
    objects that touch meet at a crease with a colour change, or a depth jump, which the views cut), unless
    they stand side by side (:func:`_side_by_side`: balls in a rack, whose contact a view's links may not
    cut when their colours are alike).
    """
    parent = {o: o for o in points}

    def root(o: int) -> int:
        while parent[o] != o:
            o = parent[o]
        return o

    for (a, b), (join, cut) in sorted(votes.items()):
        if a in points and b in points and join >= min_join and join > cut:
            if support is not None and _side_by_side(points[a], points[b], support):
                continue
            ra, rb = root(a), root(b)
            if ra != rb:
                parent[max(ra, rb)] = min(ra, rb)
    for o in sorted(points, reverse=True):
        r = root(o)
        if r != o:
            _fold(points, first_seen, border, r, o)


def _side_by_side(pa: np.ndarray, pb: np.ndarray, support: Support, compact: float = 0.6) -> bool:
    """Two whole things standing side by side: each rests on a support with a compact footprint of its own
    (round or squarish: a ball, a can, not the half of a plate or the side of a mug), and the footprints'
    centres are as far apart as the two footprints are wide (they touch at their edges, not overlap)."""
    if not (_rests(pa, support, tol=0.015) and _rests(pb, support, tol=0.015)):
        return False
    out = []
    for p in (pa, pb):
        p2 = support.to_plane2d(p).astype(np.float64)
        mn, mj = _axes_2d(p2)
        if mj <= 0 or mn < compact * mj:
            return False
        out.append((p2.mean(0), 2.0 * mj))  # centre, about the footprint's radius (2 standard deviations)
    (ca, ra), (cb, rb) = out
    return float(np.linalg.norm(ca - cb)) >= 0.8 * (ra + rb)


def _rests(p: np.ndarray, support: Support, tol: float = 0.03) -> bool:
    h = support.height(p)
    lo = float(np.percentile(h, 2))
    return lo < tol or any(abs(lo - s.height) < tol for s in support.surfaces)


def absorb_structure(points: dict[int, np.ndarray], structure: np.ndarray, dist: float = 0.01) -> np.ndarray:
    """Objects lying mostly along the scene structure (a strip of a shelf's back panel) become structure."""
    if not len(structure):
        return structure
    tree = cKDTree(structure)
    for oid in list(points):
        d, _ = tree.query(points[oid], k=1, distance_upper_bound=dist, workers=-1)
        if np.mean(np.isfinite(d)) >= 0.3:
            structure = np.concatenate([structure, points.pop(oid)])
    return structure


def _sliver(p: np.ndarray, support: Support, multi_view: bool) -> bool:
    """A thin strip: a low one (the edge of a board or cloth, mixed pixels along a rim), or, in a multi-view
    scan, a flat piece seen from one side only (a book's side seen edge-on, a strip of a shelf's back
    panel between objects). Real objects seen from several views have thickness; in one view they may not."""
    h = support.height(p)
    if float(np.ptp(h)) < 0.012:
        p2 = support.to_plane2d(p).astype(np.float64)
        ev = np.linalg.eigvalsh(np.cov((p2 - p2.mean(0)).T)) if len(p2) > 2 else np.zeros(2)
        if float(np.sqrt(max(ev[0], 0.0))) < 0.003:
            return True
    if multi_view and len(p) < 2000:
        q = p.astype(np.float64)
        ev3, axes = np.linalg.eigh(np.cov((q - q.mean(0)).T))
        if float(np.sqrt(max(ev3[0], 0.0))) < 0.0015:
            # flat, but lying flat on a support (thin along the support's normal, resting on it): a fork,
            # a spoon, a sheet of card is an object; the slivers above are upright (sides, panels)
            lying = abs(float(axes[:, 0] @ support.plane[:3])) > 0.9 and _rests(p, support, tol=0.015)
            return not lying
    return False


def fold_slivers(points: dict[int, np.ndarray], structure: np.ndarray, support: Support, multi_view: bool,
                 reach: float = 0.01) -> np.ndarray:
    """Slivers join what they lie along (an object or the structure, by median distance) if they touch it
    (within ``reach``), else they are dropped. Returns the (possibly grown) structure points."""
    slivers = [o for o, p in points.items() if _sliver(p, support, multi_view)]
    solid = [o for o in points if o not in slivers]
    trees = {o: cKDTree(points[o]) for o in solid}
    if len(structure):
        trees[STRUCTURE] = cKDTree(structure)
    for s_id in slivers:
        best, best_med = None, np.inf
        for o, t in trees.items():
            d = t.query(points[s_id], k=1, workers=-1)[0]
            if d.min() < reach and np.median(d) < best_med:
                best, best_med = o, float(np.median(d))
        if best == STRUCTURE:
            structure = np.concatenate([structure, points[s_id]])
        elif best is not None:
            points[best] = np.concatenate([points[best], points[s_id]])
        del points[s_id]
    return structure


def merge_contained(points: dict[int, np.ndarray], support: Support, first_seen: dict[int, int],
                    border: dict[int, bool]) -> None:
    """Fold pieces that lie inside another object's footprint and are flat or line it, or sit on top of it,
    into it.

    From above, the floor of an open box or a mug's inside is cut off from the
    walls by the depth jump at the rim; it is flat and lies within the container's
    footprint. An object standing in a container (a can in a bowl) is neither.
    """
    from dream2real.perception.geometry import convex_hull_2d, points_in_hull

    ids = sorted(points, key=lambda o: -len(points[o]))
    stats = {}
    for o in ids:
        p = points[o]
        h = support.height(p)
        p2 = support.to_plane2d(p)
        hull, _ = convex_hull_2d(p2[:: max(1, len(p2) // 3000)])
        stats[o] = (p2, h, hull, p)  # as they were: a merge grows points[a], never these
    merged: set[int] = set()
    for b in reversed(ids):  # smallest first
        p2b, hb, _, pb = stats[b]
        flat = float(np.ptp(hb)) <= 0.015
        for a in ids:
            if a == b or a in merged or len(points[a]) <= len(points[b]):
                continue
            p2a, ha, hull, _ = stats[a]
            if len(hull) < 3:
                continue
            inside = points_in_hull(p2b, hull, margin=0.005).mean()
            # a plant's leaves on its pot, a duck's head: above the top of the larger object, over it, within 2 cm
            on_top = False
            # (a part is much smaller than what it tops; an object standing on another, split off by the
            # segmenter (fragments.py), can be as large as it)
            if not flat and len(points[b]) <= 0.6 * len(points[a]) and np.percentile(hb, 2) >= ha.max() - 0.02 \
                    and points_in_hull(p2b.mean(0, keepdims=True), hull, margin=0.005)[0]:
                d, _ = cKDTree(points[a]).query(points[b], k=1, distance_upper_bound=0.02)
                on_top = bool(np.isfinite(d).any())
            # a container's lining (a mug's or a basket's inside, seen over the rim and cut off from the outside
            # by the rim's depth jump): inside its footprint, not above it, and its top edge meets the rim. An
            # object standing in the container has its top away from the walls (an apple, a can), or above them
            lining = False
            if not flat and inside >= 0.7 and hb.max() <= ha.max() + 0.005:
                top = pb[hb >= np.percentile(hb, 90)]
                d, _ = cKDTree(points[a]).query(top, k=1, distance_upper_bound=0.01)
                lining = bool(np.isfinite(d).mean() >= 0.5)
            if (inside >= 0.7 and flat) or on_top or lining:
                _fold(points, first_seen, border, a, b)
                merged.add(b)
                break


def _lying(p: np.ndarray, support: Support) -> bool:
    """Lying flat: under 2 cm tall (on the table, a shelf's board, a cabinet's floor, a tray)."""
    return float(np.ptp(support.height(p))) < 0.02


def _axes_2d(p2: np.ndarray) -> tuple[float, float]:
    """Standard deviations of 2-D points along their minor and major principal axes."""
    if len(p2) < 3:
        return 0.0, 0.0
    ev = np.linalg.eigvalsh(np.cov((p2 - p2.mean(0)).T))
    return float(np.sqrt(max(ev[0], 0.0))), float(np.sqrt(max(ev[1], 0.0)))


def join_lying_pieces(points: dict[int, np.ndarray], support: Support, first_seen: dict[int, int],
                      border: dict[int, bool], gap: float = 0.03) -> None:
    """Join pieces of one thin object lying flat, cut apart where it is too thin or too low to see (a spoon's
    neck between its bowl and handle, a fork's tines): two pieces lying flat at the same height, within ``gap``
    of each other, join when together they make one long, narrow footprint (end to end, in line). Side by
    side (two forks), at an angle, or round (two coins) the union is wider than either piece: they stay apart."""
    def stats(o: int) -> tuple[np.ndarray, float, float, float]:
        p2 = support.to_plane2d(points[o]).astype(np.float64)
        return (p2, *_axes_2d(p2), float(np.median(support.height(points[o]))))

    changed = True
    while changed:
        changed = False
        flat = sorted((o for o in points if _lying(points[o], support)), key=lambda o: -len(points[o]))
        info = {o: stats(o) for o in flat}
        for i, a in enumerate(flat):
            for b in flat[i + 1:]:
                (pa, mina, maja, za), (pb, minb, majb, zb) = info[a], info[b]
                if abs(za - zb) > 0.015:
                    continue
                d, _ = cKDTree(pa).query(pb, k=1, distance_upper_bound=gap)
                if not np.isfinite(d).any():
                    continue
                mn, mj = _axes_2d(np.concatenate([pa, pb]))
                if mj > max(maja, majb) and mn <= 1.25 * max(mina, minb) and mj >= 3.0 * mn:
                    _fold(points, first_seen, border, a, b)
                    changed = True
                    break
            if changed:
                break


def attach_side_parts(points: dict[int, np.ndarray], structure: np.ndarray, support: Support,
                      first_seen: dict[int, int], border: dict[int, bool]) -> None:
    """Fold a small piece standing out of the side of a larger object into it (a mug's handle, a jug's spout,
    cut off where it meets the body at a depth jump seen from above).

    Such a piece touches the object (within 1.5 cm: the points are a few mm apart), is much smaller (at most
    a tenth), stays within its height, lies mostly outside its footprint, and rests on nothing of its own:
    not on the table, a support surface or the scene structure (a board perception did not find as a
    surface). An object standing beside another rests on something."""
    from dream2real.perception.geometry import convex_hull_2d, points_in_hull

    s_tree = cKDTree(structure) if len(structure) else None
    n = support.plane[:3].astype(np.float32)
    bodies: dict[int, tuple[cKDTree, float, float, np.ndarray]] = {}  # per object, until it grows

    def body(a: int) -> tuple[cKDTree, float, float, np.ndarray]:
        if a not in bodies:
            pa = points[a]
            ha, p2a = support.height(pa), support.to_plane2d(pa)
            hull, _ = convex_hull_2d(p2a[:: max(1, len(p2a) // 3000)])
            bodies[a] = (cKDTree(pa), float(ha.min()), float(ha.max()), hull)
        return bodies[a]

    ids = sorted(points, key=lambda o: len(points[o]))
    for b in ids:
        if b not in points:
            continue
        pb = points[b]
        hb = support.height(pb)
        lo, hi = float(np.percentile(hb, 2)), float(hb.max())
        if _rests(pb, support, tol=0.015):
            continue
        bottom = pb[hb < lo + 0.006]
        if s_tree is not None and \
                np.isfinite(s_tree.query(bottom - 0.01 * n, k=1, distance_upper_bound=0.012)[0]).any():
            continue  # on the structure
        best, best_d = None, 0.015
        for a in points:
            if a == b or len(pb) > 0.1 * len(points[a]):
                continue
            tree, ha_lo, ha_hi, hull = body(a)
            if lo < ha_lo - 0.005 or hi > ha_hi + 0.005:
                continue
            d = float(tree.query(pb, k=1, distance_upper_bound=best_d)[0].min())
            if d >= best_d:
                continue
            if len(hull) >= 3 and points_in_hull(support.to_plane2d(pb), hull).mean() < 0.5:
                best, best_d = a, d
        if best is not None:
            _fold(points, first_seen, border, best, b)
            bodies.pop(best, None)
            bodies.pop(b, None)


SMALL_SHARE = 0.15  # a foot seen apart is a small share of its object's points
_NEIGHBOURS = np.array([(i, j) for i in (-1, 0, 1) for j in (-1, 0, 1)], np.int64)


def join_feet(points: dict[int, np.ndarray], support: Support, first_seen: dict[int, int],
              border: dict[int, bool], max_gap: float = 0.05, cell: float = 0.01) -> None:
    """Fold a small piece on the support into the object right above it (a translucent bottle, read through
    above its foot, whose foot is seen apart; a dark object with a hole in its depth).

    Two things cannot stand in one place: a piece much smaller than an object (at most ``SMALL_SHARE`` of its
    points), resting on the support where the object's surface rises right above it (in most of the piece's
    ``cell`` x ``cell`` columns, or the columns beside them, the object has points from the piece's top to
    ``max_gap`` over it) and where the object has nothing below the piece's top (a bowl's floor under a sweet
    in it), is the object's foot. An object standing on another (a can on a tin) stands on something as large
    as itself, which stays an object; a small thing beside an object is not under it."""
    cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # per object: heights, columns (until it grows)

    def columns(o: int) -> tuple[np.ndarray, np.ndarray]:
        if o not in cache:
            cache[o] = (support.height(points[o]), np.floor(support.to_plane2d(points[o]) / cell).astype(np.int64))
        return cache[o]

    order = sorted(points, key=lambda o: -len(points[o]))
    for b in reversed(order):  # smallest first
        if b not in points or not _rests(points[b], support, tol=0.015):
            continue
        hb, kb = columns(b)
        top = float(hb.max())
        kb = np.unique(kb, axis=0)
        for a in order:
            if a == b or a not in points or len(points[b]) > SMALL_SHARE * len(points[a]):
                continue
            ha, ka = columns(a)
            near = np.all((ka >= kb.min(0) - 1) & (ka <= kb.max(0) + 1), axis=1)
            if not near.any():
                continue
            above = np.unique(ka[near & (ha > top) & (ha <= top + max_gap)], axis=0)
            cover = {(int(i), int(j)) for c in above for i, j in (c + _NEIGHBOURS)}
            floor = {(int(i), int(j)) for i, j in np.unique(ka[near & (ha < top - 0.005)], axis=0)}
            cells = [(int(i), int(j)) for i, j in kb]
            if np.mean([c in cover for c in cells]) >= 0.6 and np.mean([c in floor for c in cells]) < 0.2:
                _fold(points, first_seen, border, a, b)
                cache.pop(a, None)
                break


def _fold(points: dict[int, np.ndarray], first_seen: dict[int, int], border: dict[int, bool], into: int,
          piece: int) -> None:
    """Merge object ``piece`` into ``into``: its points, the earlier first view, either one's border cut."""
    points[into] = np.concatenate([points[into], points.pop(piece)])
    first_seen[into] = min(first_seen.get(into, 0), first_seen.get(piece, 0))
    border[into] = border.get(into, False) or border.get(piece, False)


def label_views(views: list[View], support: Support, points: dict[int, np.ndarray], structure: np.ndarray,
                tau: float) -> dict[int, np.ndarray]:
    """Per-view masks: each foreground pixel takes the object whose fused surface its depth lies on."""
    index = _Index(points, structure)
    out: dict[int, np.ndarray] = {}
    for view in progress(views, desc="labelling views", total=len(views)):
        fg = foreground(view, support)
        lab = np.zeros(view.shape, np.int32)
        near, _, _ = index.query(view.points[fg], tau, reach=tau)
        lab[fg] = np.maximum(near, 0)
        out[view.index] = lab
    return out
