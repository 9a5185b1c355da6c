"""Fixtures for execution tests: small simulated worlds and observed surfaces sampled from them."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from dream2real.sim.world import SimWorld


def observed_surface(world: SimWorld, name: str, n: int = 3000, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Surface points and outward normals of a body, as a scan from above would see them."""
    import trimesh

    obj = world.objects[name]
    pos, quat = world.object_pose(name)
    pts, faces = trimesh.sample.sample_surface_even(obj.asset.mesh, n, seed=seed)
    nrm = obj.asset.mesh.face_normals[faces]
    R = Rotation.from_quat(quat).as_matrix()
    pts, nrm = pts @ R.T + pos, nrm @ R.T
    keep = nrm[:, 2] > -0.3  # the underside is not seen by cameras above the table
    return pts[keep].astype(np.float32), nrm[keep].astype(np.float32)


def translation(d) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = d
    return T


BOX = {"name": "box", "description": "a small box", "shape": {"type": "box", "extents": [0.05, 0.05, 0.04]},
       "position": [0.0, -0.2]}
BOWL = {"name": "bowl", "description": "a blue and white bowl",
        "shape": {"type": "bowl", "radius": 0.08, "height": 0.055}, "position": [0.12, 0.12], "fixed": True}
WALL = {"name": "wall", "description": "a wall", "shape": {"type": "box", "extents": [0.4, 0.03, 0.25]},
        "position": [-0.05, 0.0], "fixed": True}


def small_scene(*extra: dict, box: dict | None = None):
    """A box and a bowl on the table (plus ``extra`` objects): cheap to simulate."""
    from dream2real.sim.scene import parse_scene

    return parse_scene({"name": "exec-test", "objects": [box or BOX, BOWL, *extra]})
