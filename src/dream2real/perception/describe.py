"""Weight-free descriptions of perceived objects: shape class, colour words, size and place.

What the fused geometry and colours show, without any learned model:

- *shape class*: measured from the object's solid (its surface points plus the carved underside) and its
  signed-distance field: an enclosed cavity below the rim makes it an open container (a bowl when wider than
  tall, a cup, a cup with a handle when something sticks out of its round body, an open box when its
  cross-section is not round); otherwise it is flat, long (curved or straight), a cylinder (one with a neck
  when its top end is clearly narrower; its cross-section must be able to be a circle, and from one view its
  sides must not be two planes at right angles), a box (its solid fills the prism over its rectangular
  footprint, or from one view, which leaves the footprint loose, its sides are planes at right angles), a
  round object (as tall as wide, bulging, its surface facing every way, or egg-shaped and lying on its long
  side) or just an object;
- *colour words* (perception/colour.py): the named colours covering a fair share of its points, after a
  white balance estimated from the scene's brightest neutral surfaces (so a scene lit warm does not turn a
  white mug orange);
- *size*: small, medium-sized or large by its largest extent;
- *place*: on the table, on a level of a piece of furniture, on or in another object.

These are measurements, not guesses at what the object is: the names they give ("a small red round object")
are what the language stage grounds an everyday noun against through its lexicon (language.lexicon).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy import ndimage

from dream2real.perception.colour import object_colours, white_balance, white_level

if TYPE_CHECKING:
    from dream2real.perception.model import ObjectModel, SceneModel

# shape class -> the words a name uses for it
SHAPE_WORDS: dict[str, str] = {
    "round": "round object", "cylinder": "cylinder", "necked": "necked cylinder", "box": "box",
    "flat": "flat object", "disc": "disc", "long": "long object", "curved": "long curved object",
    "bowl": "bowl", "cup": "cup", "mug": "cup with a handle", "open box": "open box", "object": "object",
}
OPEN_SHAPES = frozenset({"bowl", "cup", "mug", "open box"})

FLAT_MAX = 0.035  # metres: thinner than this (and much thinner than wide) is flat
ROUND_SECTION_MIN = 0.4  # least ratio of a cylinder's two diameters as measured (one view sees half its depth)
OVOID_MAX = 1.6  # most elongation of an egg-shaped solid (a lemon's is about 1.3-1.5)
RIM_ENCLOSES = 0.8  # share of directions from a cell in which an open container's rim must rise around it
ROUND_FILL_MAX = 0.88  # a footprint filling more of its smallest rectangle than this is no disc (pi/4 ~ 0.79)
SLOPED_BALL = 0.4  # a surface this much sloped is a ball's (about half of a sphere's is; a can's is under 0.3)
BALL_HEIGHT_MIN = 0.55  # least height over width of a ball, as measured (below half, a sphere's cap is a dome)
FACETED_MIN = 0.65  # side faces this much at right angles are a box's, not a cylinder's (see _facets)
FACET_MIN_POINTS = 100  # fewer sideways normals than this tell nothing of the sides


def size_word(extent: float) -> str:
    """small, medium-sized or large, by the largest extent in metres."""
    return "small" if extent < 0.06 else ("large" if extent > 0.18 else "medium-sized")


@dataclass
class Description:
    """What perception measured about one object (stored in its ``extra["describe"]``)."""

    shape: str  # a key of SHAPE_WORDS
    colours: list[str]  # colour words, most common first
    size: list[float]  # extents along its principal axes, largest first (metres)
    height: float  # metres above its base
    place: str = ""  # "on the table", "in the blue bowl", ...
    features: dict[str, float] = field(default_factory=dict)  # the measurements the shape class came from

    @property
    def size_word(self) -> str:
        return size_word(max(self.size, default=0.0))

    @property
    def colour_phrase(self) -> str:
        return " and ".join(self.colours[:2])

    @property
    def name(self) -> str:
        """"blue and white bowl", "red round object": colour words and the shape's words."""
        return " ".join(w for w in (self.colour_phrase, SHAPE_WORDS[self.shape]) if w)

    @property
    def pose(self) -> str:
        """"lying on its side" for a round object whose axis is horizontal (a knocked-over bottle or can)."""
        return "lying on its side" if self.features.get("lying", 0.0) > 0.5 else ""

    def sentence(self) -> str:
        phrase = " ".join(w for w in (self.size_word, self.colour_phrase, SHAPE_WORDS[self.shape]) if w)
        return " ".join(w for w in (f"{'an' if phrase[:1] in 'aeiou' else 'a'} {phrase}", self.pose, self.place) if w)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["size"] = [round(float(v), 4) for v in self.size]
        d["height"] = round(float(self.height), 4)
        d["features"] = {k: round(float(v), 3) for k, v in self.features.items()}
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Description:
        return cls(str(d["shape"]), [str(c) for c in d.get("colours", [])], [float(v) for v in d.get("size", [])],
                   float(d.get("height", 0.0)), str(d.get("place", "")),
                   {k: float(v) for k, v in d.get("features", {}).items()})


