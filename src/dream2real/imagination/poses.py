"""Candidate goal poses: a regular grid of positions times discretised orientations.

Object frame (the convention of every goal pose this stage returns): origin at the movable
object's *original* centroid (mean of its fused surface points), axes parallel to the world's.
A candidate is a rotation ``R`` about that centroid and a translation ``t`` (where the centroid
goes), so a scanned point ``p`` moves to ``R (p - c) + t``. The pose of the object frame is the
4x4 ``[R | t]``; the world-frame motion that takes the scanned object to the goal is
``[R | t - R c]``.

Grid axes: ``xs`` and ``ys`` are centroid positions; ``zs`` are heights of the object's *lowest
point* (so every orientation can rest on the same support levels); the centroid height of
candidate ``(i, j, k, o)`` is ``zs[k] - low[o]``. Score and validity arrays have shape
``(X, Y, Z, O)``. The lowest point and the extents are those of the object's *solid*
(:func:`solid_points`), not only of its observed surface.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from dream2real.errors import UserError
from dream2real.imagination.config import ImagineConfig
from dream2real.perception.model import ObjectModel, SceneModel, field_surface, solid_points, support_height

# defined with the scene model (perception), used here and imported from here by older callers
__all__ = ["field_surface", "solid_points", "support_height"]


def yaw_rotations(n: int) -> np.ndarray:
    """(n, 3, 3) rotations about the world z axis by multiples of 360/n degrees (identity first)."""
    a = 2 * np.pi * np.arange(n) / n
    c, s = np.cos(a), np.sin(a)
    R = np.zeros((n, 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1.0
    R[0] = np.eye(3)
    return R


def axis_rotations(kind: str) -> np.ndarray:
    """(O, 3, 3) rotations: identity only, yaws about world z (``yaw4``, ``yaw8``), or the 24 proper
    axis-aligned rotations (``axis24``, identity first)."""
    if kind == "none":
        return np.eye(3)[None]
    if kind.startswith("yaw"):
        return yaw_rotations(int(kind[3:]))
    mats = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1, -1), repeat=3):
            m = np.zeros((3, 3))
            m[np.arange(3), perm] = signs
            if np.linalg.det(m) > 0:
                mats.append(m)
    mats.sort(key=lambda m: (not np.allclose(m, np.eye(3)), tuple(-m.reshape(-1))))
    return np.array(mats)


@dataclass
class Workspace:
    lo: np.ndarray  # (3,) x, y min and lowest-point height min
    hi: np.ndarray  # (3,)
    source: str

    def to_dict(self) -> dict:
        return {"min": self.lo.round(5).tolist(), "max": self.hi.round(5).tolist(), "source": self.source}


def goal_reach(task) -> float:
    """How far beyond the objects the task's goal may lie (metres): a metric offset's distance, 35 cm for "far
    from"; 0 for goals next to an object."""
    reach = 0.0
    for c in getattr(task, "constraints", None) or []:
        if c.type in ("offset", "displaced"):
            reach = max(reach, float(c.params.get("distance", 0.0)))
        elif c.type == "away_from":
            reach = max(reach, 0.35)
    return reach


def default_workspace(model: SceneModel, movable: ObjectModel, cfg: ImagineConfig, task=None) -> Workspace:
    """Explicit config > ``model.config['workspace']`` > support bounds trimmed around the objects (with room for
    the task's goal: :func:`goal_reach`)."""
    ws = cfg.workspace
    source = "config"
    if ws is None:
        ws = model.config.get("workspace") if isinstance(model.config, dict) else None
        source = "scene model"
    z0 = support_height(model) + cfg.validity.height_clearance
    others = [o for o in model.objects if o.id != movable.id and len(o.points)]
    top = max([float(o.points[:, 2].max()) for o in others], default=z0) + cfg.validity.height_clearance
    if ws is not None:
        ws = [float(v) for v in ws]
        zlo, zhi = (ws[4], ws[5]) if len(ws) == 6 else (z0, top)
        if ws[2] <= ws[0] or ws[3] <= ws[1] or zhi < zlo:
            raise UserError(f"workspace {ws} is empty; give [xmin, ymin, xmax, ymax] with min < max")
        return Workspace(np.array([ws[0], ws[1], zlo]), np.array([ws[2], ws[3], zhi]), source)
    # Default: the support surfaces' x-y bounds, trimmed to the objects' bounding box plus a margin of
    # the movable's size (a scan sees far more table than the objects use, which would waste the grid).
    pts = [o.points for o in [*model.objects] if len(o.points)]
    if len(model.support.points):
        slo, shi = model.support.points[:, :2].min(0), model.support.points[:, :2].max(0)
    else:
        slo, shi = np.full(2, -np.inf), np.full(2, np.inf)
    if pts:
        allp = np.concatenate(pts)[:, :2]
        # room for goals beside the outermost object, or as far off as the task asks
        margin = max(0.1, float(movable.size[:2].max())) + goal_reach(task)
        olo, ohi = allp.min(0) - margin, allp.max(0) + margin
        lo, hi = np.maximum(slo, olo), np.minimum(shi, ohi)
    else:
        lo, hi = slo, shi
    if not np.all(np.isfinite(lo)) or np.any(hi <= lo):
        raise UserError("cannot derive a workspace: the scene model has no support points or objects; "
                        "pass a workspace [xmin, ymin, xmax, ymax]")
    return Workspace(np.array([lo[0], lo[1], z0]), np.array([hi[0], hi[1], top]), "support bounds")


