"""Which goals the executor tries: candidates that score like the goal, and turns about a round object's axis."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from dream2real.execution.run import RunInput, goals_worth_executing
from dream2real.execution.symmetry import Symmetry, ball_like, revolution_axis, turned_goals, way_up_error
from dream2real.perception.model import ObjectModel
from tests.execution._exec_helpers import translation


def run_input(scores):
    goals = [translation([0.01 * k, 0, 0]) for k in range(len(scores))]
    return RunInput(goals, list(scores), 1, "bottle", "stand the bottle upright", None)


def test_candidates_far_below_the_goal_are_not_executed():
    inp = run_input([0.25, 0.2, 0.14, 0.05, None])
    kept = goals_worth_executing(inp, 0.5)
    assert [float(G[0, 3]) for G in kept] == [0.0, 0.01, 0.02, 0.04]  # 0.05 < half of 0.25; unscored kept
    assert len(goals_worth_executing(inp, 0.0)) == 5
    assert len(goals_worth_executing(run_input([None, 0.1]), 0.5)) == 2  # nothing to compare with
    assert len(goals_worth_executing(run_input([-1.0, -3.0]), 0.5)) == 2  # scores that are not ratios


def lying_cylinder(radius=0.03, length=0.14, n=4000, seed=0) -> ObjectModel:
    rng = np.random.default_rng(seed)
    ang = rng.uniform(-0.3 * np.pi, 1.3 * np.pi, n)  # the upper part a scan sees
    s = rng.uniform(-length / 2, length / 2, n)
    axis = np.array([np.cos(0.4), np.sin(0.4), 0.0])
    side = np.cross([0, 0, 1.0], axis)
    nrm = np.cos(ang)[:, None] * side + np.sin(ang)[:, None] * np.array([0, 0, 1.0])
    centre = np.array([0.1, -0.05, radius])
    pts = centre + s[:, None] * axis + radius * nrm
    z = np.zeros((0, 3), np.float32)
    return ObjectModel(3, "cylinder", "", pts.astype(np.float32), np.ones_like(pts, np.float32),
                       nrm.astype(np.float32), z, np.zeros((0, 3), np.int32), z)


def test_a_lying_cylinders_axis_runs_through_its_middle():
    found = revolution_axis(lying_cylinder())
    assert found is not None
    point, axis = found
    assert abs(abs(axis @ np.array([np.cos(0.4), np.sin(0.4), 0.0])) - 1) < 0.02
    # on the axis line (the centroid of the seen points is above it)
    d = np.array([0.1, -0.05, 0.03]) - point
    assert np.linalg.norm(d - (d @ axis) * axis) < 0.004


def test_a_box_has_no_axis_of_revolution():
    from tests.execution.test_exec_grasp import box_surface

    pts, nrm = box_surface()
    z = np.zeros((0, 3), np.float32)
    box = ObjectModel(2, "box", "", pts.astype(np.float32), np.ones_like(pts, np.float32), nrm.astype(np.float32),
                      z, np.zeros((0, 3), np.int32), z)
    assert revolution_axis(box) is None


def test_turned_goals_put_the_axis_where_the_goal_does():
    point, axis = np.array([0.1, -0.05, 0.03]), np.array([0.0, 1.0, 0.0])
    G = np.eye(4)
    G[:3, :3] = Rotation.from_euler("x", 90, degrees=True).as_matrix()  # stand it up
    G[:3, 3] = [0.2, 0.1, 0.05]
    out = turned_goals([G, translation([0.1, 0, 0])], point, axis, steps=4)
    assert len(out) == 8 and out[0] is not None and np.allclose(out[4], translation([0.1, 0, 0]))
    for T in out[:4]:
        for s in (-0.05, 0.0, 0.07):  # every point of the axis lands where G puts it
            p = np.append(point + s * axis, 1.0)
            np.testing.assert_allclose(T @ p, G @ p, atol=1e-9)
    # and the turns differ: a point off the axis goes around it
    off = np.append(point + [0.03, 0, 0], 1.0)
    assert len({tuple(np.round(T @ off, 6)) for T in out[:4]}) == 4


def _sphere_cap(radius, below, n=3000, seed=0):
    """Points on a sphere down to ``below`` radii under its centre (a ball seen from above with its solid's
    underside; a bowl's outside is such a cap)."""
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return radius * v[v[:, 2] >= -below]


def test_balls_are_told_from_bowls_cans_and_boxes():
    from tests.execution.test_exec_grasp import box_surface

    assert ball_like(_sphere_cap(0.03, 1.0))  # a whole ball
    assert ball_like(_sphere_cap(0.03, 0.7))  # its solid cut flat where it rests
    assert not ball_like(_sphere_cap(0.08, 0.0) * [1, 1, -1])  # a bowl: half a sphere, flat
    assert not ball_like(np.asarray(lying_cylinder().points))  # a can lying down
    assert not ball_like(box_surface()[0])
    rng = np.random.default_rng(0)
    cube = rng.uniform(-0.03, 0.03, (6000, 3))
    face = rng.integers(0, 3, 6000)
    cube[np.arange(6000), face] = 0.03 * np.sign(cube[np.arange(6000), face])
    assert not ball_like(cube)


def test_which_way_up_is_measured_up_to_the_objects_symmetry():
    def pose(rotvec):
        T = np.eye(4)
        T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
        return T

    start = np.eye(4)
    axis = (np.zeros(3), np.array([1.0, 0.0, 0.0]))  # a can lying along x
    rolled = pose([np.pi / 2, 0, 0])  # rolled a quarter turn about its own axis
    assert way_up_error(rolled, start, start, Symmetry(axis)) < 1e-6  # it lies as it did
    assert abs(way_up_error(rolled, start, start, Symmetry()) - 90.0) < 1e-6  # a box so turned is on its side
    assert way_up_error(rolled, start, start, Symmetry(ball=True)) == 0.0
    leaning = pose([0, np.deg2rad(33), 0])
    assert abs(way_up_error(leaning, start, start, Symmetry()) - 33.0) < 1e-6
    assert abs(way_up_error(leaning, start, start, Symmetry(axis)) - 33.0) < 1e-6  # its axis tipped
