"""The closed loop: the wrist camera finds where the object is after the attempt and a second attempt starts
from there."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from dream2real.execution import ExecutionConfig, Outcome, PickPlace
from dream2real.execution.closed_loop import look
from dream2real.perception.model import mesh_parts_field
from dream2real.sim.world import SimWorld
from tests.execution._exec_helpers import BOX, observed_surface, small_scene, translation

pytest.importorskip("ompl")
pytest.importorskip("open3d")


def background_field(world: SimWorld, but: str):
    """A scene model's background as a field: the table top and every object but ``but`` where they are."""
    parts = [trimesh.creation.box([1.2, 1.0, 0.04]).apply_translation([0, 0, -0.02])]
    for name, o in world.objects.items():
        if name == but:
            continue
        pos, quat = world.object_pose(name)
        T = np.eye(4)
        T[:3, :3] = Rotation.from_quat(quat).as_matrix()
        T[:3, 3] = pos
        parts.append(o.asset.mesh.copy().apply_transform(T))
    return mesh_parts_field(trimesh.util.concatenate(parts), 0.006)


def _slid_past_goal(world: SimWorld, past: float):
    """The box's goal 5 cm left and 25 cm on; the box left ``past`` metres beyond it. Returns the box's observed
    points, the background field, the executor, the goal and the box's scan pose."""
    pts, _ = observed_surface(world, "box")
    bg = background_field(world, "box")
    pick = PickPlace(world, ExecutionConfig())
    goal = translation([-0.05, 0.25, 0.0])
    p0, q0 = world.object_pose("box")
    world.set_object_pose("box", p0 + [-0.05, 0.25 + past, 0.0], q0)
    return pts, bg, pick, goal, (p0, q0)


def test_the_wrist_camera_finds_an_object_that_moved_off_its_goal():
    with SimWorld(small_scene()) as world:
        pts, bg, pick, goal, (p0, q0) = _slid_past_goal(world, 0.06)  # it slid 6 cm past the goal
        seen = look(pick, pts, bg, goal, 0.015)
        assert seen.motion is not None, seen.message
        assert seen.error_m == pytest.approx(0.06, abs=0.01) and "cm from the goal" in seen.message
        c = pts.mean(0)  # the box is square: a quarter turn fits as well, but its centre is where it is
        np.testing.assert_allclose(seen.motion[:3, :3] @ c + seen.motion[:3, 3], c + [-0.05, 0.31, 0.0], atol=0.01)
        world.set_object_pose("box", p0 + [-0.05, 0.25, 0.0], q0)  # where it should be
        assert look(pick, pts, bg, goal, 0.015).error_m < 0.01


def test_a_second_attempt_starts_from_where_the_object_is_seen(tmp_path, monkeypatch):
    """The box is nudged after the first attempt (as if pushed by a neighbour): the loop sees it off its goal,
    picks it again from there and puts it at the goal."""
    import dream2real.execution.run as run_mod
    from dream2real.execution.run import RunInput

    with SimWorld(small_scene()) as world:
        pts, nrm = observed_surface(world, "box")
        bg = background_field(world, "box")
        pick = PickPlace(world, ExecutionConfig())
        goal = translation([-0.05, 0.25, 0.0])
        first = pick.run(pts, nrm, [goal])
        assert first.outcome is Outcome.SUCCESS, first.message
        p, q = world.object_pose("box")
        world.set_object_pose("box", p + [0.05, -0.03, 0.0], q)
        first.outcome, first.message = Outcome.MISSED_GOAL, "moved"

        class Model:
            def object(self, i):
                return type("O", (), {"id": 1})()

        monkeypatch.setattr(run_mod, "load_scene_model", lambda scan: Model())
        monkeypatch.setattr("dream2real.imagination.validity.background_union", lambda model, i: bg)
        inp = RunInput([goal], [None], 1, "box", None, None)
        res = run_mod._closed_loop(pick, first, tmp_path, inp, pts, nrm, [goal])
        assert [a["outcome"] for a in res.attempts] == ["missed_goal", "success"], res.message
        assert res.attempts[0]["sighting"]["error_m"] == pytest.approx(np.hypot(0.05, 0.03), abs=0.01)
        assert res.message.startswith("second attempt") and res.outcome is Outcome.SUCCESS
        assert res.sighting["error_m"] < 0.015
        p1, _ = world.object_pose("box")
        assert np.linalg.norm(p1[:2] - (np.asarray(BOX["position"]) + [-0.05, 0.25])) < 0.015


def test_seen_through_counts_only_points_the_camera_sees_past():
    from dream2real.execution.closed_loop import seen_through
    from dream2real.scan.camera import Intrinsics

    intr = Intrinsics.from_fov(64, 48, 60.0)
    cam = np.eye(4)  # at the origin, looking along +z (OpenCV axes)
    depth = np.full((48, 64), 1.0)  # a wall 1 m away
    depth[:, :8] = 0.0  # no reading at the left edge
    front = np.array([[0.0, 0.0, 0.5], [0.05, 0.02, 0.9]])  # in front of the wall: seen past
    behind = np.array([[0.0, 0.0, 1.2], [0.01, 0.0, 0.995]])  # behind it, or within the margin
    unknown = np.array([[-0.336, 0.0, 0.5]])  # in front, but at the left edge, where nothing was read
    outside = np.array([[5.0, 0.0, 1.0], [0.0, 0.0, -1.0]])  # out of the view, behind the camera
    assert seen_through(front, depth, intr, cam) == 1.0
    assert seen_through(behind, depth, intr, cam) == 0.0
    assert seen_through(np.concatenate([front, behind]), depth, intr, cam) == 0.5
    assert seen_through(np.concatenate([unknown, outside]), depth, intr, cam) == 0.0


def test_a_sighting_reports_how_much_of_the_object_is_seen_through():
    with SimWorld(small_scene()) as world:
        pts, bg, pick, goal, _ = _slid_past_goal(world, 0.035)
        seen = look(pick, pts, bg, goal, 0.015)
        assert seen.error_m == pytest.approx(0.035, abs=0.008), seen.message
        assert seen.seen_through < 0.05 and seen.to_dict()["seen_through"] == round(seen.seen_through, 3)