@dataclass
class CandidateGrid:
    xs: np.ndarray  # (X,) centroid x
    ys: np.ndarray  # (Y,) centroid y
    zs: np.ndarray  # (Z,) height of the lowest point
    rotations: np.ndarray  # (O, 3, 3)
    low: np.ndarray  # (O,) lowest z of the rotated object-frame solid (see ``solid_points``)
    ext_lo: np.ndarray  # (O, 3) rotated object-frame bbox min of the solid
    ext_hi: np.ndarray  # (O, 3) rotated object-frame bbox max of the solid
    centroid: np.ndarray  # (3,) original centroid = object-frame origin
    workspace: Workspace
    axes: np.ndarray | None = None  # (3, 3) the object's principal axes (columns, longest first), scanned pose
    goal_oriented: bool = False  # the rotations are those that achieve the task's orientation goal

    @property
    def shape(self) -> tuple[int, int, int, int]:
        return (len(self.xs), len(self.ys), len(self.zs), len(self.rotations))

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    def unravel(self, flat: np.ndarray) -> tuple[np.ndarray, ...]:
        return np.unravel_index(np.asarray(flat, np.int64), self.shape)

    def translations(self, flat: np.ndarray) -> np.ndarray:
        """(N, 3) goal centroid positions of flat candidate indices."""
        i, j, k, o = self.unravel(flat)
        return np.stack([self.xs[i], self.ys[j], self.zs[k] - self.low[o]], axis=1)

    def rotation_of(self, flat: np.ndarray) -> np.ndarray:
        return self.rotations[self.unravel(flat)[3]]

    def poses(self, flat: np.ndarray) -> np.ndarray:
        """(N, 4, 4) poses of the object frame (see the module doc)."""
        flat = np.atleast_1d(flat)
        T = np.tile(np.eye(4), (len(flat), 1, 1))
        T[:, :3, :3] = self.rotation_of(flat)
        T[:, :3, 3] = self.translations(flat)
        return T

    def motions(self, flat: np.ndarray) -> np.ndarray:
        """(N, 4, 4) world-frame transforms mapping scanned points to their goal positions."""
        T = self.poses(flat)
        T[:, :3, 3] -= T[:, :3, :3] @ self.centroid
        return T


def principal_axes(q: np.ndarray) -> np.ndarray:
    """Proper rotation A (columns = the point cloud's principal axes, longest extent first).

    ``q`` are points relative to their centroid. Each axis's sign is chosen so the points' third
    moment along it is positive (deterministic); the last axis is flipped if needed so det A = +1.
    """
    q = np.asarray(q, np.float64)
    if len(q) < 3:
        return np.eye(3)
    _, vecs = np.linalg.eigh(np.cov(q.T) + 1e-12 * np.eye(3))
    proj = q @ vecs
    ext = proj.max(0) - proj.min(0)
    order = np.argsort(-ext, kind="stable")
    A = vecs[:, order]
    sk = ((q @ A) ** 3).sum(0)
    A = A * np.where(sk < 0, -1.0, 1.0)
    if np.linalg.det(A) < 0:
        A[:, 2] *= -1
    return A


def with_symmetry_axis(A: np.ndarray, axis: np.ndarray | None) -> np.ndarray:
    """Proper rotation A with its column nearest ``axis`` replaced by it (sign kept) and the others made
    orthogonal to it in order; A itself when ``axis`` is None.

    A round object's symmetry axis (circle fits of its wall, ``orientation.round_axis``) is one of its principal
    axes, but the principal axes of a scan's surface points lean off it: the scan sees a can's top and one side
    more than the rest. On the dev scans' 144 elongated objects the surface's longest axis is 3.7 degrees off the
    true one at the median (a standing can's up to 20), 0.8 with round objects' circle-fit axes in its place. A
    lying bottle stood up along the leaning axis stands tilted and lands beside its goal."""
    if axis is None:
        return A
    A = np.array(A, np.float64)
    k = int(np.argmax(np.abs(A.T @ axis)))
    cols: list[np.ndarray | None] = [None] * 3
    cols[k] = axis / np.linalg.norm(axis) * (1.0 if float(A[:, k] @ axis) >= 0 else -1.0)
    done = [cols[k]]
    for j in range(3):
        if j == k:
            continue
        v = A[:, j] - sum(float(A[:, j] @ u) * u for u in done)
        cols[j] = v / np.linalg.norm(v)
        done.append(cols[j])
    B = np.stack(cols, 1)
    if np.linalg.det(B) < 0:
        B[:, 2 if k != 2 else 1] *= -1
    return B


