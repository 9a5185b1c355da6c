"""EVALUATION CODE: proof that a goal is achievable: a collision-free pose that satisfies it, settled.

A witness is searched for among proposals (x-y, the surface's height, an orientation): the object is
rested on the surface, checked against every other object's footprint at overlapping heights (and,
for furniture, against its levels and the boards above them), tested with the predicate, then placed
in PyBullet and let settle; it counts only if the predicate still holds on the settled pose and
nothing else was knocked over.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation
from shapely.geometry import box

from dream2real.benchmark.frame import DIRECTIONS
from dream2real.benchmark.open.naming import Thing
from dream2real.benchmark.open.scenes import TABLE_AREA

MAX_SETTLES = 2  # physics is the slow part: a goal whose first few witnesses do not settle is dropped
Proposals = Callable[[np.random.Generator], list[tuple[np.ndarray, float, np.ndarray]]]


def quat_for(rotation: str, thing: Thing, yaw: float, direction: str | None = None) -> np.ndarray | None:
    if rotation == "keep":
        return np.asarray(thing.gt["quaternion"], float)
    Rz = Rotation.from_euler("z", yaw)
    if rotation == "upright":
        return Rz.as_quat()
    if rotation == "upside_down":
        return (Rz * Rotation.from_euler("x", np.pi)).as_quat()
    if rotation == "on_side":
        return (Rz * Rotation.from_euler("x", np.pi / 2)).as_quat()
    if rotation == "flat":
        axis = int(np.argmin(thing.gt["size"]))
        tilt = [Rotation.from_euler("y", np.pi / 2), Rotation.from_euler("x", np.pi / 2), Rotation.identity()][axis]
        return (Rz * tilt).as_quat()
    if rotation == "handle" and direction in DIRECTIONS:
        d = DIRECTIONS[direction]
        return Rotation.from_euler("z", np.arctan2(d[1], d[0])).as_quat()
    if rotation == "opening" and direction in DIRECTIONS:
        d = DIRECTIONS[direction]
        # lie the object down with local +z toward d: tip +z onto +x, then turn +x to d
        return (Rotation.from_euler("z", np.arctan2(d[1], d[0])) * Rotation.from_euler("y", np.pi / 2)).as_quat()
    if rotation == "opening" and direction == "up":
        return Rz.as_quat()
    return None


class Witness:
    """Searches for a collision-free pose of one object that satisfies a predicate, then settles it."""

    def __init__(self, gt: dict[str, Any], settler: Any, rng: np.random.Generator) -> None:
        from dream2real.benchmark.success import local_vertices

        self.gt, self.settler, self.rng = gt, settler, rng
        self._local = local_vertices
        self.furniture = [o for o in gt["objects"] if "furniture" in o.get("tags", [])]
        self._prints: dict[str, tuple[Any, float, float]] = {}  # the scene's objects do not move: hull once

    def _print(self, o: dict[str, Any]) -> tuple[Any, float, float]:
        from dream2real.benchmark.success import footprint, obj_vertices

        if o["name"] not in self._prints:
            v = obj_vertices(o)
            self._prints[o["name"]] = (footprint(v), float(v[:, 2].min()), float(v[:, 2].max()))
        return self._prints[o["name"]]

    def _verts(self, o: dict[str, Any], pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
        return self._local(o["shape"]) @ Rotation.from_quat(quat).as_matrix().T + pos

    def rest(self, o: dict[str, Any], xy: np.ndarray, surface: float, quat: np.ndarray) -> np.ndarray:
        low = float((self._local(o["shape"]) @ Rotation.from_quat(quat).as_matrix().T)[:, 2].min())
        return np.array([xy[0], xy[1], surface - low + 0.001])

    def free(self, o: dict[str, Any], pos: np.ndarray, quat: np.ndarray, ignore: set[str]) -> bool:
        from dream2real.benchmark.success import footprint, support_levels

        v = self._verts(o, pos, quat)
        fp, lo, hi = footprint(v), v[:, 2].min(), v[:, 2].max()
        x0, y0, x1, y1 = TABLE_AREA
        if not box(x0 - 0.04, y0 - 0.04, x1 + 0.04, y1 + 0.04).contains(fp):
            return False
        for other in self.gt["objects"]:
            if other["name"] == o["name"] or other["name"] in ignore:
                continue
            ofp, olo, ohi = self._print(other)
            if other in self.furniture:
                if not fp.intersects(ofp):
                    continue
                levels = support_levels(other)
                tops = [z for z, _ in levels]
                ok = False
                for z, poly in levels:
                    ceiling = min([t - 0.02 for t in tops if t > z + 1e-6] + [other["aabb_max"][2] - 0.02])
                    if abs(lo - z) < 0.01 and poly.contains(fp) and hi < ceiling - 0.005:
                        ok = True
                if not ok:
                    return False
                continue
            if min(hi, ohi) - max(lo, olo) > 0.003 and fp.intersects(ofp):
                return False
        return True

    def find(self, movable: str, success: dict[str, Any], proposals: Proposals,
             ignore: set[str] = frozenset()) -> dict[str, Any] | None:
        """The first proposal (x-y, surface z, quaternion) that is free, satisfies ``success`` and stays so settled."""
        from dream2real.benchmark.success import evaluate, gt_object

        o = gt_object(self.gt, movable)
        settles = 0
        for xy, surface, quat in proposals(self.rng):
            if settles >= MAX_SETTLES:
                return None
            pos = self.rest(o, xy, surface, quat)
            if not self.free(o, pos, quat, set(ignore)):
                continue
            if not evaluate(success, self.gt, movable, pos, quat).success:
                continue
            settles += 1
            s = self.settler.settle(movable, pos, quat)
            if s.settle_distance > 0.03 or s.others_moved > 0.02:
                continue
            if evaluate(success, self.gt, movable, s.position, s.quaternion).success:
                return {"position": np.round(pos, 5).tolist(), "quaternion": np.round(quat, 6).tolist()}
        return None
