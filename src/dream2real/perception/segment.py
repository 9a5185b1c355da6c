"""First-view segmentation back-ends: ``geometric`` (default, no weights), ``sam``, ``oracle`` (privileged).

A segmenter turns one prepared :class:`~dream2real.perception.geometry.View` into
an int32 label image (0 = not an object, 1..K = objects). The geometric
clustering is also what association uses on later views to grow objects and
discover ones the first view did not see.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from dream2real.errors import ScanError, WeightsNotFoundError
from dream2real.perception.config import PerceptionConfig
from dream2real.perception.fragments import refine_objects
from dream2real.perception.geometry import Support, View, edges_blurred, points_in_hull
from dream2real.registry import Registry
from dream2real.scan.camera import Intrinsics
from dream2real.scan.format import Scan


@dataclass
class Segmentation:
    objects: np.ndarray  # (H, W) int32: 0 none, 1..K object segments
    structure: np.ndarray  # (H, W) bool: large non-support scene structure (shelf sides, walls)
    touches_border: list[bool]  # per object segment (index k-1)


class Segmenter(Protocol):
    def segment(self, view: View, support: Support, intr: Intrinsics) -> Segmentation: ...


SEGMENTERS: Registry[Segmenter] = Registry("segmenter")
# a cluster is an object when its top stands this many support thresholds above the support (lower: noise)
MIN_TOP = 2.5


def _scaled_px(cfg: PerceptionConfig, shape: tuple[int, int]) -> int:
    return max(12, int(cfg.min_object_px * shape[0] * shape[1] / (640 * 480)))


def foreground(view: View, support: Support) -> np.ndarray:
    return view.valid & ~support.background_mask(view)


def _dot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.sum(x * y, axis=-1)


class _Pairs:
    """The neighbouring pixel pairs (a, b = a one pixel down or right) where both are foreground, as flat
    pixel indices, with the pixel ``o`` steps further out on either side: wrapped round the image like
    ``np.roll`` (``rolled``) or held at the border like :func:`~dream2real.perception.geometry.shift`
    (``held``). Every link test gathers only these pixels, a fraction of the image."""

    def __init__(self, fg: np.ndarray, axis: int) -> None:
        h, w = fg.shape
        self.h, self.w, self.axis = h, w, axis
        if axis == 1:
            both = fg[:, :-1] & fg[:, 1:]
        else:
            both = fg[:-1] & fg[1:]
        self.both = both
        ya, xa = np.nonzero(both)
        self.ya, self.xa = ya, xa
        self.yb, self.xb = (ya, xa + 1) if axis == 1 else (ya + 1, xa)
        self.ia, self.ib = ya * w + xa, self.yb * w + self.xb

    def rolled(self, o: int) -> tuple[np.ndarray, np.ndarray]:
        """Flat indices of ``np.roll(x, o)[a]`` and ``np.roll(x, -o)[b]``."""
        if self.axis == 1:
            return self.ya * self.w + (self.xa - o) % self.w, self.yb * self.w + (self.xb + o) % self.w
        return ((self.ya - o) % self.h) * self.w + self.xa, ((self.yb + o) % self.h) * self.w + self.xb

    def held(self, o: int) -> tuple[np.ndarray, np.ndarray]:
        """Flat indices of ``shift(x, o)[a]`` and ``shift(x, -o)[b]`` (edges repeated)."""
        if self.axis == 1:
            return (self.ya * self.w + np.clip(self.xa - o, 0, self.w - 1),
                    self.yb * self.w + np.clip(self.xb + o, 0, self.w - 1))
        return (np.clip(self.ya - o, 0, self.h - 1) * self.w + self.xa,
                np.clip(self.yb + o, 0, self.h - 1) * self.w + self.xb)

    def image(self, keep: np.ndarray) -> np.ndarray:
        out = np.zeros(self.both.shape, bool)
        out[self.ya, self.xa] = keep
        return out


def links(view: View, fg: np.ndarray, intr: Intrinsics, colour_split: float,
          up: np.ndarray | None = None, blurred: bool | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Which neighbouring foreground pixels belong together: (H-1, W) down links and (H, W-1) right links.

    A link is cut at a depth jump and at a concave crease with a colour change. Two
    touching objects meet at a crease (their normals differ sharply); cutting there
    only when the colour changes too keeps striped or textured objects and the inner
    corners of open boxes in one piece. Where the sensor blurs depth edges (real
    cameras), the edges are also looked for beyond the blur (:func:`_blurred_cuts`).
    Only pairs of foreground pixels are tested (gathered by :class:`_Pairs`): every other link is cut.
    ``blurred``: :func:`~dream2real.perception.geometry.edges_blurred` of the view, when already known.
    """
    h, w = fg.shape
    P, N = view.points.reshape(-1, 3), view.normals.reshape(-1, 3)
    k = max(1, int(round(w / 320)))
    col = ndimage.uniform_filter(view.rgb.astype(np.float32) / 255.0, size=(3, 3, 1)).reshape(-1, 3)
    z = np.where(view.valid, view.depth, 1.0).reshape(-1)
    blurred = edges_blurred(view.depth) if blurred is None else blurred
    upf = up.astype(np.float32) if up is not None else None
    out = []
    for axis in (0, 1):  # down and right neighbours
        pr = _Pairs(fg, axis)
        Pa, Pb = P[pr.ia], P[pr.ib]
        d = np.linalg.norm(Pa - Pb, axis=-1)
        foot = z[pr.ia] / intr.fx  # one pixel's footprint at that range
        # allowed jump: a few pixel footprints (grazing surfaces stretch them), at least 5 mm
        tau = np.maximum(0.005, 4.0 * foot)
        keep = d < tau
        if blurred:
            keep &= ~_blurred_cuts(view.depth.reshape(-1), col, d, tau, foot, pr, k, colour_split)
        # a wall seen nearly edge-on from above (a box's outer face) has its pixels further apart than tau, which
        # would slice it into one-pixel bands: such a link stays (up to 3 tau) when it runs up the wall in both
        # pixels' tangent planes and their normals agree and lie across ``up``
        e = (Pb - Pa) / np.maximum(d, 1e-9)[..., None]
        na, nb = N[pr.ia], N[pr.ib]
        steep = (np.abs(_dot(na, e)) < 0.25) & (np.abs(_dot(nb, e)) < 0.25) & (_dot(na, nb) > 0.9)
        if upf is not None:
            steep &= (np.abs(e @ upf) > 0.8) & (np.abs(na @ upf) < 0.3) & (np.abs(nb @ upf) < 0.3)
        keep |= steep & (d < 3.0 * tau)
        # samples k and 2k pixels to either side of the edge (the normals are smoothed over +-k, which can
        # blur a crease at k): a concave crease (LCCP's criterion: (na - nb) . (pa - pb) < 0) with a colour
        # change is where two objects meet; convex edges (a can's rim) stay joined whatever the colour
        for o in (k, 2 * k):
            ra, rb = pr.rolled(o)
            na, nb = N[ra], N[rb]
            crease = (_dot(na, nb) < 0.9) & (_dot(na - nb, P[ra] - P[rb]) < 0) \
                & (np.abs(na).sum(-1) > 0) & (np.abs(nb).sum(-1) > 0)
            cdiff = np.linalg.norm(col[ra] - col[rb], axis=-1) > colour_split
            keep &= ~(crease & cdiff)
        out.append(pr.image(keep))
    return out[0], out[1]


