"""Orientation goals from the object model: which way is the object's top, where is its handle, and the
candidate rotations that stand it upright, turn it upside down, lay it on its side or flat, or make a
part face a direction.

Everything is read from the fused points (no labels):

- the *up line*: the axis of a round object (a bottle, a can, a cup: two principal extents alike, the
  cross-section round), else the object's current vertical;
- which end of that line is the top: a narrower end (a bottle's neck), else the end its mass is further
  from, else the current sign;
- the *handle*: the horizontal direction in which the object reaches furthest beyond its body;
- the *opening* of a container: its top.

An instruction asks for a change ("turn the mug upside down" is not said of a mug already upside down),
so a round object standing on its axis that is asked to stand upright is turned over, and an object asked
to turn upside down is flipped from how it stands now.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from dream2real.frame import ViewFrame

VERTICAL_DEG = 30.0  # an axis within this of vertical "stands"
YAWS = 8  # turns about the vertical tried for each way up


@dataclass(frozen=True)
class ObjectAxes:
    up: np.ndarray  # (3,) unit: the object's top, as scanned (world frame)
    round: bool  # the up line is a symmetry axis (a bottle, a can)
    standing: bool  # the up line is vertical now
    thin: np.ndarray  # (3,) unit: the axis of its smallest extent (for "flat")
    long: np.ndarray  # (3,) unit: the axis of its largest extent
    extents: np.ndarray  # (3,) extents along the principal axes, largest first
    handle: np.ndarray | None  # (3,) unit horizontal, as scanned; None when nothing sticks out


def _principal(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    w, v = np.linalg.eigh(np.cov(q.T) + 1e-12 * np.eye(3))
    proj = q @ v
    ext = proj.max(0) - proj.min(0)
    order = np.argsort(-ext, kind="stable")
    return v[:, order], ext[order]


def radius_profile(q: np.ndarray, axis: np.ndarray) -> tuple[float, float]:
    """Mean radial distance from the axis in the lowest and highest fifth along it."""
    s = q @ axis
    r = np.linalg.norm(q - np.outer(s, axis), axis=1)
    lo, hi = np.quantile(s, [0.2, 0.8])
    a = float(np.median(r[s <= lo])) if np.any(s <= lo) else 0.0
    b = float(np.median(r[s >= hi])) if np.any(s >= hi) else 0.0
    return a, b


def _basis(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    e1 = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(axis, e1)


def circle_fit(q: np.ndarray, axis: np.ndarray) -> tuple[float, float]:
    """(radius, relative rms residual) of a circle fitted to the points projected along ``axis``.

    An algebraic (Kasa) least-squares fit: it needs only an arc, and a scan sees about half of a round
    object. A box's cross-section fits badly (residual above ~0.1), a can's or a bottle's well.
    """
    cx, cy, R, e1, e2 = _kasa(q, axis)
    r = np.hypot(q @ e1 - cx, q @ e2 - cy)
    return R, float(np.sqrt(np.mean((r - R) ** 2)) / max(R, 1e-9))


def circle_centre(q: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """The centre of the circle :func:`circle_fit` fits, as a point (the component along ``axis`` is 0)."""
    cx, cy, _, e1, e2 = _kasa(q, axis)
    return cx * e1 + cy * e2


def _kasa(q: np.ndarray, axis: np.ndarray) -> tuple[float, float, float, np.ndarray, np.ndarray]:
    e1, e2 = _basis(axis)
    x, y = q @ e1, q @ e2
    M = np.stack([x, y, np.ones_like(x)], 1)
    sol, *_ = np.linalg.lstsq(M, x * x + y * y, rcond=None)
    cx, cy = float(sol[0] / 2), float(sol[1] / 2)
    return cx, cy, float(np.sqrt(max(sol[2] + cx * cx + cy * cy, 1e-12))), e1, e2


def round_axis(q: np.ndarray, normals: np.ndarray | None = None, height: float | None = None) -> np.ndarray | None:
    """The axis a round object (a can, a bottle, a cup) turns about, or None (a box, a ball).

    Tried: the vertical and the two horizontal principal directions. The axis whose cross-section is the
    best circle wins if that circle fits well and clearly better than the next axis's.
    """
    xy = q[:, :2]
    w, v = np.linalg.eigh(np.cov(xy.T) + 1e-12 * np.eye(2))
    cands = [np.array([0.0, 0.0, 1.0]), np.array([*v[:, 1], 0.0]), np.array([*v[:, 0], 0.0])]
    fits = []
    for i, a in enumerate(cands):
        side = q if normals is None else q[np.abs(normals @ a) < 0.35]  # the wall, not the lid's face
        if len(side) < 20:
            continue
        # circles fitted slice by slice along the axis: a bottle's neck is narrower than its body
        s_ax = side @ a
        edges = np.quantile(s_ax, np.linspace(0, 1, 5))
        slices = [side[(s_ax >= lo_) & (s_ax <= hi_)] for lo_, hi_ in zip(edges[:-1], edges[1:], strict=True)]
        fitted = [circle_fit(p, a) for p in slices if len(p) >= 15]
        if not fitted:
            continue
        R = max(f[0] for f in fitted)
        res = float(np.median([f[1] for f in fitted]))
        h = float(q[:, 2].max() - q[:, 2].min()) if height is None else height
        length = float(s_ax.max() - s_ax.min())
        if i > 0 and not (1.6 * R <= h <= 2.4 * R and length >= 2.4 * R and res < 0.06):
            continue  # lying on its side, a round object is as tall as it is wide across, and longer
        fits.append((R, res, i))
    if not fits:
        return None
    fits.sort(key=lambda f: f[1])
    R, res, i = fits[0]
    if res > 0.08 or (len(fits) > 1 and fits[1][1] < 1.5 * res) or R > 0.25:
        return None
    return cands[i] if i == 0 or normals is None else wall_axis(normals, cands[i])


def wall_axis(normals: np.ndarray, axis: np.ndarray, iterations: int = 3) -> np.ndarray:
    """A lying round object's axis refined from its wall's normals, which are all perpendicular to it: the
    direction least along them (their scatter's smallest eigenvector), the wall taken again about each estimate.

    The horizontal principal direction a lying object's axis is first taken as leans toward the side the scan saw
    more (1-6 degrees on the paper's shelf scans; the normals give 0.3-3.4); a bottle stood up along it stands
    tilted. The caps' and a neck's shoulders' normals (within 70 degrees of the axis) are left out."""
    a = np.asarray(axis, np.float64) / np.linalg.norm(axis)
    n = np.asarray(normals, np.float64)
    for _ in range(iterations):
        wall = n[np.abs(n @ a) < 0.35]
        if len(wall) < 20:
            break
        _, vec = np.linalg.eigh(wall.T @ wall)
        b = vec[:, 0]
        a = b if float(b @ a) >= 0 else -b
    return a


def object_axes(points: np.ndarray, surface: np.ndarray | None = None, normals: np.ndarray | None = None) -> ObjectAxes:
    """The object's axes from its solid ``points``; roundness from its ``surface`` points and their normals."""
    P = np.asarray(points, np.float64)
    c = P.mean(0)
    q = P - c
    A, ext = _principal(q)
    thin = A[:, 2]
    up = np.array([0.0, 0.0, 1.0])
    height = float(q[:, 2].max() - q[:, 2].min())  # the solid's: a scan does not see a lying can's underside
    a = round_axis(q, None) if surface is None else round_axis(np.asarray(surface, np.float64) - c, normals, height)
    round_ = a is not None
    if a is not None:
        up = a.copy()
    standing = abs(float(up[2])) > np.cos(np.deg2rad(VERTICAL_DEG))
    if round_:
        if up[2] < 0 and standing:
            up = -up
        if not standing:
            ra, rb = radius_profile(q, up)  # low end (along -up) vs high end
            if max(ra, rb) > 1.15 * min(ra, rb):
                up = up if rb < ra else -up  # the narrower end is the top
            else:
                s = q @ up
                mid = 0.5 * (s.min() + s.max())
                up = up if float(np.mean(s)) < mid else -up  # the heavier end down
    handle = _handle(q, up)
    return ObjectAxes(up / np.linalg.norm(up), round_, standing, thin, A[:, 0], ext, handle)


def _handle(q: np.ndarray, up: np.ndarray) -> np.ndarray | None:
    """The horizontal (perpendicular to ``up``) direction the object reaches furthest in beyond its body."""
    e1, e2 = _basis(up)
    xy = np.stack([q @ e1, q @ e2], 1)  # the part along ``up`` projects to nothing
    # the body's centre: a circle fitted to the outline (the mean and the median lean toward the handle)
    M = np.stack([xy[:, 0], xy[:, 1], np.ones(len(xy))], 1)
    sol, *_ = np.linalg.lstsq(M, (xy ** 2).sum(1), rcond=None)
    centre = sol[:2] / 2
    ang = np.linspace(0, 2 * np.pi, 72, endpoint=False)
    U = np.stack([np.cos(ang), np.sin(ang)], 1)
    reach = ((xy - centre) @ U.T).max(0)
    k = int(np.argmax(reach))
    if reach[k] < 1.3 * float(np.median(reach)):  # nothing sticks out well beyond the body
        return None
    d = U[k, 0] * e1 + U[k, 1] * e2
    return d / np.linalg.norm(d)


def _align(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector a to unit vector b."""
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    v = np.cross(a, b)
    c = float(a @ b)
    if np.linalg.norm(v) < 1e-9:
        if c > 0:
            return np.eye(3)
        perp = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        return Rotation.from_rotvec(np.pi * perp / np.linalg.norm(perp)).as_matrix()
    return Rotation.from_rotvec(v / np.linalg.norm(v) * np.arctan2(np.linalg.norm(v), c)).as_matrix()


def _yawed(R: np.ndarray, n: int = YAWS) -> list[np.ndarray]:
    return [Rotation.from_euler("z", 2 * np.pi * k / n).as_matrix() @ R for k in range(n)]


def _dedupe(mats: list[np.ndarray]) -> np.ndarray:
    out: list[np.ndarray] = []
    for R in mats:
        if all(np.arccos(np.clip((np.trace(R.T @ P) - 1) / 2, -1, 1)) > np.deg2rad(3) for P in out):
            out.append(R)
    return np.array(out)


def goal_rotations(kind: str, params: dict, points: np.ndarray, view: ViewFrame, surface: np.ndarray | None = None,
                   normals: np.ndarray | None = None) -> np.ndarray:
    """(O, 3, 3) rotations (about the object's centroid, world frame) that achieve an orientation goal."""
    ax = object_axes(points, surface, normals)
    z = np.array([0.0, 0.0, 1.0])
    up = ax.up
    if kind == "upright":
        if ax.round:
            if ax.standing:  # asked to stand up while standing on its axis: it stands the wrong way up
                up = -up
            return _dedupe(_yawed(_align(up, z)))
        long = ax.long if ax.long[2] >= 0 else -ax.long
        if abs(float(long[2])) > np.cos(np.deg2rad(VERTICAL_DEG)):  # standing on end already: the other end
            return _dedupe(_yawed(_align(-long, z)))
        if ax.extents[0] > 4.0 * ax.extents[2] and abs(float(ax.thin[2])) > np.cos(np.deg2rad(VERTICAL_DEG)):
            # a long flat thing lying flat (a book, a cereal box) stands on an end: its longest axis vertical
            return _dedupe(_yawed(_align(long, z)) + _yawed(_align(-long, z)))
        return _dedupe(_yawed(_align(z, -z)))  # otherwise it lies upside down: turn it over
    if kind == "upside_down":  # its top goes down
        return _dedupe(_yawed(_align(up, -z)))
    if kind == "flat":
        mats = _yawed(_align(ax.thin, z)) + _yawed(_align(ax.thin, -z))
        return _dedupe(mats)
    if kind == "on_side":
        mats = []
        for k in range(YAWS):
            a = 2 * np.pi * k / YAWS
            h = np.array([np.cos(a), np.sin(a), 0.0])
            R = _align(up, h)
            for roll in (0.0, np.pi / 2, np.pi, 3 * np.pi / 2):  # which side it lies on
                mats.append(Rotation.from_rotvec(roll * h).as_matrix() @ R)
        return _dedupe(mats)
    if kind == "facing":
        part, d = params.get("part"), params.get("direction")
        target = z if d == "up" else -z if d == "down" else np.array([*view.direction(d), 0.0])
        if part == "handle":
            if ax.handle is None:
                raise ValueError("no handle")
            R0 = _align(up, z)  # keep it standing; turn it about the vertical
            h = R0 @ ax.handle
            mats = [Rotation.from_euler("z", np.arctan2(target[1], target[0]) - np.arctan2(h[1], h[0]) + e)
                    .as_matrix() @ R0 for e in np.deg2rad([0.0, -10.0, 10.0])]
            return _dedupe(mats)
        R0 = _align(up, target)  # the opening is the top
        mats = [Rotation.from_rotvec(roll * target).as_matrix() @ R0 for roll in np.linspace(0, 2 * np.pi, 8, False)]
        return _dedupe(mats)
    raise ValueError(kind)