# ------------------------------------------------------------------ shape
def _cavity(obj: ObjectModel, base: float) -> tuple[float, float]:
    """(share of the footprint that is an enclosed hollow below the rim, the hollow's depth / height).

    Read from the signed-distance field (space carving marks space free only where some view saw through it,
    so a closed can is solid however little of its lid was seen): per column, the top of the solid; the hollow
    is the part of the footprint whose top lies well below the object's top and that the high part encloses.
    """
    fld = obj.sdf
    if fld is None:
        return 0.0, 0.0
    solid = _solid_above(obj, base + fld.voxel_size)  # the carved part under the base is no wall
    z = fld.origin[2] + fld.voxel_size * np.arange(solid.shape[2])
    cols = solid.any(2)
    if cols.sum() < 9:
        return 0.0, 0.0
    top = np.where(cols, z[solid.shape[2] - 1 - np.argmax(solid[:, :, ::-1], axis=2)], -np.inf)
    zmax = float(top[cols].max())
    height = zmax - base
    if height < 0.015:
        return 0.0, 0.0
    # a thin wall is one voxel wide with gaps where the carving nicked it: close them before asking what it encloses
    high = ndimage.binary_dilation(top >= base + 0.7 * height)
    holes = _enclosed(high) & ~high
    footprint = ndimage.binary_fill_holes(high | holes | cols)
    if not holes.any():
        return 0.0, 0.0
    depth = (zmax - float(np.median(np.where(cols[holes], top[holes], base)))) / height
    return float(holes.sum() / max(footprint.sum(), 1)), float(depth)


def _enclosed(high: np.ndarray, directions: int = 16) -> np.ndarray:
    """Cells of a 2-D grid that ``high`` surrounds: a straight line from the cell meets it in at least
    ``RIM_ENCLOSES`` of ``directions`` evenly spaced directions. A rim seen whole encloses its inside in every
    direction; one view of a bowl misses a stretch of its rim where something in front hides it, or where the
    rim is seen edge-on, and the inside is still enclosed on most sides (the inner corner of an L-shaped object
    only on a quarter of them)."""
    out = np.zeros(high.shape, bool)
    if not high.any():
        return out
    (i0, j0), (i1, j1) = np.argwhere(high).min(0), np.argwhere(high).max(0) + 1
    box = high[i0:i1, j0:j1]  # only inside the rim's box can a cell be enclosed
    n, m = box.shape
    hits = np.zeros(box.shape, np.int32)
    for a in np.linspace(0.0, 2 * np.pi, directions, endpoint=False):
        met = np.zeros(box.shape, bool)
        steps = {(int(round(k * np.cos(a))), int(round(k * np.sin(a)))) for k in range(1, n + m + 1)}
        for di, dj in steps:  # cell (i, j) meets the rim at (i + di, j + dj): whole-array slices
            if abs(di) < n and abs(dj) < m:
                met[max(0, -di):n - max(0, di), max(0, -dj):m - max(0, dj)] |= \
                    box[max(0, di):n - max(0, -di), max(0, dj):m - max(0, -dj)]
        hits += met
    out[i0:i1, j0:j1] = hits >= int(np.ceil(RIM_ENCLOSES * directions))
    return out


def _curvature(q: np.ndarray, long_axis: np.ndarray, side_axis: np.ndarray) -> float:
    """How far the middle of a long object's centre line lies off the line through its ends, over its length."""
    s, t = q @ long_axis, q @ side_axis
    edges = np.quantile(s, np.linspace(0, 1, 9))
    mids = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        sel = (s >= a) & (s <= b)
        if sel.sum() < 5:
            return 0.0
        mids.append((float(np.median(s[sel])), float(np.median(t[sel]))))
    m = np.array(mids)
    (s0, t0), (s1, t1) = m[0], m[-1]
    line = t0 + (m[:, 0] - s0) * (t1 - t0) / max(s1 - s0, 1e-9)
    return float(np.max(np.abs(m[:, 1] - line)) / max(float(s.max() - s.min()), 1e-9))


