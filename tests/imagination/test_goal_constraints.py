"""Goals of several constraints: orientations from the object model, supports, offsets, displacement, far from,
centre of, and symmetric patterns, end to end through imagine()."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from dream2real.errors import UserError
from dream2real.frame import ViewFrame
from dream2real.imagination import ImagineConfig, imagine
from dream2real.imagination.orientation import goal_rotations, object_axes, round_axis
from dream2real.imagination.relations.symmetry import _fit, pattern_members, symmetry_error
from dream2real.language.taskspec import TABLE, Relation, TaskSpec
from tests.imagination.conftest import build_scene, make_object

NAMES = {1: "ball", 2: "block", 3: "can", 4: "box"}
Z = np.array([0.0, 0.0, 1.0])


def task(constraints: list[Relation], movable: int = 1) -> TaskSpec:
    refs = sorted({i for c in constraints for i in c.references})
    return TaskSpec("a goal", movable, refs, [i for i in NAMES if i != movable and i not in refs], "goal", "norm",
                    constraints[0], NAMES, "test", constraints=constraints)


def best(scene, constraints: list[Relation], movable: int = 1, **kw):
    cfg = ImagineConfig(grid=(41, 41, 3), scorer="relations", **kw)
    return imagine(scene, task(constraints, movable), cfg, show_progress=False)


def cylinder(R: np.ndarray | None = None, at=(0.0, 0.0, 0.0)) -> trimesh.Trimesh:
    m = trimesh.creation.cylinder(0.03, 0.12)
    if R is not None:
        T = np.eye(4)
        T[:3, :3] = R
        m.apply_transform(T)
    return m.apply_translation(at)


def test_round_axis_of_standing_and_lying_cylinders():
    up = cylinder()
    o = make_object(9, "can", up, [1, 0, 0])
    assert abs(round_axis(o.points - o.points.mean(0), o.normals) @ Z) > 0.99
    lying = cylinder(Rotation.from_euler("y", 90, degrees=True).as_matrix())
    o = make_object(9, "can", lying, [1, 0, 0])
    a = round_axis(o.points - o.points.mean(0), o.normals)
    assert a is not None and abs(a[0]) > 0.99
    box = make_object(9, "box", trimesh.creation.box([0.2, 0.1, 0.05]), [1, 0, 0])
    assert round_axis(box.points - box.points.mean(0), box.normals) is None


def test_goal_rotations_stand_lay_flip():
    lying = cylinder(Rotation.from_euler("y", 90, degrees=True).as_matrix())
    o = make_object(9, "can", lying, [1, 0, 0])
    ax = object_axes(o.points, o.points, o.normals)
    assert ax.round and not ax.standing
    for R in goal_rotations("upright", {}, o.points, ViewFrame(), o.points, o.normals):
        assert abs((R @ ax.up) @ Z) > 0.99  # its axis ends vertical
    standing = make_object(9, "can", cylinder(), [1, 0, 0])
    for R in goal_rotations("upside_down", {}, standing.points, ViewFrame(), standing.points, standing.normals):
        assert (R @ Z) @ Z < -0.99
    for R in goal_rotations("on_side", {}, standing.points, ViewFrame(), standing.points, standing.normals):
        assert abs((R @ Z) @ Z) < 0.01


def test_handle_faces_the_direction_asked():
    body = trimesh.creation.cylinder(0.04, 0.09).apply_translation([0, 0, 0.045])
    handle = trimesh.creation.box([0.03, 0.012, 0.06]).apply_translation([0.05, 0, 0.045])  # handle along +x
    mug = make_object(9, "mug", trimesh.util.concatenate([body, handle]), [1, 1, 1], n=6000)
    ax = object_axes(mug.points, mug.points, mug.normals)
    assert ax.handle is not None and ax.handle[0] > 0.95
    view = ViewFrame()  # left is +y
    R = goal_rotations("facing", {"part": "handle", "direction": "left"}, mug.points, view, mug.points, mug.normals)
    assert (R[0] @ ax.handle)[1] > 0.95


def test_orientation_goal_grid_and_stay(scene):
    res = best(scene, [Relation("on_side", [])], movable=3)
    R = res.goal_transform[:3, :3]
    assert abs((R @ Z) @ Z) < 0.05  # the can lies on its side ...
    start = scene.object(3).centroid[:2]
    assert np.linalg.norm(res.goal_position[:2] - start) < 0.12  # ... about where it stood
    assert res.grid.goal_oriented


def test_places_with_parameters(scene):
    ball = scene.object(1).centroid
    res = best(scene, [Relation("displaced", [], {"direction": "left", "distance": 0.1})])
    assert res.goal_position[1] - ball[1] == pytest.approx(0.1, abs=0.02)  # left is +y for this camera
    assert abs(res.goal_position[0] - ball[0]) < 0.02
    res = best(scene, [Relation("offset", [2], {"direction": "right", "distance": 0.05})])
    block = scene.object(2)
    gap = block.bbox[0][1] - (res.goal_position[1] + 0.03)
    assert gap == pytest.approx(0.05, abs=0.02)
    res = best(scene, [Relation("away_from", [2])])
    assert np.linalg.norm(res.goal_position[:2] - block.centroid[:2]) > 0.3
    res = best(scene, [Relation("on_support", [], {"support": TABLE}), Relation("near", [3])])
    assert res.goal_position[2] < 0.05 and np.linalg.norm(res.goal_position[:2] - scene.object(3).centroid[:2]) < 0.12


def test_every_constraint_is_scored(scene):
    # left of the block AND near the can: the product of both, not the first alone
    left = best(scene, [Relation("left_of", [2])]).goal_position
    both = best(scene, [Relation("left_of", [2]), Relation("near", [3])]).goal_position
    can = scene.object(3).centroid
    assert np.linalg.norm(both[:2] - can[:2]) < np.linalg.norm(left[:2] - can[:2])


def test_symmetric_completion_of_a_grid_and_a_circle():
    grid = np.array([[x, y] for x in range(3) for y in range(3)], float)[:-1] * 0.06  # 3 x 3 missing (2, 2)
    cands = np.array([[0.12, 0.12], [0.18, 0.0], [0.06, 0.18], [-0.06, 0.0]])
    assert int(np.argmin(symmetry_error(grid, cands))) == 0
    a = np.linspace(0, 2 * np.pi, 7, endpoint=False)
    ring = np.stack([np.cos(a), np.sin(a)], 1)[1:] * 0.1  # a circle of seven missing one
    cands = np.array([[0.1, 0.0], [0.0, 0.0], [-0.1, 0.0], [0.05, 0.05]])
    assert int(np.argmin(symmetry_error(ring, cands))) == 0


def test_a_stray_of_the_patterns_kind_is_left_out():
    """A hollow 3 x 3 square of eight with one gap, and a ninth like object lying off it: the stray is left
    out and the gap is the best completion; a pattern without a stray keeps every member."""
    sites = np.array([[x, y] for x in range(3) for y in range(3) if (x, y) != (1, 1)], float) * 0.1
    square = sites[1:]  # the gap at (0, 0)
    stray = np.array([[0.33, 0.12]])
    P = np.concatenate([square, stray])
    keep = pattern_members(P)
    assert list(keep) == list(range(len(square)))
    cands = np.array([[0.0, 0.0], [0.33, 0.22], [0.1, 0.1]])
    assert int(np.argmax(_fit(P[keep], cands, 0.1))) == 0
    assert list(pattern_members(square)) == list(range(len(square)))
    grid = np.array([[x, y] for x in range(3) for y in range(3)], float)[:-1] * 0.06
    assert list(pattern_members(grid)) == list(range(len(grid)))


def test_a_part_perception_cannot_find_is_an_error():
    scene = build_scene()
    with pytest.raises(UserError, match="no handle"):
        best(scene, [Relation("facing", [], {"part": "handle", "direction": "left"})], movable=1)


def test_workspace_makes_room_for_the_goal():
    from dream2real.imagination.poses import default_workspace, goal_reach

    scene = build_scene()
    scene.config = {}  # no fixed workspace: the support's bounds trimmed around the objects
    near = default_workspace(scene, scene.object(1), ImagineConfig(), task([Relation("near", [2])]))
    far = default_workspace(scene, scene.object(1), ImagineConfig(), task([Relation("away_from", [2])]))
    assert goal_reach(task([Relation("offset", [2], {"direction": "left", "distance": 0.2})])) == 0.2
    assert np.all(far.lo[:2] <= near.lo[:2]) and np.all(far.hi[:2] >= near.hi[:2])
    assert np.any(far.hi[:2] - far.lo[:2] > near.hi[:2] - near.lo[:2])
