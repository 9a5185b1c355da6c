"""6-DoF orientations about the object's own axes, the upright cue, tabletop yaws, lattice pattern gaps."""

from __future__ import annotations

import numpy as np
import trimesh

from dream2real.imagination import ImagineConfig
from dream2real.imagination.poses import axis_rotations, build_grid, principal_axes, solid_points
from dream2real.imagination.relations import RefBox, RelationGeometry, upright_preference
from dream2real.language.cues import wants_upright
from dream2real.language.taskspec import Relation, TaskSpec
from tests.imagination.conftest import build_scene, make_object


def _rot(axis, deg):
    return trimesh.transformations.rotation_matrix(np.deg2rad(deg), axis)


def lying_bottle(yaw_deg: float = 37.0):
    """A bottle (wide body, narrow neck) lying on its side with an arbitrary yaw."""
    body = trimesh.creation.cylinder(0.03, 0.10).apply_translation([0, 0, 0.05])
    neck = trimesh.creation.cylinder(0.012, 0.05).apply_translation([0, 0, 0.125])
    m = trimesh.util.concatenate([body, neck])
    m.apply_translation([0, 0, -0.075]).apply_transform(_rot([0, 1, 0], 90)).apply_transform(_rot([0, 0, 1], yaw_deg))
    m.apply_translation([-0.1, 0.1, 0.03])
    return make_object(5, "bottle", m, [0.1, 0.5, 0.2], n=4000)


def test_yaw_rotations():
    R = axis_rotations("yaw8")
    assert R.shape == (8, 3, 3) and np.allclose(R[0], np.eye(3)) and np.allclose(np.linalg.det(R), 1.0)
    assert np.allclose(R[:, 2], [0, 0, 1]) and np.allclose(R[2] @ [1, 0, 0], [0, 1, 0])
    assert len(axis_rotations("yaw4")) == 4


def test_principal_axes_proper_and_sorted():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(2000, 3)) * [0.01, 0.05, 0.02]
    A = principal_axes(q)
    assert np.isclose(np.linalg.det(A), 1.0) and np.allclose(A.T @ A, np.eye(3), atol=1e-9)
    assert abs(A[1, 0]) > 0.99 and abs(A[2, 1]) > 0.99  # longest (y) first, then z


def test_pca_orientations_stand_a_yawed_lying_bottle_upright():
    scene = build_scene()
    bottle = lying_bottle(37.0)
    scene.objects.append(bottle)
    grid = build_grid(scene, bottle, ImagineConfig(grid=(4, 4, 2), orientations="axis24"))
    q = bottle.points - bottle.centroid
    heights = np.array([np.ptp(q @ R.T, axis=0)[2] for R in grid.rotations])
    assert heights.max() > 0.145  # some candidate stands the 15 cm bottle on an end
    # the world-axis rotations cannot: the bottle's axis is at 37 degrees in the x-y plane
    a0 = grid.axes[:, 0]
    assert np.abs((axis_rotations("axis24") @ a0)[:, 2]).max() < 0.85  # tilted >= 30 degrees at best
    assert np.abs((grid.rotations @ a0)[:, 2]).max() > 0.999
    pref = upright_preference(grid.rotations, grid.axes, grid.ext_lo, grid.ext_hi)
    best = int(np.argmax(pref))
    assert heights[best] > 0.145 and pref.min() >= 0.2 - 1e-9
    # cap up: the top of the chosen pose is the narrow neck
    p = q @ grid.rotations[best].T
    top = p[p[:, 2] > p[:, 2].max() - 0.02]
    bottom = p[p[:, 2] < p[:, 2].min() + 0.02]
    assert np.ptp(top[:, :2], axis=0).max() < 0.035 < np.ptp(bottom[:, :2], axis=0).max()


def test_upright_cue_parsed_and_serialised():
    assert wants_upright("stand the bottle upright near the plant")
    assert wants_upright("stand the lying bottle to make a row")
    assert not wants_upright("put the apple inside the bowl")
    t = TaskSpec("stand it", 1, [2], [], "a", "b", Relation("near", [2]), {1: "x", 2: "y"}, "test", upright=True)
    d = t.to_dict()
    assert d["upright"] is True and TaskSpec.from_dict(d).upright
    d.pop("upright")
    assert TaskSpec.from_dict(d).upright is False  # older TaskSpecs