def _blurred_cuts(depth: np.ndarray, col: np.ndarray, d: np.ndarray, tau: np.ndarray, foot: np.ndarray,
                  pr: _Pairs, k: int, colour_split: float) -> np.ndarray:
    """Links to cut where a real sensor smears an object's edge into what lies behind or under it.

    Stereo and time-of-flight depth ramps over several pixels across an occlusion and
    rounds the crease where a can stands in a bowl, so every single link is short and
    the normals agree. The edge shows beyond the blur: one-sided depth slopes taken s
    and 2s pixels out either miss each other (a step: the two surfaces, extended to
    the link, are far apart though they run parallel) or turn away from the camera (a
    concave crease, cut where the colour changes too). A short step with a colour
    change is cut as well. Planes, convex edges and curved surfaces pass.
    (``depth`` and ``col`` are flat; the rest are per pair of ``pr``.)
    """
    z = depth.astype(np.float32)
    ha, hb = pr.held(k)
    cq = np.linalg.norm(col[ha] - col[hb], axis=-1)
    out = (d > 0.5 * tau) & (cq > colour_split)
    for s, conc in ((2 * k, False), (3 * k, True)):
        (ia, ib), (iaa, ibb) = pr.held(s), pr.held(2 * s)
        za, zaa, zb, zbb = z[ia], z[iaa], z[ib], z[ibb]
        ok = (za > 0) & (zaa > 0) & (zb > 0) & (zbb > 0)
        ga, gb = (za - zaa) / s, (zbb - zb) / s  # depth slopes per pixel on either side
        if conc:
            cs = np.linalg.norm(col[ia] - col[ib], axis=-1)
            out |= ok & (gb - ga < -0.5 * foot) & (cs > colour_split)
        else:
            f = s + 0.5
            jump = np.abs((za + ga * f) - (zb - gb * f))
            out |= ok & (jump > np.maximum(0.008, 6.0 * foot)) & (np.abs(ga - gb) * s < 0.3 * jump)
    return out


