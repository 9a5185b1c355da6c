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
    handle: np.ndarray | None  # (3,) unit horizontal, as scanned; None when nothing sticks out


def _principal(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    w, v = np.linalg.eigh(np.cov(q.T) + 1e-12 * np.eye(3))
    proj = q @ v
    ext = proj.max(0) - proj.min(0)
    order = np.argsort(-ext, kind="stable")
    return v[:, order], ext[order]


def _radius_profile(q: np.ndarray, axis: np.ndarray) -> tuple[float, float]:
    """Mean radial distance from the axis in the lowest and highest fifth along it."""
    s = q @ axis
    r = np.linalg.norm(q - np.outer(s, axis), axis=1)
    lo, hi = np.quantile(s, [0.2, 0.8])
    a = float(np.median(r[s <= lo])) if np.any(s <= lo) else 0.0
    b = float(np.median(r[s >= hi])) if np.any(s >= hi) else 0.0
    return a, b


def _is_round(q: np.ndarray, axis: np.ndarray) -> bool:
    """The cross-section about ``axis`` is round: points' radial distances vary little around it."""
    s = q @ axis
    flat = q - np.outer(s, axis)
    e1 = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    ang = np.arctan2(flat @ e2, flat @ e1)
    r = np.linalg.norm(flat, axis=1)
    bins = np.floor((ang + np.pi) / (2 * np.pi) * 16).astype(int) % 16
    reach = np.array([r[bins == b].max() if np.any(bins == b) else np.nan for b in range(16)])
    seen = reach[np.isfinite(reach)]
    if len(seen) < 8:  # a scan sees one side: judge the half it sees
        return False
    return float(seen.std() / max(seen.mean(), 1e-9)) < 0.12


def object_axes(points: np.ndarray) -> ObjectAxes:
    P = np.asarray(points, np.float64)
    c = P.mean(0)
    q = P - c
    A, ext = _principal(q)
    thin = A[:, 2]
    up = np.array([0.0, 0.0, 1.0])
    round_ = False
    # a symmetry axis: the two other extents alike, this one different, the cross-section round
    for k, (a, b) in ((0, (1, 2)), (2, (0, 1))):
        alike = ext[b] > 0.85 * ext[a]
        differs = ext[k] > 1.2 * ext[a] if k == 0 else ext[k] < 0.8 * ext[b]
        if alike and differs and _is_round(q, A[:, k]):
            up, round_ = A[:, k].copy(), True
            break
    standing = abs(float(up[2])) > np.cos(np.deg2rad(VERTICAL_DEG))
    if round_:
        if up[2] < 0 and standing:
            up = -up
        if not standing:
            ra, rb = _radius_profile(q, up)  # low end (along -up) vs high end
            if max(ra, rb) > 1.15 * min(ra, rb):
                up = up if rb < ra else -up  # the narrower end is the top
            else:
                s = q @ up
                mid = 0.5 * (s.min() + s.max())
                up = up if float(np.mean(s)) < mid else -up  # the heavier end down
    handle = _handle(q, up)
    return ObjectAxes(up / np.linalg.norm(up), round_, standing, thin, A[:, 0], handle)


def _handle(q: np.ndarray, up: np.ndarray) -> np.ndarray | None:
    """The horizontal (perpendicular to ``up``) direction the object reaches furthest in beyond its body."""
    s = q @ up
    flat = q - np.outer(s, up)
    e1 = np.cross(up, [1.0, 0.0, 0.0] if abs(up[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(up, e1)
    xy = np.stack([flat @ e1, flat @ e2], 1)
    centre = np.median(xy, axis=0)
    ang = np.linspace(0, 2 * np.pi, 72, endpoint=False)
    U = np.stack([np.cos(ang), np.sin(ang)], 1)
    reach = ((xy - centre) @ U.T).max(0)
    opposite = np.roll(reach, 36)
    k = int(np.argmax(reach - opposite))
    if reach[k] - opposite[k] < 0.25 * max(float(opposite[k]), 1e-3):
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


def goal_rotations(kind: str, params: dict, points: np.ndarray, view: ViewFrame) -> np.ndarray:
    """(O, 3, 3) rotations (about the object's centroid, world frame) that achieve an orientation goal."""
    ax = object_axes(points)
    z = np.array([0.0, 0.0, 1.0])
    up = ax.up
    if kind == "upright":
        if ax.round:
            if ax.standing:  # asked to stand up while standing on its axis: it stands the wrong way up
                up = -up
            return _dedupe(_yawed(_align(up, z)))
        long = ax.long if ax.long[2] >= 0 else -ax.long
        if abs(float(long[2])) > np.cos(np.deg2rad(VERTICAL_DEG)):  # standing on end already: the other end
            long = -long
        # a box lying down stands on an end: its longest axis vertical, the end nearer the table down
        return _dedupe(_yawed(_align(long, z)) + _yawed(_align(-long, z)))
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
