"""Goals that are the same for a solid of revolution: the object turned about its own axis.

A bottle or a can stood upright by imagination at one yaw is as well placed at any other, but the hand that
holds it turns with it: a grasp from above on the lying bottle arrives from the side at one yaw and from
behind the shelf at another. Turning each goal about the object's perceived axis of revolution gives the
executor those equivalent goals to reach (nothing changes for an object that is not round about an axis).

The same symmetry says which way up an object rests that the executor may call the goal's: a ball any way, a
can rolled about its axis as it lay (``way_up_error``, asked of every goal by the verdict).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from dream2real.execution.result import up_angle

if TYPE_CHECKING:
    from dream2real.perception.model import ObjectModel


def revolution_axis(obj: ObjectModel) -> tuple[np.ndarray, np.ndarray] | None:
    """(a point on the axis, the unit axis) about which the perceived object is round, in the scan's world;
    None when it is not round about an axis (a box, a ball is handled as having none: any grasp reaches)."""
    from dream2real.imagination.orientation import circle_centre, object_axes
    from dream2real.perception.model import solid_points

    P = solid_points(obj).astype(np.float64)
    if len(P) < 30:
        return None
    ax = object_axes(P, obj.points, obj.normals)
    if not ax.round:
        return None
    c = P.mean(0)
    q = P - c
    # the axis runs through the centre of its cross-section's circle (the centroid of what a scan saw of a lying
    # can sits above it)
    return c + circle_centre(q, ax.up), ax.up


def turned_goals(goals: list[np.ndarray], point: np.ndarray, axis: np.ndarray, steps: int = 12) -> list[np.ndarray]:
    """Each goal followed by its copies with the object first turned about its axis (at the scanned pose) by
    ``360 / steps`` degree steps: the goal motion G becomes G @ S(angle)."""
    out: list[np.ndarray] = []
    turns = []
    for k in range(1, steps):
        S = np.eye(4)
        S[:3, :3] = Rotation.from_rotvec(axis * (2 * np.pi * k / steps)).as_matrix()
        S[:3, 3] = point - S[:3, :3] @ point
        turns.append(S)
    for G in goals:
        out.append(G)
        out.extend(G @ S for S in turns)
    return out


@dataclass(frozen=True)
class Symmetry:
    """Which turns leave the perceived object looking the same: about its axis of revolution (a can, a bottle), or
    every turn (a ball); neither for a box."""

    axis: tuple[np.ndarray, np.ndarray] | None = None  # (a point on it, the unit axis) in the scan's world
    ball: bool = False


def ball_like(points: np.ndarray) -> bool:
    """The solid's points lie on a sphere around its middle: the least-squares sphere's residual under 10 % of its
    radius (a cube's surface leaves 13 %, a can's solid 15-25 %; the paper's pool balls 1 % and an apple 9 %) and
    its centre in the middle half of the points' span along every axis (a bowl, half a sphere, fits one as well,
    with the centre at its rim)."""
    P = np.asarray(points, np.float64)
    if len(P) < 30:
        return False
    A = np.c_[2.0 * P, np.ones(len(P))]
    sol, *_ = np.linalg.lstsq(A, (P ** 2).sum(1), rcond=None)
    c = sol[:3]
    r = float(np.sqrt(max(sol[3] + c @ c, 1e-12)))
    rms = float(np.sqrt(np.mean((np.linalg.norm(P - c, axis=1) - r) ** 2)))
    lo, hi = P.min(0), P.max(0)
    where = (c - lo) / np.maximum(hi - lo, 1e-9)
    return rms < 0.1 * r and bool(np.all((where > 0.25) & (where < 0.75)))


def object_symmetry(obj: ObjectModel) -> Symmetry:
    """The perceived object's symmetry (its axis of revolution, else whether it is a ball)."""
    from dream2real.perception.model import solid_points

    return Symmetry(revolution_axis(obj), ball_like(solid_points(obj)))  # a ball is round about every axis


def way_up_error(T_ach: np.ndarray, T_goal: np.ndarray, T_start: np.ndarray, sym: Symmetry) -> float:
    """Degrees between how the object stands at rest (4x4 ``T_ach``) and at the goal, up to its symmetry: 0 for a
    ball, the angle between the axis's directions for a round object (a can rolled about its axis stands as it
    did), between the directions that point up otherwise. ``T_start``: its pose when perceived (the axis is
    given there)."""
    if sym.ball:
        return 0.0
    if sym.axis is None:
        return up_angle(T_ach, T_goal)
    a = T_start[:3, :3].T @ np.asarray(sym.axis[1], float)  # in the object's own frame
    u, v = T_ach[:3, :3] @ a, T_goal[:3, :3] @ a
    cos = float(u @ v / max(float(np.linalg.norm(u) * np.linalg.norm(v)), 1e-12))
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
