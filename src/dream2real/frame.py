"""The robot's view directions: which way is *left*, *right*, *in front* and *behind* in a scene.

Directions in instructions are the viewer's: the first scan camera stands where the robot looks from.
*Right* is its image's right (its x axis, made horizontal); *front* points toward it (for a camera
looking nearly straight down, toward the bottom of its image, where the robot stands). The language
stage (superlatives such as "leftmost") and the imagination stage (relations such as "left of") both
read these, so a word means the same direction everywhere.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

OVERHEAD_DEG = 30.0  # a camera axis within this of straight down counts as overhead


def _horizontal(v: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    h = np.asarray(v[:2], float)
    n = float(np.linalg.norm(h))
    return h / n if n > 1e-6 else np.asarray(fallback, float)


@dataclass(frozen=True)
class ViewFrame:
    right: tuple[float, float] = (0.0, -1.0)  # world x-y unit vectors; the default: a robot at -x looking at +x
    front: tuple[float, float] = (-1.0, 0.0)
    eye: tuple[float, float, float] | None = None  # the camera's position (front is toward it unless overhead)
    overhead: bool = False

    @classmethod
    def from_pose(cls, pose: np.ndarray) -> ViewFrame:
        """From a camera-to-world pose (OpenCV axes: x right, y down, z forward)."""
        P = np.asarray(pose, float)
        right = _horizontal(P[:3, 0], np.array([0.0, -1.0]))
        down = _horizontal(P[:3, 1], np.array([-1.0, 0.0]))
        overhead = abs(float(P[2, 2])) > np.cos(np.deg2rad(OVERHEAD_DEG))
        if not overhead:  # toward the camera, seen from the scene's middle ahead of it
            down = _horizontal(-P[:3, 2], down)
        return cls(tuple(right), tuple(down), tuple(P[:3, 3]), bool(overhead))  # type: ignore[arg-type]

    @classmethod
    def from_poses(cls, poses: np.ndarray | list) -> ViewFrame:
        poses = np.asarray(poses, float).reshape(-1, 4, 4)
        return cls.from_pose(poses[0]) if len(poses) else cls()

    def direction(self, word: str) -> np.ndarray:
        """Unit x-y vector of left | right | front | behind."""
        r, f = np.asarray(self.right), np.asarray(self.front)
        table = {"right": r, "left": -r, "front": f, "behind": -f}
        if word not in table:
            raise KeyError(word)
        return table[word]

    def front_of(self, xy: np.ndarray) -> np.ndarray:
        """*In front of* a point: toward the camera (for an overhead camera, the image's bottom)."""
        if self.overhead or self.eye is None:
            return np.asarray(self.front)
        return _horizontal(np.asarray(self.eye[:2]) - np.asarray(xy[:2], float), np.asarray(self.front))