def cluster(view: View, fg: np.ndarray, intr: Intrinsics, colour_split: float,
            up: np.ndarray | None = None, blurred: bool | None = None) -> tuple[np.ndarray, int]:
    """Connected components of foreground pixels over :func:`links`."""
    h, w = fg.shape
    down, right = links(view, fg, intr, colour_split, up, blurred)
    idx = np.arange(h * w).reshape(h, w)
    r = np.concatenate([idx[:-1][down], idx[:, :-1][right]])
    c = np.concatenate([idx[1:][down], idx[:, 1:][right]])
    g = coo_matrix((np.ones(len(r), np.int8), (r, c)), shape=(h * w, h * w))
    n, lab = connected_components(g, directed=False)
    lab = lab.reshape(h, w) + 1
    lab[~fg] = 0
    return lab, n


def percentile(x: np.ndarray, q: float) -> float:
    """``np.percentile(x, q)`` of a 1-D array, bit for bit (numpy's linear method), without its overhead:
    merge_parts asks it for hundreds of small arrays per view, where numpy's generic path costs most."""
    n = len(x)
    vi = (n - 1) * (q / 100.0)
    prev = int(np.floor(vi))
    if prev >= n - 1:
        return float(np.max(x))
    part = np.partition(x, (prev, prev + 1))
    a, b = part[prev], part[prev + 1]
    g, diff = vi - prev, b - a
    return float(b - diff * (1.0 - g)) if g >= 0.5 else float(a + diff * g)


