"""Goals that are the same for a solid of revolution: the object turned about its own axis.

A bottle or a can stood upright by imagination at one yaw is as well placed at any other, but the hand that
holds it turns with it: a grasp from above on the lying bottle arrives from the side at one yaw and from
behind the shelf at another. Turning each goal about the object's perceived axis of revolution gives the
executor those equivalent goals to reach (nothing changes for an object that is not round about an axis).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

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
