"""Regrasping through an intermediate resting pose (issue 22, part 2)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dream2real.execution import ExecutionConfig, Outcome, PickPlace
from dream2real.execution.closed_loop import Sighting
from dream2real.execution.regrasp import intermediates, regrasp, resting_rotations
from dream2real.sim.world import SimWorld
from tests.execution._exec_helpers import observed_surface, small_scene


def _box_points(extents=(0.10, 0.05, 0.03), centre=(0.3, -0.2, 0.015)) -> np.ndarray:
    g = np.stack(np.meshgrid(*[np.linspace(-0.5, 0.5, 9)] * 3, indexing="ij"), -1).reshape(-1, 3)
    g = g[np.abs(g).max(1) > 0.49]  # the surface
    return (g * extents + centre).astype(np.float64)


def _flip(points: np.ndarray, axis: str = "x") -> np.ndarray:
    """The motion turning the object over about its centroid."""
    c = points.mean(0)
    R = Rotation.from_euler(axis, 180, degrees=True).as_matrix()
    G = np.eye(4)
    G[:3, :3], G[:3, 3] = R, c - R @ c
    return G


def test_a_box_rests_on_its_six_faces_the_large_ones_likelier():
    rot = resting_rotations(_box_points())
    assert len(rot) == 6
    probs = [p for _, p in rot]
    assert probs == sorted(probs, reverse=True) and probs[0] > probs[-1]
    for R, _ in rot:
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-6) and np.isclose(np.linalg.det(R), 1.0)


def test_intermediate_poses_rest_on_the_objects_own_spot_and_lead_towards_the_goal():
    pts = _box_points()
    goal = _flip(pts)
    out = intermediates(pts, goal, lift=0.003)
    assert out
    c0, z0 = pts.mean(0), pts[:, 2].min()
    for i in out:
        q = pts @ i.motion[:3, :3].T + i.motion[:3, 3]
        assert np.isclose(q[:, 2].min(), z0 + 0.003, atol=1e-6)  # on what it stands on
        assert np.allclose(q.mean(0)[:2], c0[:2], atol=1e-6)  # on its own spot, which it leaves free
        assert np.degrees(Rotation.from_matrix(i.motion[:3, :3]).magnitude()) >= 15  # a change of pose
    turns = [i.turn_deg for i in out]
    assert turns == sorted(turns, key=lambda t: round(t / 15.0))
    assert turns[0] < 1.0  # upside down is itself a resting pose of a box: nothing left to turn after it


def test_a_box_turned_over_goes_through_an_intermediate_pose():
    pytest.importorskip("ompl")
    with SimWorld(small_scene()) as world:
        pts, nrm = observed_surface(world, "box")
        goal = _flip(pts)
        pick = PickPlace(world, ExecutionConfig())
        direct = pick.run(pts, nrm, [goal])
        assert direct.outcome is Outcome.NO_REACHABLE_GRASP  # from above, the cup would end under the box
        body = world.objects["box"].body
        pose_scan = pick.body_pose(body)
        # a perfect wrist camera: where the box really is after the first step, as a motion from its scan pose
        res = regrasp(pick, pts, nrm, [goal], lambda M: Sighting(pick.body_pose(body) @ np.linalg.inv(pose_scan),
                                                                  None, 100, 1.0, "test"))
        assert res is not None and res.regrasp is not None and res.executed, res.message
        (step,) = res.regrasp["steps"]  # one intermediate pose: two pick-and-places
        assert step["sighted"] and step["outcome"] in ("success", "missed_goal")
        assert len(res.attempts) == 2 and 45 < step["turn_left_deg"] < 135  # through a pose on its side
        # turned over; the two releases with the cup sideways (the hand's palm over the table) leave it a few
        # centimetres off, which the closed loop's second attempt (a plain move, from above) takes back
        assert res.orientation_error_deg < 10 and res.position_error_m < 0.04
        _, quat = world.object_pose("box")
        assert Rotation.from_quat(quat).as_matrix()[2, 2] < -0.95


def test_the_report_says_how_the_goal_was_reached():
    from dream2real.execution.run import report_lines

    rec = {"outcome": "success", "message": "regrasp through 1 intermediate pose (90 deg left to turn): placed at "
           "the goal", "goals_considered": 1, "goals_unreachable": 0, "goal_index": 0, "grasp": None, "planning": [],
           "position_error_m": 0.004, "orientation_error_deg": 2.0, "final_arm": "home", "success_region": None,
           "regrasp": {"steps": [{"turn_left_deg": 90.0, "outcome": "missed_goal"}], "seconds": 20.1}}
    rows = dict(report_lines(rec))
    assert rows["regrasp"] == "1 intermediate resting pose (90 deg left to turn, put down: missed_goal), 20.1 s"


def test_a_cans_round_side_is_one_way_of_resting():
    import trimesh

    can = trimesh.creation.cylinder(radius=0.033, height=0.12, sections=64)
    pts = trimesh.sample.sample_surface_even(can, 3000, seed=0)[0] + [0.3, 0.0, 0.06]
    rot = resting_rotations(pts)
    assert len(rot) == 3  # on its side (the dozens of facets of its side joined), on either end
    (R_side, p_side), *ends = rot
    assert p_side > 0.5 and all(p < p_side for _, p in ends)
    assert abs((R_side @ np.array([0.0, 0.0, 1.0]))[2]) < 0.2  # its axis lies flat


def test_a_goal_that_turns_the_object_over_is_met_only_the_right_way_up():
    from dream2real.execution.result import Measurement

    def verdict(tilt_err, goal_tilt):
        m = Measurement(np.eye(4), np.eye(4), 0.005, tilt_err, 0.0, False, tilt_error_deg=tilt_err,
                        goal_tilt_deg=goal_tilt)
        return m.verdict(0.015, 25.0)[0]

    assert verdict(180.0, 180.0) is Outcome.MISSED_GOAL  # to be upside down, left upright
    assert verdict(5.0, 180.0) is Outcome.SUCCESS
    assert verdict(90.0, 0.0) is Outcome.SUCCESS  # unknown symmetry (a ball may roll): only turned goals asked


def test_a_goal_that_only_moves_the_object_is_not_met_by_one_left_leaning():
    from dream2real.execution.result import Measurement

    def verdict(rest_tilt):
        m = Measurement(np.eye(4), np.eye(4), 0.005, 0.0, 0.0, False, rest_tilt_deg=rest_tilt)
        return m.verdict(0.015, 25.0)

    outcome, message = verdict(33.0)  # a box caught on a rim, leaning where it was to lie flat
    assert outcome is Outcome.MISSED_GOAL and "tilted 33 deg" in message
    assert verdict(10.0)[0] is Outcome.SUCCESS
    assert verdict(None)[0] is Outcome.SUCCESS  # its symmetry unknown: not asked
