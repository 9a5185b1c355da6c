"""The faster forms of perception's building blocks give what the direct forms give (speed issue, part 1)."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from dream2real.perception.associate import voxel_down
from dream2real.perception.fusion import Fused, erode, triangle_clusters, tsdf_fuse
from dream2real.perception.geometry import View, make_view
from dream2real.scan.camera import Intrinsics
from tests.perception.conftest import synthetic_frame


def test_voxel_down_keeps_the_points_np_unique_by_rows_keeps():
    rng = np.random.default_rng(3)
    pts = (rng.random((5000, 3)) * [0.6, 0.4, 0.2] - [0.3, 0.1, 0.05]).astype(np.float32)
    cols = rng.random((5000, 3)).astype(np.float32)
    _, idx = np.unique(np.floor(pts / 0.01).astype(np.int64), axis=0, return_index=True)
    p, c = voxel_down(pts, 0.01, cols)
    assert np.array_equal(p, pts[idx]) and np.array_equal(c, cols[idx])


def test_erosion_in_the_mask_box_equals_erosion_of_the_image():
    rng = np.random.default_rng(4)
    for _ in range(20):
        m = np.zeros((60, 80), bool)
        y, x = rng.integers(-5, 60), rng.integers(-5, 80)
        m[max(0, y):y + rng.integers(2, 30), max(0, x):x + rng.integers(2, 30)] = True
        m &= rng.random(m.shape) > 0.05
        for px in (1, 2, 3):
            assert np.array_equal(erode(m, px), ndimage.binary_erosion(m, iterations=px))


def test_triangle_clusters_join_triangles_sharing_an_edge_only():
    # two triangles sharing an edge, one touching them at a vertex only, one apart
    tri = np.array([[0, 1, 2], [1, 2, 3], [3, 4, 5], [6, 7, 8]])
    cl, counts = triangle_clusters(tri, 9)
    assert cl[0] == cl[1] and len({cl[0], cl[2], cl[3]}) == 3
    assert sorted(counts.tolist()) == [1, 1, 2]


def _full_image_fuse(views: list[View], masks: list[np.ndarray], intr: Intrinsics, voxel: float) -> Fused:
    """tsdf_fuse with boxes as large as the image: what it computed before it cropped."""
    import dream2real.perception.fusion as fusion

    crop = fusion._crop
    fusion._crop = lambda m, pad=1: (slice(0, m.shape[0]), slice(0, m.shape[1]))
    try:
        return tsdf_fuse(views, masks, intr, voxel)
    finally:
        fusion._crop = crop


def test_fusing_from_the_mask_box_gives_the_mesh_of_the_whole_image():
    rgb, depth, intr = synthetic_frame(160, 120, boxes=[(30, 40, 70, 80, 0.05), (95, 30, 130, 60, 0.03)])
    view = make_view(0, rgb, depth, np.eye(4), intr)
    for box in ((30, 40, 70, 80), (95, 30, 130, 60)):
        m = np.zeros(depth.shape, bool)
        m[box[1] + 2:box[3] - 2, box[0] + 2:box[2] - 2] = True
        a = tsdf_fuse([view], [m], intr, 0.004)
        b = _full_image_fuse([view], [m], intr, 0.004)
        assert len(a.vertices) and len(a.vertices) == len(b.vertices)
        assert np.allclose(np.sort(a.vertices, 0), np.sort(b.vertices, 0), atol=1e-4)


def test_percentile_is_numpys_linear_percentile_bit_for_bit():
    from dream2real.perception.segment import percentile

    rng = np.random.default_rng(5)
    for i in range(3000):
        x = rng.random(int(rng.integers(1, 200))) * 0.05
        if i % 3 == 0:
            x = np.round(x, 3)  # ties
        for q in (0, 10, 37.5, 50, 90, 100):
            assert percentile(x, q) == float(np.percentile(x, q))


def test_bounded_surface_distance_is_exact_within_the_band_and_far_beyond_it():
    from dream2real.perception.fusion import EXACT_BAND_M, surface_distance

    rng = np.random.default_rng(6)
    pts = rng.normal(size=(3000, 3)).astype(np.float32)
    pts = 0.05 * pts / np.linalg.norm(pts, axis=1, keepdims=True)  # a sphere's surface, 5 cm radius
    f = Fused(pts, np.zeros((0, 3), np.int64), np.zeros_like(pts), np.zeros_like(pts))
    q = (rng.random((5000, 3)) * 0.3 - 0.15).astype(np.float32)
    full = surface_distance(f, pts, q, 0.004)
    bounded = surface_distance(f, pts, q, 0.004, EXACT_BAND_M)
    near = full < EXACT_BAND_M
    assert near.any() and (~near).any()
    assert np.array_equal(bounded[near], full[near]) and np.all(bounded[~near] >= EXACT_BAND_M)


def test_the_near_geometry_box_holds_every_voxel_within_the_band():
    from scipy.spatial import cKDTree

    from dream2real.perception.fusion import _centres, _near_geometry

    rng = np.random.default_rng(3)
    geo = rng.uniform([0.02, 0.03, 0.01], [0.09, 0.08, 0.05], (300, 3))
    lo, vs, dims = np.array([-0.02, -0.01, -0.03]), 0.004, (40, 36, 30)
    near = _near_geometry(geo, lo, vs, dims, 0.03)
    d = cKDTree(geo).query(_centres(lo, vs, dims), k=1)[0]
    assert near[d < 0.03].all()  # nothing within the band is left out (so the bounded queries are unchanged)
    assert not near.all() and near.mean() < 0.9  # and it does leave out the far voxels