def _sloped(normals: np.ndarray) -> float:
    """Share of surface normals neither near vertical nor near horizontal: a ball's surface faces every way
    (about half of it is sloped), a can's or a box's faces up or sideways (little is)."""
    n = np.asarray(normals, np.float64)
    n = n[np.linalg.norm(n, axis=1) > 0.5]
    if len(n) < 20:
        return 0.0
    nz = np.abs(n[:, 2]) / np.linalg.norm(n, axis=1)
    return float(np.mean((nz > 0.35) & (nz < 0.9)))


def _facets(normals: np.ndarray) -> float:
    """How much the side faces are two upright planes at right angles: the length of the mean of exp(4i theta)
    over the azimuths theta of the near-horizontal normals (period 90 degrees, so a box's four sides fall on one
    point). A box's sides give ~1; a standing cylinder's, all round or half seen from one view (weighted by the
    cosine its pixels fall off with), ~0.1; a lying one's ~1 too (they face the two ways across its axis).
    0 when fewer than ``FACET_MIN_POINTS`` normals face sideways."""
    n = np.asarray(normals, np.float64)
    n = n[np.linalg.norm(n, axis=1) > 0.5]
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    side = n[np.abs(n[:, 2]) < 0.35]
    if len(side) < FACET_MIN_POINTS:
        return 0.0
    theta = np.arctan2(side[:, 1], side[:, 0])
    return float(np.hypot(np.cos(4 * theta).mean(), np.sin(4 * theta).mean()))


def _outline_roundness(xy: np.ndarray) -> float:
    """Relative rms residual of a circle fitted to the x-y outline (its convex hull, sampled evenly along the
    perimeter; the fifth furthest off the first fit, a handle, left out): a disc's outline ~0, a square's ~0.06."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = xy[ConvexHull(xy).vertices]
    except (QhullError, ValueError):
        return 1.0
    a, b = hull, np.roll(hull, -1, axis=0)
    seg = np.linalg.norm(b - a, axis=1)
    per = float(seg.sum())
    if per <= 0:
        return 1.0
    t = np.linspace(0, per, 96, endpoint=False)
    k = np.searchsorted(np.cumsum(seg), t, side="right").clip(0, len(seg) - 1)
    start = np.concatenate([[0.0], np.cumsum(seg)[:-1]])[k]
    pts = a[k] + (b[k] - a[k]) * ((t - start) / np.maximum(seg[k], 1e-12))[:, None]
    res = 1.0
    for _ in range(2):
        M = np.stack([pts[:, 0], pts[:, 1], np.ones(len(pts))], 1)
        sol, *_ = np.linalg.lstsq(M, (pts ** 2).sum(1), rcond=None)
        c = sol[:2] / 2
        R = float(np.sqrt(max(sol[2] + c @ c, 1e-12)))
        r = np.linalg.norm(pts - c, axis=1)
        res = float(np.sqrt(np.mean((r - R) ** 2)) / R)
        pts = pts[np.abs(r - R) <= np.quantile(np.abs(r - R), 0.8)]
    return res


def _solid_above(obj: ObjectModel, base: float) -> np.ndarray:
    """The field's solid voxels above the base, in the largest connected part of its footprint and within the
    observed points' footprint (carving leaves solid slivers where no view looked: behind the object, at its
    foot)."""
    fld = obj.sdf
    assert fld is not None
    vs = fld.voxel_size
    z = fld.origin[2] + vs * np.arange(fld.values.shape[2])
    solid = (fld.values < 0) & (z > base)[None, None, :]
    if len(obj.points):
        lo, hi = obj.points[:, :2].min(0) - 0.005, obj.points[:, :2].max(0) + 0.005
        xs = fld.origin[0] + vs * np.arange(solid.shape[0])
        ys = fld.origin[1] + vs * np.arange(solid.shape[1])
        solid &= ((xs >= lo[0]) & (xs <= hi[0]))[:, None, None] & ((ys >= lo[1]) & (ys <= hi[1]))[None, :, None]
    lab, n = ndimage.label(solid.any(2), structure=np.ones((3, 3)))
    if n > 1:
        keep = 1 + int(np.argmax(np.bincount(lab.ravel())[1:]))
        solid &= (lab == keep)[:, :, None]
    return solid


def _min_rect(xy: np.ndarray) -> float:
    """Area of the smallest rectangle (any rotation) around 2-D points: rotating calipers over the hull's edges."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = xy[ConvexHull(xy).vertices]
    except (QhullError, ValueError):
        return 0.0
    e = np.roll(hull, -1, axis=0) - hull
    ang = np.arctan2(e[:, 1], e[:, 0])
    c, s = np.cos(ang), np.sin(ang)
    u = hull @ np.stack([c, s])  # (hull points, edges): coordinates along each edge
    v = hull @ np.stack([-s, c])
    return float(np.min((u.max(0) - u.min(0)) * (v.max(0) - v.min(0))))


