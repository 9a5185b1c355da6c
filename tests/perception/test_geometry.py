"""Support-plane fitting and small geometric helpers."""

from __future__ import annotations

import numpy as np

from dream2real.perception.geometry import find_support, make_view, points_in_hull, ransac_plane
from tests.perception.conftest import synthetic_frame


def test_ransac_finds_dominant_plane_despite_outliers():
    rng = np.random.default_rng(0)
    xy = rng.uniform(-0.5, 0.5, (3000, 2))
    plane_pts = np.c_[xy, 0.3 * xy[:, 0] + 0.1 + rng.normal(0, 0.001, 3000)]
    outliers = rng.uniform(-0.5, 0.5, (800, 3))
    plane, inl = ransac_plane(np.r_[plane_pts, outliers], 0.004, rng)
    n = np.array([-0.3, 0.0, 1.0]) / np.linalg.norm([-0.3, 0.0, 1.0])
    assert abs(abs(plane[:3] @ n) - 1) < 1e-3
    assert inl[:3000].mean() > 0.95


def test_support_found_in_any_orientation_with_normal_toward_camera():
    # camera at the origin (OpenCV axes, y down), table tilted: nothing assumes z = 0 or z up
    rgb, depth, intr = synthetic_frame(boxes=[(60, 50, 90, 80, 0.05)], tilt_deg=35.0)
    view = make_view(0, rgb, depth, np.eye(4), intr)
    sup = find_support(view, 0.004)
    assert sup.plane[:3] @ np.zeros(3) + sup.plane[3] > 0  # the camera is on the positive side
    expected = np.array([0.0, np.sin(np.deg2rad(35)), -np.cos(np.deg2rad(35))])
    assert sup.plane[:3] @ expected > 0.999
    assert abs(sup.plane[3] - 0.6 * np.cos(np.deg2rad(35))) < 0.005  # distance of the camera to the table


def test_points_in_hull_matches_polygon():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    p = np.array([[0.5, 0.5], [1.5, 0.5], [-0.01, 0.5]])
    assert points_in_hull(p, square).tolist() == [True, False, False]
    assert points_in_hull(p, square, margin=0.02).tolist() == [True, False, True]
    big = np.random.default_rng(0).uniform(-1, 2, (30000, 2))  # the vectorised (shapely) path agrees
    inside = (big >= 0).all(1) & (big <= 1).all(1)
    assert (points_in_hull(big, square) == inside).mean() > 0.999
