"""RRT-Connect (OMPL) joint-space planning for the Panda."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from dream2real.execution.planning import (
    CollisionChecker,
    PlannerUnavailableError,
    interpolate,
    plan_rrt_connect,
    shortcut,
)
from dream2real.sim.world import PANDA_HOME, SimWorld
from tests.execution._exec_helpers import WALL, small_scene

pytest.importorskip("ompl")

# two arm configurations on either side of the wall, the tool low over the table
Q_A = np.array([-0.45, 0.6, 0.0, -1.9, 0.0, 2.5, 0.35])
Q_B = np.array([0.45, 0.6, 0.0, -1.9, 0.0, 2.5, 1.2])


@pytest.fixture(scope="module")
def wall_world():
    with SimWorld(small_scene(WALL)) as world:
        yield world


def test_direct_path_in_free_space():
    with SimWorld(small_scene()) as world:
        q_goal = np.array(PANDA_HOME) + np.array([0.3, 0.1, 0, 0.1, 0, 0, 0])
        res = plan_rrt_connect(CollisionChecker(world), np.array(PANDA_HOME), q_goal, time_limit=1.0)
        assert res.status == "direct" and len(res.path) == 2
        assert np.allclose(world.robot.joints(), PANDA_HOME)  # planning leaves the arm where it was


def test_rrt_connect_around_an_obstacle(wall_world):
    checker = CollisionChecker(wall_world)
    assert checker.valid(Q_A) and checker.valid(Q_B)
    # generous limit: a loaded CI machine can be several times slower than the ~0.1 s typical
    res = plan_rrt_connect(checker, Q_A, Q_B, time_limit=20.0)
    assert res.status == "exact", res.status
    assert res.time_s < 20.0
    assert np.allclose(res.path[0], Q_A) and np.allclose(res.path[-1], Q_B)
    assert len(res.path) >= 3  # the straight segment goes through the wall
    dense = interpolate(res.path, 0.01)
    assert all(checker.valid(q) for q in dense)
    assert shortcut(checker, res.path) == res.path or len(shortcut(checker, res.path)) <= len(res.path)


def test_time_limit_gives_no_plan_not_a_hang(wall_world):
    res = plan_rrt_connect(CollisionChecker(wall_world), Q_A, Q_B, time_limit=1e-5)
    assert res.path is None and res.status == "timeout"
    assert res.time_s < 1.0


def test_start_in_collision_reported(wall_world):
    bad = np.array([0.0, 1.7, 0.0, -0.1, 0.0, 1.5, 0.0])  # arm reaching down through the table
    res = plan_rrt_connect(CollisionChecker(wall_world), bad, Q_B, time_limit=1.0)
    assert res.path is None and res.status == "start_in_collision"


def test_clear_error_without_ompl(monkeypatch, wall_world):
    monkeypatch.setitem(sys.modules, "ompl", None)
    with pytest.raises(PlannerUnavailableError, match="pip install ompl"):
        plan_rrt_connect(CollisionChecker(wall_world), Q_A, Q_B)


@pytest.mark.parametrize(("gap", "clearance", "free"), [(0.005, 0.0, True), (0.005, 0.01, False),
                                                        (0.02, 0.01, True)])
def test_held_object_kept_clear_of_the_scene(wall_world, gap, clearance, free):
    """A held object ``gap`` from the wall is a collision only when the check asks for more clearance than that
    (contact points stop at touching; the clearance is measured with closest points)."""
    from dream2real.execution.planning import Held

    world = wall_world
    q = np.array(PANDA_HOME)
    box = world.objects["box"].body
    pose0 = world.object_pose("box")
    T_obj = np.eye(4)
    T_obj[:3, 3] = [-0.05, 0.015 + 0.025 + gap, 0.1]  # the box's near face ``gap`` from the wall's face
    world.robot.set_joints(q)
    held = Held(box, np.linalg.inv(world.robot.tool_pose()) @ T_obj)
    checker = CollisionChecker(world, held=held, held_clearance=clearance)
    try:
        assert CollisionChecker(world).valid(q)  # the arm itself is free here
        assert checker.valid(q) is free
    finally:
        world.set_object_pose("box", *pose0)