def merge_parts(view: View, lab: np.ndarray, fx: float, ratio: float = 0.35, gap: float = 0.005,
                max_size: float = 0.45) -> np.ndarray:
    """Merge small clusters into a much larger one they touch in 3D (a mug's handle, a duck's beak).

    Clusters below ``ratio`` of a touching neighbour's size are taken as parts of it:
    a crease with a colour change splits them off, but objects are rarely that small
    next to what they touch.
    """
    from scipy.spatial import cKDTree

    counts = np.bincount(lab.ravel())
    counts[0] = 0
    order = np.argsort(counts)  # smallest first, so chains of parts collapse
    # each cluster's bounding box, kept up to date as clusters absorb others: every per-cluster mask below is
    # taken within its box, not over the whole image
    sl = ndimage.find_objects(lab)
    boxes: list[tuple[slice, slice] | None] = [None, *sl]
    h, w = lab.shape
    kpx = max(1, int(round(w / 320)))  # pixels per 320-px-wide pixel: "one or two pixels" at any resolution
    # each cluster's 3-D bounding box (min, max), merged when one absorbs another rather than recomputed
    extent: dict[int, tuple[np.ndarray, np.ndarray] | None] = {}

    def too_big(t: int) -> bool:  # scene structure (a shelf) takes no parts: a bottle on it is no handle
        if t not in extent:
            bt = boxes[t]
            p = view.points[bt][lab[bt] == t] if bt is not None else np.zeros((0, 3), np.float32)
            extent[t] = (p.min(0), p.max(0)) if len(p) else None
        e = extent[t]
        return e is not None and float((e[1] - e[0]).max()) > max_size

    for cid in order:
        if cid == 0 or counts[cid] == 0 or sl[cid - 1] is None:
            continue
        ys, xs = sl[cid - 1]  # (the box it had before absorbing parts: the window the rules were tuned on)
        y0, y1 = max(0, ys.start - 3), min(h, ys.stop + 3)
        x0, x1 = max(0, xs.start - 3), min(w, xs.stop + 3)
        sub = lab[y0:y1, x0:x1]
        m = sub == cid
        around = ndimage.binary_dilation(m, iterations=3) & ~m
        ring = around & (sub > 0)
        if not ring.any():
            continue
        nb = np.bincount(sub[ring], minlength=cid + 1)
        nb[cid] = 0
        P = view.points[y0:y1, x0:x1]
        tree = cKDTree(P[m])
        # a strip one or two pixels wide (a wall's outer face seen edge-on, cut into bands at its steps) is a
        # sampling artefact, not an object: it joins the nearest neighbour in 3D that is no smaller
        thin = counts[cid] < 2.5 * kpx * max(ys.stop - ys.start, xs.stop - xs.start) and \
            ndimage.binary_erosion(m, np.ones((2 * kpx + 1, 2 * kpx + 1), bool)).sum() < 0.2 * counts[cid]
        if thin:
            dist = {int(t): percentile(tree.query(P[ring & (sub == t)], k=1)[0], 10)
                    for t in np.flatnonzero(nb) if counts[t] >= counts[cid]}  # equal or larger: chains collapse
            objs = {t: v for t, v in dist.items() if not too_big(t)}
            # the nearest piece; an object's own side (within 2.5 cm) before scene structure (a shelf
            # board's edge goes to the shelf, not to a bottle standing near it)
            best = min(objs, key=objs.get) if objs and min(objs.values()) < 0.025 else \
                (min(dist, key=dist.get) if dist else 0)
            if best and dist[best] < 0.05:
                _absorb(lab, counts, extent, boxes, cid, best, view.points)
            continue
        t = int(np.argmax(nb * (counts[: len(nb)] * ratio > counts[cid])))
        if t == 0 or nb[t] == 0 or counts[t] * ratio <= counts[cid] or too_big(t):
            continue
        d, _ = tree.query(P[ring & (sub == t)], k=1)
        zf = float(np.median(np.linalg.norm(P[m] - view.centre, axis=1))) / fx
        gap_px = max(gap, 4.0 * zf)  # the ring is up to 3 pixels away
        # joined along much of the shared boundary (a can standing in a bowl is not: depth jumps round its rim)
        joined = np.mean(d < gap_px) >= 0.3
        # a part: small and either attached (its nearest points within a few pixel footprints: a mug's handle, a
        # duck's beak) or seen over the larger cluster and close to its surface (a stem in an apple's dimple).
        # An apple placed a centimetre from a basket is neither (the table around it is not the basket); a can
        # standing in a bowl is seen over it but rises far above the bowl's surface.
        part = False
        if counts[cid] < 0.2 * counts[t]:
            part = float(np.partition(d, min(2, len(d) - 1))[min(2, len(d) - 1)]) < gap_px
            if not part and nb[t] >= 0.7 * around.sum():
                dp, _ = cKDTree(P[sub == t]).query(P[m], k=1)
                part = float(np.median(dp)) < 0.015 and percentile(dp, 90) < 0.03
        if joined or part:
            _absorb(lab, counts, extent, boxes, cid, t, view.points)
    return lab


def _absorb(lab: np.ndarray, counts: np.ndarray, extent: dict[int, tuple[np.ndarray, np.ndarray] | None],
            boxes: list[tuple[slice, slice] | None], cid: int, t: int, points: np.ndarray) -> None:
    bc, bt = boxes[cid], boxes[t]
    sub = lab[bc]
    own = sub == cid
    part = extent.pop(cid, None)
    if t in extent:  # the absorber's box grows by the part's (otherwise it is measured when next asked)
        if part is None:
            p = points[bc][own]
            part = (p.min(0), p.max(0)) if len(p) else None
        whole = extent[t]
        extent[t] = part if whole is None else whole if part is None else \
            (np.minimum(whole[0], part[0]), np.maximum(whole[1], part[1]))
    sub[own] = t
    boxes[t] = bc if bt is None else tuple(slice(min(a.start, b.start), max(a.stop, b.stop))
                                           for a, b in zip(bc, bt, strict=True))
    boxes[cid] = None
    counts[t] += counts[cid]
    counts[cid] = 0