def _with_aligned_yaws(yaws: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The yaws relative to the scanned orientation, then the same yaws relative to the one that lines the
    object's longest horizontal axis up with world x (duplicates within 2 degrees dropped; none for an
    object about as wide as long).

    Yaws relative to the scan alone leave an object scanned at 20 degrees no pose square to anything: a
    box of cookies then fits an axis-aligned metal box in none of them.
    """
    xy = np.asarray(q, np.float64)[:, :2]
    if len(xy) < 3:
        return yaws
    w, v = np.linalg.eigh(np.cov(xy.T) + 1e-12 * np.eye(2))
    if w.max() < 1.5 * w.min():  # round in plan (fruit, a can, a ball): no axis to square, only ties to add
        return yaws
    major = v[:, int(np.argmax(w))]
    Rz = Rotation.from_euler("z", -float(np.arctan2(major[1], major[0]))).as_matrix()
    out = list(yaws)
    for R in np.einsum("oij,jk->oik", yaws, Rz):
        if all(np.arccos(np.clip((np.trace(R.T @ P) - 1) / 2, -1, 1)) > np.deg2rad(2) for P in out):
            out.append(R)
    return np.array(out)


def _axis(lo: float, hi: float, n: int) -> np.ndarray:
    return np.array([0.5 * (lo + hi)]) if n == 1 else np.linspace(lo, hi, n)


def task_rotations(model: SceneModel, movable: ObjectModel, task) -> np.ndarray | None:
    """The rotations that achieve the task's orientation goal (``orientations: auto``), or None without one."""
    from dream2real.frame import ViewFrame
    from dream2real.imagination.orientation import goal_rotations

    goal = getattr(task, "orientation", None) if task is not None else None
    if goal is None:
        return None
    try:
        # the solid (the carved underside too): a scan sees a lying can's top half only
        return goal_rotations(goal.type, dict(goal.params), solid_points(movable), ViewFrame.from_poses(model.poses),
                              movable.points, movable.normals)
    except ValueError:
        part = goal.params.get("part", "part")
        raise UserError(f"perception found no {part} on the {movable.name} to turn toward "
                        f"{goal.params.get('direction')}; ask for another orientation") from None


def build_grid(model: SceneModel, movable: ObjectModel, cfg: ImagineConfig, task=None) -> CandidateGrid:
    if not len(movable.points):
        raise UserError(f"movable object {movable.name!r} has no points in the scene model; rebuild it")
    ws = default_workspace(model, movable, cfg, task)
    c = movable.centroid.astype(np.float64)
    q = movable.points.astype(np.float64) - c
    goal_rots = task_rotations(model, movable, task) if cfg.orientations == "auto" else None
    rots = axis_rotations("yaw8" if cfg.orientations == "auto" else cfg.orientations)
    axes = principal_axes(q)
    if goal_rots is not None:
        rots = goal_rots
    elif cfg.orientations == "axis24":
        # 6-DoF: align the object's own principal axes with the world's in each of the 24 ways; a round object's
        # by its symmetry axis
        from dream2real.imagination.orientation import object_axes

        oa = object_axes(solid_points(movable), movable.points, movable.normals)
        axes = with_symmetry_axis(axes, oa.up if oa.round else None)
        rots = np.einsum("oij,kj->oik", rots, axes)
    elif cfg.orientations.startswith("yaw") or cfg.orientations == "auto":
        rots = _with_aligned_yaws(rots, q)
    rq = np.einsum("oij,nj->oni", rots, solid_points(movable).astype(np.float64) - c)
    ext_lo, ext_hi = rq.min(1), rq.max(1)
    foot = ext_hi[:, :2] - ext_lo[:, :2]
    room = ws.hi[:2] - ws.lo[:2]
    if not np.any(np.all(foot <= room + 1e-9, axis=1)):
        raise UserError(f"movable object {movable.name!r} ({foot.min(0)[0]:.3f} x {foot.min(0)[1]:.3f} m) is too "
                        f"large for the workspace ({room[0]:.3f} x {room[1]:.3f} m) in every orientation; "
                        "enlarge the workspace")
    nx, ny, nz = cfg.grid
    if nz > 1 and cfg.validity.max_height_step > 0:
        # heights further apart than the support gap leave some floors (a box's, a bowl's) out of reach: no height
        # puts the object's bottom within the gap above them, so nothing can rest there
        nz = max(nz, int(np.ceil((ws.hi[2] - ws.lo[2]) / cfg.validity.max_height_step - 1e-9)) + 1)
    return CandidateGrid(_axis(ws.lo[0], ws.hi[0], nx), _axis(ws.lo[1], ws.hi[1], ny),
                         np.array([ws.lo[2]]) if nz == 1 else np.linspace(ws.lo[2], ws.hi[2], nz),
                         rots, ext_lo[:, 2].copy(), ext_lo, ext_hi, c, ws, axes, goal_rots is not None)


def quaternion_xyzw(R: np.ndarray) -> np.ndarray:
    return Rotation.from_matrix(R).as_quat()
