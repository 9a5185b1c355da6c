"""Pinhole camera model in the OpenCV convention (x right, y down, z forward).

Pixel (u, v) = (column, row) has its centre at integer coordinates; depth is the
z coordinate in the camera frame (not the ray length). Camera poses are
camera-to-world 4x4 matrices.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

# OpenCV camera axes -> OpenGL camera axes (x right, y up, z backward).
CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])


@dataclass(frozen=True)
class Intrinsics:
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @classmethod
    def from_fov(cls, width: int, height: int, vfov_deg: float) -> Intrinsics:
        fy = 0.5 * height / np.tan(np.deg2rad(vfov_deg) / 2)
        return cls(width, height, float(fy), float(fy), (width - 1) / 2.0, (height - 1) / 2.0)

    def scaled(self, width: int, height: int) -> Intrinsics:
        sx, sy = width / self.width, height / self.height
        return Intrinsics(width, height, self.fx * sx, self.fy * sy,
                          (self.cx + 0.5) * sx - 0.5, (self.cy + 0.5) * sy - 0.5)

    def to_dict(self) -> dict:
        return asdict(self)

    def gl_projection(self, near: float, far: float) -> np.ndarray:
        """OpenGL projection matrix that reproduces this pinhole model exactly.

        Rows count from the bottom in OpenGL, hence the sign of the y terms. PyBullet's
        TinyRenderer samples pixel ``i`` at window coordinate ``i`` (not ``i + 0.5``) and
        flips rows as ``h - 1 - y``; the principal-point terms are set for that, so a
        rendered point lands where :func:`project` puts it (measured: a sub-pixel sweep of
        a box's silhouette centre agrees to 0.01 px; ``tests/sim`` checks it).
        """
        w, h = self.width, self.height
        return np.array([
            [2 * self.fx / w, 0.0, 1.0 - 2 * self.cx / w, 0.0],
            [0.0, 2 * self.fy / h, 2 * (self.cy + 1.0) / h - 1.0, 0.0],
            [0.0, 0.0, -(far + near) / (far - near), -2 * far * near / (far - near)],
            [0.0, 0.0, -1.0, 0.0],
        ])


def backproject(depth: np.ndarray, intr: Intrinsics, cam_to_world: np.ndarray | None = None,
                stride: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Back-project a depth image (metres, 0 = no reading) to 3D points.

    Returns ``(points, pixel_index)`` where points are (N, 3) in the world frame
    (camera frame if no pose is given) and pixel_index are the flat indices of
    the valid pixels used.
    """
    h, w = depth.shape
    vs, us = np.mgrid[0:h:stride, 0:w:stride]
    d = depth[vs, us]
    valid = np.isfinite(d) & (d > 0)
    u, v, z = us[valid].astype(np.float64), vs[valid].astype(np.float64), d[valid].astype(np.float64)
    pts = np.stack([(u - intr.cx) * z / intr.fx, (v - intr.cy) * z / intr.fy, z], axis=1)
    if cam_to_world is not None:
        pts = pts @ cam_to_world[:3, :3].T + cam_to_world[:3, 3]
    return pts, (vs[valid] * w + us[valid])


def project(points: np.ndarray, intr: Intrinsics, cam_to_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project world points to pixels. Returns (uv (N, 2) float, depth (N,))."""
    world_to_cam = np.linalg.inv(cam_to_world)
    pc = points @ world_to_cam[:3, :3].T + world_to_cam[:3, 3]
    z = pc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.stack([intr.fx * pc[:, 0] / z + intr.cx, intr.fy * pc[:, 1] / z + intr.cy], axis=1)
    return uv, z


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray | None = None) -> np.ndarray:
    """Camera-to-world pose (OpenCV axes) of a camera at ``eye`` looking at ``target`` (world up: +z)."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    up = np.array([0.0, 0.0, 1.0]) if up is None else np.asarray(up, float)
    z = target - eye
    z /= np.linalg.norm(z)
    if abs(np.dot(z, up)) > 0.999:  # looking straight down/up: pick a stable 'up'
        up = np.array([1.0, 0.0, 0.0])
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T