def split_components(view: View, support: Support, intr: Intrinsics, cfg: PerceptionConfig,
                     fg: np.ndarray | None = None) -> Segmentation:
    """Cluster a view's foreground and sort the clusters into objects, structure and noise."""
    if fg is None:
        fg = foreground(view, support)
    blurred = edges_blurred(view.depth)  # (once: the links and the clean-up both ask)
    lab, _ = cluster(view, fg, intr, cfg.colour_split, support.plane[:3], blurred)
    h, w = fg.shape
    # renumber compactly, drop specks, then fold small parts into what they hang on
    flat = lab.ravel()
    counts = np.bincount(flat)
    keep = counts >= 4
    keep[0] = False
    remap = np.zeros(counts.size, np.int32)
    remap[keep] = np.arange(1, keep.sum() + 1)
    lab = merge_parts(view, remap[lab], intr.fx, max_size=cfg.max_object_size)
    flat = lab.ravel()
    counts = np.bincount(flat)
    min_px = _scaled_px(cfg, (h, w))
    ids = np.flatnonzero(counts >= min_px)
    ids = ids[ids > 0]
    out = np.zeros((h, w), np.int32)
    structure = np.zeros((h, w), bool)
    border: list[bool] = []
    if not len(ids):
        return Segmentation(out, structure, border)
    # per-cluster statistics in one pass: bounding boxes in the support's frame, heights, centroids
    pts = view.points.reshape(-1, 3)
    sel = np.isin(flat, ids)
    li = flat[sel]
    remap = np.zeros(counts.size, np.int64)
    remap[ids] = np.arange(len(ids))
    j = remap[li]
    p = pts[sel].astype(np.float64)
    p2 = support.to_plane2d(p.astype(np.float32)).astype(np.float64)
    hh = support.height(p.astype(np.float32)).astype(np.float64)
    q = np.concatenate([p2, hh[:, None]], axis=1)
    lo = np.full((len(ids), 3), np.inf)
    hi = np.full((len(ids), 3), -np.inf)
    np.minimum.at(lo, j, q)
    np.maximum.at(hi, j, q)
    cen = np.zeros((len(ids), 2))
    np.add.at(cen, j, p2)
    cen /= counts[ids][:, None]
    zmean = np.zeros(len(ids))
    np.add.at(zmean, j, view.depth.ravel()[sel].astype(np.float64))
    zmean /= counts[ids]
    min_top = MIN_TOP * support.threshold(zmean)  # far away, noise bumps on the table are taller
    ext = hi - lo
    over_table = points_in_hull(cen, support.hull, margin=0.03) if len(support.hull) >= 3 \
        else np.ones(len(ids), bool)
    vv, uu = np.divmod(np.flatnonzero(sel), w)
    on_border = np.zeros(len(ids), bool)
    edge = (uu <= 1) | (vv <= 1) | (uu >= w - 2) | (vv >= h - 2)
    np.logical_or.at(on_border, j, edge)
    k = 0
    for n, cid in enumerate(ids):
        size = float(np.max(ext[n]))
        if size > cfg.max_object_size:
            structure |= lab == cid
            continue
        # tiny bumps (noise, a sheet of paper) and things not standing over the table are not objects
        if hi[n, 2] < min_top[n] or not over_table[n]:
            continue
        k += 1
        out[lab == cid] = k
        border.append(bool(on_border[n]))
    out, groups = refine_objects(view, support, out, blurred)
    return Segmentation(out, structure, [any(border[g - 1] for g in grp) for grp in groups])


@SEGMENTERS.register("geometric")
class GeometricSegmenter:
    """Support-plane removal and clustering of RGB-D points (depth jumps, creases + colour)."""

    def __init__(self, cfg: PerceptionConfig, scan: Scan | None = None) -> None:
        self.cfg = cfg

    def segment(self, view: View, support: Support, intr: Intrinsics) -> Segmentation:
        return split_components(view, support, intr, self.cfg)