def _geometry(points: np.ndarray, kind: str) -> RelationGeometry:
    g = object.__new__(RelationGeometry)
    g.type = kind
    g.refs = [RefBox(np.array([x, y, 0.02]), np.array([x - 0.02, y - 0.02, 0.0]), np.array([x + 0.02, y + 0.02, 0.04]))
              for x, y in points]
    g.all_refs = list(g.refs)
    g.refs = RelationGeometry._pattern_members(g.refs)
    return g


def _frame(theta: float, origin, b1, b2, sites, d):
    R = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    return np.array([(i * np.asarray(b1) + j * np.asarray(b2)) * d for i, j in sites]) @ R.T + origin


STRAYS = np.array([[0.45, 0.30], [-0.30, 0.42], [0.33, 0.22]])


def test_triangle_gap_found_with_strays():
    rng = np.random.default_rng(1)
    tri = [(i, j) for i in range(5) for j in range(5 - i) if i == 0 or j == 0 or i + j == 4]
    sites = _frame(0.37, [0.1, -0.05], [1, 0], [0.5, np.sqrt(3) / 2], tri, 0.045)
    for gap in (0, 2, 6):
        pts = np.vstack([np.delete(sites, gap, 0) + rng.normal(0, 0.002, (11, 2)), STRAYS])
        g = _geometry(pts, "triangle")
        c = np.array([[*sites[gap], 0.02], [*(sites[gap] + [0.03, 0.0]), 0.02], [*STRAYS[0], 0.02]])
        s = g.score(c, c - 0.02, c + 0.02)
        assert s[0] > 0.8 and s[0] > 2 * s[1] and s[2] < 0.01


def test_x_gap_found_with_strays():
    rng = np.random.default_rng(2)
    x = [(t, 0) for t in range(-2, 3)] + [(0, t) for t in (-2, -1, 1, 2)]
    sites = _frame(-0.6, [0.0, 0.1], [1, 0], [0, 1], x, 0.042)
    for gap in (0, 2, 8):  # an arm's end, the centre, another arm's end
        pts = np.vstack([np.delete(sites, gap, 0) + rng.normal(0, 0.002, (8, 2)), STRAYS])
        g = _geometry(pts, "x_shape")
        gaps, _ = g._lattice_gaps(4)
        assert len(gaps) == 1 and np.linalg.norm(gaps[0] - sites[gap]) < 0.006


def test_settle_lowers_an_object_onto_its_support():
    from dream2real.imagination.pipeline import settle

    scene = build_scene()
    bottle = lying_bottle(37.0)
    scene.objects.append(bottle)
    cfg = ImagineConfig(grid=(4, 4, 12), orientations="axis24")  # height steps under the 2 cm support gap
    grid = build_grid(scene, bottle, cfg)
    o = int(np.argmax(upright_preference(grid.rotations, grid.axes, grid.ext_lo, grid.ext_hi)))
    T = np.eye(4)
    T[:3, :3] = grid.rotations[o]
    T[:3, 3] = [0.15, 0.15, grid.zs[1] - grid.low[o]]  # hovering one grid step above the lowest height
    drop = settle(scene, bottle, grid, cfg, T, 1)
    assert 0 < drop <= grid.zs[1] - grid.zs[0] + 1e-9
    # as scanned: its underside was never seen, but its solid (the field) bounds it, so it settles as well
    T[:3, :3] = np.eye(3)
    T[2, 3] = grid.zs[1] - (solid_points(bottle) - bottle.centroid)[:, 2].min()
    assert 0 < settle(scene, bottle, grid, cfg, T, 1) <= grid.zs[1] - grid.zs[0] + 1e-9


