"""The point models imagination renders: the mesh lattice, and picking a model by name."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from dream2real.errors import UserError
from dream2real.perception.model import ObjectModel
from dream2real.visual.points import MESH_SPACING, mesh_points


def box_object(extent: float = 0.06) -> ObjectModel:
    m = trimesh.creation.box([extent] * 3).subdivide()
    rng = np.random.default_rng(0)
    vcol = rng.uniform(0, 1, (len(m.vertices), 3)).astype(np.float32)
    pts = m.vertices.astype(np.float32)
    return ObjectModel(1, "box", "box", pts, vcol, np.zeros_like(pts), m.vertices.astype(np.float32),
                       m.faces.astype(np.int32), vcol)


def test_mesh_points_cover_the_surface_once():
    obj = box_object()
    pts, cols = mesh_points(obj)
    assert pts.dtype == np.float32 and pts.shape == cols.shape
    assert np.allclose(np.abs(pts).max(1), 0.03, atol=1e-6)  # every point on a face of the box
    assert len(np.unique(np.round(pts / 1e-5).astype(np.int64), axis=0)) == len(pts)  # shared edges kept once
    # no gaps: any point of the surface has a lattice point within the spacing
    probe, _ = trimesh.sample.sample_surface(trimesh.Trimesh(obj.mesh_vertices, obj.mesh_triangles), 5000, seed=1)
    assert cKDTree(pts).query(probe)[0].max() < MESH_SPACING
    assert cols.min() >= obj.mesh_colors.min() - 1e-6 and cols.max() <= obj.mesh_colors.max() + 1e-6


def test_mesh_points_respect_the_cap_and_fall_back_to_points():
    obj = box_object()
    full = len(mesh_points(obj)[0])
    assert len(mesh_points(obj, max_points=full // 4)[0]) < full // 2
    no_mesh = ObjectModel(2, "p", "p", obj.points, obj.colors, obj.normals, np.zeros((0, 3), np.float32),
                          np.zeros((0, 3), np.int32), np.zeros((0, 3), np.float32))
    assert np.array_equal(mesh_points(no_mesh)[0], obj.points)


def test_unknown_point_model():
    from dream2real.visual.points import scene_points

    with pytest.raises(UserError, match="visual model must be one of"):
        scene_points(None, [1], "voxels")