def _from_masks(view: View, support: Support, masks: list[np.ndarray], cfg: PerceptionConfig,
                intr: Intrinsics) -> Segmentation:
    """Turn possibly overlapping binary masks into a label image; small masks win overlaps."""
    h, w = view.shape
    fg = foreground(view, support)
    base = split_components(view, support, intr, cfg, fg)
    out = np.zeros((h, w), np.int32)
    min_px = _scaled_px(cfg, (h, w))
    k = 0
    border: list[bool] = []
    for m in sorted(masks, key=lambda m: -int(m.sum())):  # large first, so smaller ones overwrite
        m = m & fg & ~base.structure
        if m.sum() < min_px:
            continue
        k += 1
        out[m] = k
    # renumber survivors, drop those overwritten below the size limit
    final = np.zeros_like(out)
    n = 0
    for lab in range(1, k + 1):
        m = out == lab
        if m.sum() >= min_px:
            n += 1
            final[m] = n
            vv, uu = np.nonzero(m)
            border.append(bool(uu.min() <= 1 or vv.min() <= 1 or uu.max() >= w - 2 or vv.max() >= h - 2))
    return Segmentation(final, base.structure, border)


@SEGMENTERS.register("oracle")
class OracleSegmenter:
    """Ground-truth instance masks of the first view. PRIVILEGED: simulated scans only."""

    def __init__(self, cfg: PerceptionConfig, scan: Scan | None = None) -> None:
        if scan is None or not scan.has_masks or not scan.has_ground_truth:
            raise ScanError("the oracle segmenter needs a simulated scan with masks/ and scene.json; "
                            "use --segmenter geometric for real scans")
        self.cfg, self.scan = cfg, scan
        gt = scan.ground_truth()
        robot = int(gt.get("robot_mask_id", 255))
        # furniture and cloths are support surfaces, not objects to rearrange
        self.ids = [int(o["id"]) for o in gt.get("objects", [])
                    if not ({"support", "furniture"} & set(o.get("tags", []))) and int(o["id"]) != robot]

    def segment(self, view: View, support: Support, intr: Intrinsics) -> Segmentation:
        gt = self.scan.mask(view.index)
        masks = [gt == i for i in self.ids if (gt == i).any()]
        return _from_masks(view, support, masks, self.cfg, intr)


@SEGMENTERS.register("sam")
class SamSegmenter:
    """Segment Anything (transformers' SamModel), automatic masks; masks over 30% of the image dropped."""

    def __init__(self, cfg: PerceptionConfig, scan: Scan | None = None) -> None:
        self.cfg = cfg
        self._pipe = None
        self._load()  # on construction (not import): a missing model fails before the slow work

    def _load(self):
        if self._pipe is None:
            try:
                from transformers import SamModel, SamProcessor, pipeline
            except ImportError as exc:
                raise WeightsNotFoundError("the sam segmenter needs transformers: pip install 'dream2real[clip]'") \
                    from exc
            name = self.cfg.sam.model
            local = Path(name).expanduser()
            src = str(local) if local.is_dir() else name
            try:
                model = SamModel.from_pretrained(src, local_files_only=True).eval()
                proc = SamProcessor.from_pretrained(src, local_files_only=True)
                self._pipe = pipeline("mask-generation", model=model, image_processor=proc.image_processor,
                                      device=self.cfg.device)
            except (OSError, ValueError) as exc:
                raise WeightsNotFoundError(
                    f"Segment Anything model {name!r} not found (looked in {local} and the Hugging Face hub cache); "
                    f"download it once with `huggingface-cli download {name}` on a machine with internet or pass a "
                    f"local folder with --sam-model PATH, or use --segmenter geometric ({type(exc).__name__})"
                ) from None
        return self._pipe

    def segment(self, view: View, support: Support, intr: Intrinsics) -> Segmentation:
        from PIL import Image

        pipe = self._load()
        res = pipe(Image.fromarray(view.rgb), points_per_batch=64)
        h, w = view.shape
        masks = [np.asarray(m, bool) for m in res["masks"]]
        masks = [m for m in masks if m.shape == (h, w) and m.mean() <= 0.30]
        return _from_masks(view, support, masks, self.cfg, intr)