def _solid_fills(obj: ObjectModel, base: float) -> tuple[float, float]:
    """(footprint over its smallest rectangle, volume over footprint x height) of the field's solid above the base.

    A box fills both (~1, ~1), a standing cylinder its rectangle by pi/4 and its prism fully, a ball both by
    about pi/4 and 2/3: measured on voxels, so it holds for objects too small for their normals to be read.
    """
    fld = obj.sdf
    if fld is None:
        return 0.0, 0.0
    vs = fld.voxel_size
    solid = _solid_above(obj, base)
    z = fld.origin[2] + vs * np.arange(fld.values.shape[2])
    # an open container's floor is thinner than a voxel above its base: its footprint is what its walls enclose
    cols = ndimage.binary_fill_holes(solid.any(2))
    if cols.sum() < 9:
        return 0.0, 0.0
    ij = np.argwhere(cols).astype(np.float64)
    corners = np.concatenate([ij + d for d in ((0, 0), (0, 1), (1, 0), (1, 1))]) * vs
    rect = _min_rect(corners)
    has = solid.any(2)
    top = z[solid.shape[2] - 1 - np.argmax(solid[:, :, ::-1], axis=2)][has]
    height = float(top.max() - base)
    area = float(cols.sum()) * vs * vs
    volume = float(np.count_nonzero(solid)) * vs ** 3
    return area / max(rect, 1e-12), volume / max(area * height, 1e-12)


def shape_features(obj: ObjectModel, base: float, one_view: bool = False) -> dict[str, float]:
    """The measurements the shape class is decided from (all scale-free except ``thin`` and ``height``).
    ``one_view``: the scan has a single view, whose carving leaves the solid's foot shaped by what it hid."""
    # the object's axes, roundness and handle: the same analysis the orientation goals use (one definition)
    from dream2real.imagination.orientation import object_axes, radius_profile
    from dream2real.perception.model import solid_points

    P = solid_points(obj).astype(np.float64)
    P = P[P[:, 2] >= base - 0.002]
    if len(P) < 30:
        return {}
    ax = object_axes(P, obj.points, obj.normals)
    q = P - P.mean(0)
    A = np.stack([ax.long, np.cross(ax.thin, ax.long), ax.thin], 1)
    ext = np.sort(ax.extents)[::-1]
    hollow, depth = _cavity(obj, base)
    height = float(P[:, 2].max() - base)
    f = {"e1": ext[0], "e2": ext[1], "e3": ext[2], "height": height, "hollow": hollow, "hollow_depth": depth,
         "round_axis": float(ax.round), "standing": float(ax.standing), "handle": float(ax.handle is not None),
         "lying": float(ax.round and not ax.standing),
         "sloped": _sloped(obj.normals), "facets": _facets(obj.normals) if one_view else 0.0,
         "outline": _outline_roundness(P[:, :2]),
         # one view carves the solid's foot by what it hid (a bowl's far side, the table behind it): its rim's
         # outline is the one a round container shows; seen from all round, the whole outline is
         "rim_outline": _outline_roundness(P[P[:, 2] >= base + 0.7 * height, :2]) if one_view else 1.0,
         # seen from all round, the seen surface's outline leaves out the solid no view saw (where two balls
         # touch); one view's seen surface is only its front
         "seen_outline": 1.0 if one_view else _outline_roundness(np.asarray(obj.points, np.float64)[:, :2]),
         "curvature": _curvature(q, ax.long, A[:, 1]) if ext[0] > 2 * ext[1] else 0.0}
    f["footprint_fill"], f["prism_fill"] = _solid_fills(obj, base)
    if ax.round:
        lo, hi = radius_profile(q, ax.up)
        f["neck"] = float(hi / max(lo, 1e-9))  # top end's radius over the bottom end's (ax.up: its top)
        f["axis_length"] = float((q @ ax.up).max() - (q @ ax.up).min())
    return f


