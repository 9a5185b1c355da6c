"""Goal heights come from the object's solid, not only from its observed points.

Cameras see a resting object's top and sides, so perception's points (and TSDF mesh) stop above the
support while its signed-distance field is solid down to it. Here the conftest ball keeps its true
field but only the surface seen from above (points and mesh more than 15 mm above the table): a
pose at grid height z must put the *solid's* lowest point at z, so the ball rests on the table
instead of sinking 15 mm into it.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh

from dream2real.imagination import ImagineConfig, imagine
from dream2real.imagination.exact import exact_check
from dream2real.imagination.poses import build_grid, field_surface, solid_points
from dream2real.imagination.validity import check_grid, check_poses
from tests.imagination.conftest import build_scene, make_task

RADIUS, CUT = 0.03, 0.015  # the ball's radius; its surface is seen only above this height
BALL = trimesh.creation.icosphere(3, RADIUS).apply_translation([-0.15, -0.15, RADIUS])  # conftest's object 1


def ball_seen_from_above():
    scene = build_scene()
    ball = scene.object(1)
    keep = ball.points[:, 2] > CUT
    top = BALL.copy()
    top.update_faces(np.all(top.vertices[top.faces][:, :, 2] > CUT, axis=1))
    top.remove_unreferenced_vertices()
    seen = dataclasses.replace(ball, points=ball.points[keep], colors=ball.colors[keep], normals=ball.normals[keep],
                               mesh_vertices=np.asarray(top.vertices, np.float32),
                               mesh_triangles=np.asarray(top.faces, np.int32),
                               mesh_colors=np.ones((len(top.vertices), 3), np.float32))
    return dataclasses.replace(scene, objects=[seen, *scene.objects[1:]])


@pytest.fixture(scope="module")
def seen_from_above():
    return ball_seen_from_above()


def _true_lowest(motions: np.ndarray) -> np.ndarray:
    """Lowest z of the real ball's mesh moved by each (N, 4, 4) world motion."""
    v = np.asarray(BALL.vertices)
    return np.einsum("nij,vj->nvi", motions[:, :3, :3], v)[:, :, 2].min(1) + motions[:, 2, 3]


def test_field_surface_is_the_zero_level_set(seen_from_above):
    ball = seen_from_above.object(1)
    s = field_surface(ball.sdf)
    r = np.linalg.norm(s - [-0.15, -0.15, RADIUS], axis=1)
    assert len(s) > 500 and np.abs(r - RADIUS).max() < 0.001
    assert abs(float(s[:, 2].min())) < 0.001  # the solid reaches the table ...
    assert float(ball.points[:, 2].min()) > CUT  # ... though nothing below CUT was observed
    assert float(solid_points(ball)[:, 2].min()) == pytest.approx(float(s[:, 2].min()))


def test_grid_heights_put_the_solid_on_the_support(seen_from_above):
    model = seen_from_above
    mov = model.object(1)
    # 2 mm height steps from 1 cm below the table to 2 cm above it
    cfg = ImagineConfig(grid=(26, 26, 16), workspace=(-0.25, -0.25, 0.25, 0.25, -0.01, 0.02), orientations="none")
    g = build_grid(model, mov, cfg)
    assert g.low[0] == pytest.approx(float((field_surface(mov.sdf) - mov.centroid)[:, 2].min()), abs=1e-6)
    r = check_grid(model, mov, g, cfg, show_progress=False)
    k = int(np.nonzero(r.valid.any((0, 1, 3)))[0][0])  # the lowest height with a valid pose
    flat = np.nonzero(r.valid[:, :, k].reshape(-1))[0]
    i, j = np.unravel_index(flat, r.valid.shape[:2])
    flat = np.ravel_multi_index((i, j, np.full_like(i, k), np.zeros_like(i)), g.shape)
    low = _true_lowest(g.motions(flat))
    # the real ball rests on the table (within the collision tolerance below it, a lattice layer above it)
    assert low.min() >= -cfg.validity.collision_tolerance - 1e-4 and low.max() <= 0.005
    # lower, the solid would sink into the table: colliding, although every observed point is still above it
    flat = flat[::max(1, len(flat) // 40)]  # the per-point checks are slower: a sample
    pts, R = g.translations(flat), g.rotation_of(flat)
    sunk = pts - [0.0, 0.0, 0.006]
    assert (sunk[:, 2] + (mov.points - mov.centroid)[:, 2].min() > 0.005).all()
    assert check_poses(model, mov, R, sunk, cfg)["colliding"].all()
    assert exact_check(model, mov, R, sunk, cfg, samples=800)["colliding"].all()
    # and the fallback and exact checks accept the resting poses the grid found
    assert check_poses(model, mov, R, pts, cfg)["valid"].mean() >= 0.95
    assert exact_check(model, mov, R, pts, cfg, samples=800, effective=r.effective)["valid"].mean() >= 0.9


def test_imagined_goal_rests_on_the_table(seen_from_above):
    res = imagine(seen_from_above, make_task("beside", (2,)), ImagineConfig(grid=(41, 41, 3), scorer="relations"),
                  show_progress=False)
    low = float(_true_lowest(res.goal_motion[None])[0])
    # the grid's lowest height is 3 mm above the support plane; the observed points alone put it 15 mm lower
    assert 0.0 <= low <= 0.006


def test_settle_lowers_an_unturned_object_onto_a_support_not_into_it(seen_from_above):
    from dream2real.imagination.pipeline import settle

    model = seen_from_above
    mov = model.object(1)
    # two heights, 4 cm and 5.8 cm: the block's top (5 cm) lies between them
    cfg = ImagineConfig(grid=(21, 21, 2), workspace=(-0.25, -0.25, 0.25, 0.25, 0.04, 0.058))
    g = build_grid(model, mov, cfg)
    i, j = int(np.argmin(abs(g.xs - 0.1))), int(np.argmin(abs(g.ys)))
    flat = np.array([np.ravel_multi_index((i, j, 1, 0), g.shape)])
    drop = settle(model, mov, g, cfg, g.poses(flat)[0], 1)
    M = g.motions(flat)
    M[0, 2, 3] -= drop
    # the real ball ends on the block's top, although no point below 15 mm of it was observed
    assert abs(float(_true_lowest(M)[0]) - 0.05) <= 0.002