def test_tabletop_yaws_include_ones_square_to_the_world():
    from dream2real.imagination.poses import _with_aligned_yaws

    rng = np.random.default_rng(0)
    box = rng.uniform([-0.05, -0.035, 0.0], [0.05, 0.035, 0.03], (2000, 3))  # 10 x 7 cm, long along x
    R20 = _rot([0, 0, 1], 20.0)[:3, :3]
    q = box @ R20.T  # scanned at a 20 degree yaw
    rots = _with_aligned_yaws(axis_rotations("yaw8"), q)
    assert np.allclose(rots[0], np.eye(3)) and len(rots) == 16  # the scanned yaws first, then the aligned ones
    area = [np.prod(np.ptp((q @ R.T)[:, :2], axis=0)) for R in rots]  # its x-y bounding box
    assert min(area) < 0.0075  # some pose is square to the world's axes (10 x 7 cm, to the PCA's degree)
    assert min(area[:8]) > 0.0085  # which no yaw relative to the scan is
    # an object already square to the world gains nothing
    assert len(_with_aligned_yaws(axis_rotations("yaw8"), box)) == 8


def test_round_objects_get_no_squared_yaws():
    from dream2real.imagination.poses import _with_aligned_yaws

    rng = np.random.default_rng(1)
    ball = rng.normal(size=(2000, 3))
    ball /= np.linalg.norm(ball, axis=1, keepdims=True)
    assert len(_with_aligned_yaws(axis_rotations("yaw8"), 0.035 * ball)) == 8


def _seen_from(obj, camera):
    """The object as one camera at ``camera`` sees it: its surface points that face the camera."""
    import dataclasses

    see = ((np.asarray(camera) - obj.points) * obj.normals).sum(1) > 0.02
    return dataclasses.replace(obj, points=obj.points[see], normals=obj.normals[see], colors=obj.colors[see])


def test_axis24_stands_a_half_seen_lying_bottle_straight():
    """The principal axes of the surface a view sees of a lying bottle lean 9 degrees off its axis; the 6-DoF grid
    takes a round object's symmetry axis from its wall instead, so one of its rotations stands the bottle straight."""
    true = (_rot([0, 0, 1], 37) @ _rot([0, 1, 0], 90))[:3, :3] @ np.array([0.0, 0.0, 1.0])
    bottle = _seen_from(lying_bottle(37.0), [0.3, -0.3, 0.4])
    lean = np.degrees(np.arccos(abs(principal_axes(bottle.points - bottle.points.mean(0))[:, 0] @ true)))
    assert lean > 5.0
    scene = build_scene()
    scene.objects.append(bottle)
    grid = build_grid(scene, bottle, ImagineConfig(grid=(4, 4, 2), orientations="axis24"))
    tilt = np.degrees(np.arccos(np.abs((grid.rotations @ true)[:, 2]).max()))
    assert tilt < 0.5


def test_wall_axis_and_symmetry_axis_substitution():
    from dream2real.imagination.orientation import wall_axis
    from dream2real.imagination.poses import with_symmetry_axis

    rng = np.random.default_rng(1)
    a = np.array([np.cos(0.4), np.sin(0.4), 0.0])
    e1, e2 = np.cross(a, [0, 0, 1.0]), np.array([0, 0, 1.0])
    ang = rng.uniform(-0.3, np.pi + 0.3, 3000)  # the upper half of the wall and a little more
    wall = np.outer(np.cos(ang), e1) + np.outer(np.sin(ang), e2)
    caps = np.repeat(a[None], 400, 0)  # a cap's normals lie along the axis: left out
    guess = np.array([np.cos(0.5), np.sin(0.5), 0.0])  # 5.7 degrees off
    got = wall_axis(np.concatenate([wall, caps]), guess)
    assert np.degrees(np.arccos(min(1.0, float(got @ a)))) < 0.1
    A = principal_axes(rng.normal(size=(500, 3)) * [0.05, 0.02, 0.01])
    tilted = A[:, 0] + 0.1 * A[:, 1]
    B = with_symmetry_axis(A, tilted)
    assert np.allclose(B[:, 0], tilted / np.linalg.norm(tilted)) and np.allclose(B.T @ B, np.eye(3), atol=1e-9)
    assert np.isclose(np.linalg.det(B), 1.0) and np.allclose(with_symmetry_axis(A, None), A)
    assert float(B[:, 1] @ A[:, 1]) > 0.99  # the others move as little as they must