def _round_section(f: dict[str, float]) -> bool:
    """Whether the cross-section across the round axis can be a circle: of the two extents other than the one
    along the axis, the smaller is at least ``ROUND_SECTION_MIN`` of the larger (a single view sees about half
    a cylinder's depth; a book standing on its edge is no cylinder, whatever its axis analysis found)."""
    ext = sorted((f["e1"], f["e2"], f["e3"]), reverse=True)
    along = f.get("axis_length", ext[0])
    ext.pop(min(range(3), key=lambda i: abs(ext[i] - along)))
    return ext[1] >= ROUND_SECTION_MIN * ext[0]


def classify(f: dict[str, float]) -> str:
    """The shape class of the measurements ``f`` (see the module's docstring)."""
    if not f:
        return "object"
    e1, e2, e3 = f["e1"], f["e2"], f["e3"]
    # seen from above, a disc fills pi/4 of its smallest rectangle and a box all of it
    round_outline = f["outline"] < 0.08 and f["footprint_fill"] < ROUND_FILL_MAX
    if f["round_axis"] > 0.5 and f.get("neck", 1.0) < 0.75 and f.get("axis_length", 0.0) >= 2.0 * e3:
        return "necked"  # a bottle, standing or lying: a round body and a narrower top end
    if e1 > 3 * e2:
        return "curved" if f["curvature"] > 0.08 else "long"
    if e3 < FLAT_MAX and e3 < 0.3 * e2:
        return "disc" if round_outline and e2 > 0.8 * e1 else "flat"
    if f["hollow"] >= 0.15 and f["hollow_depth"] >= 0.35:
        # a container's rim is the circle a round one shows, whatever one view's carving left around its foot
        round_rim = min(f["outline"], f.get("rim_outline", 1.0)) < 0.08 and f["footprint_fill"] < ROUND_FILL_MAX
        if round_rim or f["handle"] > 0.5:
            if e2 >= 1.6 * f["height"]:
                # wide and low: a bowl, unless its footprint fills its rectangle (square corners: a basket
                # or a box, whose rim or handle read as a handle)
                return "open box" if f["footprint_fill"] >= ROUND_FILL_MAX else "bowl"
            return "mug" if f["handle"] > 0.5 else "cup"
        return "open box"
    if e1 > 2.5 * e2:
        return "curved" if f["curvature"] > 0.08 else "long"
    # a ball: round seen from above, as tall as wide, bulging: its solid fills 2/3 of its prism, not all, and its
    # surface faces every way (a can's faces up or sideways), or its surface is so sloped that it bulges whatever
    # its fill (a ball sunk into a cloth or cut by its base is a cap filling more of its prism; no can is)
    bulging = (f["prism_fill"] < 0.8 and f["sloped"] > 0.3) or f["sloped"] > SLOPED_BALL
    # its outline from above round: the solid's, or the seen surface's (without the solid no view saw where it
    # touches a neighbour); as tall as wide, or a sphere cut at most at its middle (sunk into a cloth, cut by
    # its base): taller than 0.55 of its second extent (the first takes in that unseen solid too)
    ball_outline = round_outline or (f.get("seen_outline", 1.0) < 0.08 and f["footprint_fill"] < ROUND_FILL_MAX)
    ball = ball_outline and bulging and f["height"] > BALL_HEIGHT_MIN * e2
    # lying on its long side, an egg-shaped solid (a lemon, an egg, a potato) has an elliptic outline, filling
    # its rectangle as a disc does, and a round cross-section: as tall and as thick as it is wide
    ovoid = (bulging and f["footprint_fill"] < 0.8 and e1 <= OVOID_MAX * e2 and f["height"] > 0.6 * e2
             and e3 > 0.85 * e2)
    ball = ball or ovoid
    # flat sides at right angles are no cylinder's, whatever the axis analysis found (one view of a box's two
    # sides, its normals smoothed over the edge between them, reads as a round axis). Measured with one view
    # only (with views all round the fills decide), and not for a lying round body, whose sideways normals
    # face the two ways across its axis as a box's sides do
    faceted = f.get("facets", 0.0) >= FACETED_MIN and not f.get("lying", 0.0)
    if f["round_axis"] > 0.5 and not ball and not faceted and f["prism_fill"] >= 0.75 and _round_section(f):
        return "cylinder"
    if ball:
        return "round"
    # a box: its footprint fills its rectangle and its solid the prism over it (voxels round a small one's corners)
    if not round_outline and f["footprint_fill"] >= 0.78 and f["prism_fill"] >= 0.78:
        return "box"
    # a solid filling the prism over its footprint whose sides show no round axis is a box whose outline's
    # circle fit came out loose (a near-square one's corners are close to a circle)
    if f["round_axis"] < 0.5 and f["footprint_fill"] >= 0.78 and f["prism_fill"] >= 0.9:
        return "box"
    # sides at right angles and a solid filling most of its prism: a box that one view's carving left a loose
    # footprint (the shadow behind it is carved by no view)
    if faceted and not round_outline and f["footprint_fill"] >= 0.7 and f["prism_fill"] >= 0.75:
        return "box"
    return "object"


# ------------------------------------------------------------------ colour, place
def _ordinal(k: int, n: int) -> str:
    if n == 2:
        return ("lower", "upper")[k]
    if k == n - 1:
        return "top"
    return ("bottom", "second", "third", "fourth", "fifth")[k] if k < 5 else f"level {k + 1}"


def places(model: SceneModel, descriptions: dict[int, Description], bases: dict[int, float | None]) -> dict[int, str]:
    """Per object: where it is ("on the table", "in the blue bowl", "on the lower shelf"); ``bases``: each object's
    lowest point (supports.object_base), computed once by the caller."""
    from dream2real.perception.model import support_height
    from dream2real.perception.supports import scene_levels

    table = support_height(model)
    levels = scene_levels(model)
    shelves: list[float] | None = None  # the background's level heights, computed when first needed
    boxes = {o.id: (o.points.min(0), o.points.max(0)) for o in model.objects if len(o.points)}
    out: dict[int, str] = {}
    for o in model.objects:
        if o.id not in boxes:
            continue
        base = bases.get(o.id)
        c = o.centroid
        for other in model.objects:  # inside or on top of another object
            if other.id == o.id or other.id not in boxes:
                continue
            lo, hi = boxes[other.id]
            if not (lo[0] < c[0] < hi[0] and lo[1] < c[1] < hi[1]) or base is None:
                continue
            name = descriptions[other.id].name if other.id in descriptions else other.name
            if descriptions.get(other.id) and descriptions[other.id].shape in OPEN_SHAPES and base < hi[2] - 0.005 \
                    and base > lo[2] - 0.01:
                out[o.id] = f"in the {name}"
                break
            if abs(base - hi[2]) < 0.02:
                out[o.id] = f"on the {name}"
                break
        if o.id in out or base is None:
            continue
        own = [lv for lv in levels.get(o.id, []) if abs(lv.z - base) < 0.015]
        if abs(base - table) < 0.015:
            out[o.id] = "on the table"
        elif own:
            # a level of the background's furniture under it: which one, counted from the bottom
            if shelves is None:
                shelves = sorted({round(lv.z, 2) for lv in model_levels(model)})
            zs = shelves
            k = int(np.argmin([abs(z - own[0].z) for z in zs])) if zs else 0
            out[o.id] = f"on the {_ordinal(k, len(zs))} shelf" if len(zs) > 1 else "on a raised surface"
    return out


def model_levels(model: SceneModel) -> list:
    """The background's raised levels (a shelf's boards), lowest first."""
    from dream2real.perception.model import support_height
    from dream2real.perception.supports import support_levels

    if not len(model.support.points):
        return []
    return support_levels(model.support.points, model.support.normals, support_height(model))


def describe_objects(model: SceneModel) -> dict[int, Description]:
    """Every object's description (shape, colours, size, place), deterministic for a given model."""
    from dream2real.perception.model import support_height
    from dream2real.perception.supports import object_base

    table = support_height(model)
    every = [o.colors for o in [model.support, *model.objects] if len(o.colors)]
    allc = np.concatenate(every) if every else np.zeros((0, 3))
    gains = white_balance(allc, every)
    white = white_level(allc, gains)
    out: dict[int, Description] = {}
    bases = {o.id: object_base(model, o) for o in model.objects}
    one_view = len(model.poses) == 1 or bool(model.config.get("one_view"))
    for o in model.objects:
        if not len(o.points):
            continue
        base = table if bases[o.id] is None else bases[o.id]
        f = shape_features(o, base, one_view=one_view)
        size = [f["e1"], f["e2"], f["e3"]] if f else sorted(np.asarray(o.size, float).tolist(), reverse=True)
        out[o.id] = Description(classify(f), object_colours(o, gains, white), size,
                                f.get("height", float(o.points[:, 2].max() - base)), "", f)
    for oid, where in places(model, out, bases).items():
        out[oid].place = where
    return out
