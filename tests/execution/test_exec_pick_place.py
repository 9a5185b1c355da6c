"""Full pick-and-place runs in small simulated worlds, good and bad cases."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dream2real.benchmark.judge import judge
from dream2real.execution import ExecutionConfig, ExecutionResult, Outcome, PickPlace
from dream2real.sim.world import PANDA_HOME, SimWorld
from tests.execution._exec_helpers import BOX, WALL, observed_surface, small_scene, translation

pytest.importorskip("ompl")


def run(world: SimWorld, goals, **cfg):
    pts, nrm = observed_surface(world, "box")
    return PickPlace(world, ExecutionConfig(**cfg)).run(pts, nrm, goals)


def at_home(world: SimWorld) -> bool:
    return bool(np.abs(world.robot.joints() - np.array(PANDA_HOME)).max() < 0.02)


def test_pick_and_place_on_table_reaches_goal():
    with SimWorld(small_scene()) as world:
        p0, _ = world.object_pose("box")
        res = run(world, [translation([-0.1, 0.3, 0.0])], gif_every=48, gif_size=(48, 36))
        assert res.outcome is Outcome.SUCCESS, res.message
        assert res.position_error_m < 0.02
        assert res.orientation_error_deg < 10
        p1, _ = world.object_pose("box")
        assert np.allclose(p1[:2], p0[:2] + [-0.1, 0.3], atol=0.02)
        assert res.final_arm == "home" and at_home(world)
        assert res.object_body == world.objects["box"].body  # matched by contact at the cup
        assert res.grasp["approach"][2] < -0.95  # the box's flat top, from above
        assert len(res.frames) > 3 and res.frames[0].shape == (36, 48, 3)
        assert {p["segment"] for p in res.planning} == {"home_to_pregrasp", "lift_to_preplace"}


def test_place_inside_bowl_is_in_success_region():
    with SimWorld(small_scene()) as world:
        gt = world.ground_truth()  # as scanned, before the robot moves anything
        lo, _ = world.object_aabb("bowl")
        p0, _ = world.object_pose("box")
        # the bowl's inner floor is a few mm above its base: aim the box's bottom 1.5 cm above the table
        goal = np.array([0.12, 0.12, p0[2] + 0.015])
        res = run(world, [translation(goal - p0)])
        assert res.outcome is Outcome.SUCCESS, res.message
        # the benchmark's own region (benchmark/success.py), as `dream2real execute` applies it
        region = judge("put the box inside the blue and white bowl", gt, "box", *world.object_pose("box"))
        assert region is not None and region["inside"] and region["region"] == "inside bowl", region
        assert lo[2] < 0.01
        far = judge("put the box inside the blue and white bowl", gt, "box", p0 + [0.3, 0, 0], np.array([0, 0, 0, 1.0]))
        assert far is not None and not far["inside"]


def test_goal_sunk_into_the_table_is_released_above_it():
    # a perceived object lacks its unseen underside, so an imagined goal can sink it into the support
    with SimWorld(small_scene()) as world:
        res = run(world, [translation([-0.1, 0.3, -0.012])])
        assert res.outcome is Outcome.SUCCESS, res.message
        assert 0.012 - 0.006 <= res.place_raise_m <= 0.012 + 0.003  # just clear, within the tolerated contact
        p1, _ = world.object_pose("box")
        assert abs(p1[2] - 0.02) < 0.004  # resting on the table, not inside it
        strict = run(world, [translation([0.0, 0.0, -0.012])], max_place_raise=0.0)
        assert strict.outcome is Outcome.NO_REACHABLE_GRASP


def test_unreachable_goal_candidates_are_removed():
    with SimWorld(small_scene()) as world:
        far = translation([1.2, 0.0, 0.0])  # beyond the arm's reach
        ok = translation([-0.1, 0.3, 0.0])
        res = run(world, [far, far @ translation([0, 0.1, 0]), ok])
        assert res.goals_considered == 3 and res.goals_unreachable == 2
        assert res.goal_index == 2 and res.outcome is Outcome.SUCCESS


def test_no_reachable_grasp_leaves_arm_home():
    far_box = {**BOX, "position": [0.75, 0.0]}  # 1.25 m from the base
    with SimWorld(small_scene(box=far_box)) as world:
        res = run(world, [translation([-0.5, 0.0, 0.0])])
        assert res.outcome is Outcome.NO_REACHABLE_GRASP and "reachable" in res.message
        assert at_home(world)


def _pen(cx: float, cy: float, inner: float, wall: float = 0.01, height: float = 0.07) -> list[dict]:
    """Four low walls around a square ``inner`` wide, centred at (cx, cy)."""
    off, span = 0.5 * (inner + wall), inner + 2 * wall
    sides = [((cx + off, cy), (wall, span)), ((cx - off, cy), (wall, span)),
             ((cx, cy + off), (span, wall)), ((cx, cy - off), (span, wall))]
    return [{"name": f"pen wall {k}", "description": "a low wall", "fixed": True, "position": list(xy),
             "shape": {"type": "box", "extents": [*ext, height]}} for k, (xy, ext) in enumerate(sides)]


def test_a_goal_against_a_wall_is_reached_down_a_way_that_grazes_it():
    # the box (5 cm) goes into a pen 5.6 cm wide and 7 cm tall, imagined 3.5 mm off its centre: it overlaps one
    # wall by 0.5 mm at the place (tolerated as resting contact) and all the way down past the wall
    with SimWorld(small_scene(*_pen(0.15, -0.05, 0.056))) as world:
        p0, _ = world.object_pose("box")
        goal = translation([0.15 + 0.0035 - p0[0], -0.05 - p0[1], 0.0])
        strict = run(world, [goal], graze_way_in=False)
        assert strict.outcome is Outcome.NO_REACHABLE_GRASP and not strict.way_in_grazes
        assert at_home(world)
        res = run(world, [goal])
        assert res.way_in_grazes and res.executed, res.message
        # it went in from above and was let go over the pen (a box meeting a wall's top edge can catch on it)
        assert res.grasp["approach"][2] < -0.95
        p1, _ = world.object_pose("box")
        assert abs(p1[0] - 0.15) < 0.01 and abs(p1[1] + 0.05) < 0.01, p1


def test_an_object_under_a_low_board_is_picked_from_its_side_and_backed_out():
    # a board 9 cm over a tall box: the hand and wrist do not fit under it from above, so no grasp from above is
    # reachable; the box's face toward the robot is, and the box comes out level before it rises
    tall = {**BOX, "shape": {"type": "box", "extents": [0.05, 0.05, 0.1]}}
    board = {"name": "board", "description": "a board", "fixed": True, "position": [0.06, -0.2, 0.2],
             "shape": {"type": "box", "extents": [0.3, 0.3, 0.02]}}
    with SimWorld(small_scene(board, box=tall)) as world:
        goal = translation([-0.05, 0.35, 0.0])
        strict = run(world, [goal], confined_picks=False)
        assert strict.outcome is Outcome.NO_REACHABLE_GRASP and "no grasp candidate" in strict.message
        res = run(world, [goal])
        assert res.confined_pick and res.outcome is Outcome.SUCCESS, res.message
        assert abs(res.grasp["approach"][2]) < 0.3 and res.grasp["approach"][0] > 0.5  # level, away from the robot
        p1, _ = world.object_pose("box")
        assert np.allclose(p1[:2], [-0.05, 0.15], atol=0.02)


def test_confined_picks_weigh_more_side_grasps_than_grasps_from_above():
    # an object's sides are more surface than its top: the confined search looks at more of its grasps, none from
    # behind (away from the robot)
    tall = {**BOX, "shape": {"type": "box", "extents": [0.06, 0.06, 0.12]}}
    with SimWorld(small_scene(box=tall)) as world:
        pts, nrm = observed_surface(world, "box", n=6000)
        cfg = ExecutionConfig(max_grasps=20, confined_grasps=45)
        pick = PickPlace(world, cfg)
        cands = pick.confined_candidates(pts, nrm)
        assert cfg.max_grasps < len(cands) <= cfg.confined_grasps
        base = np.asarray(pick.robot.base_position)
        for g in cands:
            out = g.position - base
            out[2] = 0.0
            assert g.approach @ out / np.linalg.norm(out) > -0.2
        assert any(abs(g.approach[2]) < 0.3 for g in cands)  # level grasps on its sides among them


def test_a_goal_no_grasp_from_above_reaches_is_reached_from_the_objects_side():
    # turning a tall box over: held from above, the hand would end pointing up; held by its face away from the
    # robot, it is turned about the hand's own axis and stays level
    from scipy.spatial.transform import Rotation

    tall = {**BOX, "shape": {"type": "box", "extents": [0.05, 0.05, 0.1]}}
    with SimWorld(small_scene(box=tall)) as world:
        p0, _ = world.object_pose("box")
        c = np.array([p0[0], p0[1], 0.05])
        G = np.eye(4)
        G[:3, :3] = Rotation.from_euler("x", 180, degrees=True).as_matrix()
        G[:3, 3] = c - G[:3, :3] @ c + [0.0, 0.12, 0.0]
        pts, nrm = observed_surface(world, "box")
        pick = PickPlace(world, ExecutionConfig())
        direct = pick.run(pts, nrm, [G])
        assert direct.outcome is Outcome.NO_REACHABLE_GRASP and direct.no_goal_reached and not direct.executed
        res = pick.run(pts, nrm, [G], side=True)  # what execute_run tries next (after an intermediate pose)
        assert res.outcome is Outcome.SUCCESS, res.message
        assert abs(res.grasp["approach"][2]) < 0.3  # from its side
        p1, q1 = world.object_pose("box")
        assert np.allclose(p1[:2], p0[:2] + [0.0, 0.12], atol=0.02)
        assert abs(Rotation.from_quat(q1).apply([0, 0, 1.0])[2] + 1.0) < 0.05  # upside down


def test_no_plan_within_time_limit():
    box = {**BOX, "position": [0.0, -0.2]}
    with SimWorld(small_scene(WALL, box=box)) as world:
        res = run(world, [translation([0.0, 0.35, 0.0])], plan_time_s=1e-5)
        assert res.outcome is Outcome.NO_PLAN and "within" in res.message
        assert at_home(world)


def test_heavy_object_slips_off_the_cup():
    heavy = {**BOX, "mass": 20.0}  # 196 N against a 60 N suction cup
    with SimWorld(small_scene(box=heavy)) as world:
        res = run(world, [translation([-0.1, 0.3, 0.0])])
        assert res.outcome is Outcome.SLIPPED
        assert res.final_arm == "home" and at_home(world)


def test_no_grasp_candidates():
    with SimWorld(small_scene()) as world:
        pts, nrm = observed_surface(world, "box")
        down = np.tile([0.0, 0.0, -1.0], (len(pts), 1))
        res = PickPlace(world, ExecutionConfig()).run(pts, down, [translation([0, 0.3, 0])])
        assert res.outcome is Outcome.NO_GRASP_CANDIDATES


def test_outcome_is_a_str_enum_and_records_hold_the_plain_string():
    assert [o.value for o in Outcome] == ["success", "missed_goal", "no_grasp_candidates", "no_reachable_grasp",
                                          "no_plan", "no_contact", "slipped", "blocked"]
    res = ExecutionResult("no_plan", "m")  # a plain string is accepted and checked
    assert res.outcome is Outcome.NO_PLAN and res.outcome == "no_plan" and f"{res.outcome}" == "no_plan"
    d = res.to_dict()
    assert type(d["outcome"]) is str and json.loads(json.dumps(d))["outcome"] == "no_plan"
    with pytest.raises(ValueError):
        ExecutionResult("exploded", "")




BALL = {"name": "ball", "description": "a red ball", "shape": {"type": "ball", "radius": 0.025},
        "position": [0.05, -0.25]}


def test_a_ball_is_lowered_until_it_rests_and_released_still():
    """A goal that hovers above the support (a coarse height grid) is not a drop: the held ball goes down until
    it rests on the table, is released there, and stays where it was put."""
    with SimWorld(small_scene(BALL)) as world:
        p0, _ = world.object_pose("ball")
        pts, nrm = observed_surface(world, "ball")
        goal = translation([-0.12, 0.3, 0.006])  # 6 mm above where it would rest
        res = PickPlace(world, ExecutionConfig()).run(pts, nrm, [goal])
        assert res.outcome is Outcome.SUCCESS, res.message
        assert 0.006 <= res.lowered_m <= 0.006 + 0.003 + 0.001  # the hover and the release clearance, to a step
        p1, _ = world.object_pose("ball")
        assert np.linalg.norm(p1[:2] - (p0[:2] + [-0.12, 0.3])) < 0.01
        assert abs(p1[2] - p0[2]) < 0.003  # resting on the table
        assert json.loads(json.dumps(res.to_dict()))["lowered_m"] == res.lowered_m


def test_parallel_jaw_picks_a_ball_and_places_it_still():
    """The Panda's own hand: open around the ball, close with its force, carry by friction alone, open at the goal."""
    with SimWorld(small_scene(BALL)) as world:
        p0, _ = world.object_pose("ball")
        pts, nrm = observed_surface(world, "ball")
        res = PickPlace(world, ExecutionConfig(hand="parallel-jaw")).run(pts, nrm, [translation([-0.12, 0.3, 0.0])])
        assert res.outcome is Outcome.SUCCESS, res.message
        assert res.grasp["width_m"] == pytest.approx(0.05, abs=0.008) and "closing" in res.grasp
        p1, _ = world.object_pose("ball")
        assert np.linalg.norm(p1[:2] - (p0[:2] + [-0.12, 0.3])) < 0.015
        fingers = world.robot.fingers()
        assert abs(fingers[0] - fingers[1]) < 0.002  # coupled: they open and close together


def test_parallel_jaw_that_closes_on_nothing_says_so():
    """The object is moved away after grasp planning: the fingers close on air, and the outcome says so."""
    with SimWorld(small_scene(BALL)) as world:
        pts, nrm = observed_surface(world, "ball")
        pick = PickPlace(world, ExecutionConfig(hand="parallel-jaw"))
        grasps = pick.grasp_candidates(pts, nrm)
        q_home = world.robot.joints()
        pick._pose0 = {b: pick.body_pose(b) for b in pick.bodies}
        choice = pick.choose_grasp(grasps, [translation([-0.12, 0.3, 0.0])], q_home)
        plan = pick.plan_motion(choice, q_home)
        world.set_object_pose("ball", [0.3, 0.3, 0.03], [0, 0, 0, 1])
        with pytest.raises(Exception) as err:
            pick.execute(choice, plan, q_home)
        assert getattr(err.value, "outcome", None) is Outcome.NO_CONTACT and "fingers caught nothing" in str(
            err.value.message)


def test_a_planner_for_another_hand_is_refused():
    from dream2real.errors import UserError

    with SimWorld(small_scene()) as world:
        pts, nrm = observed_surface(world, "box")
        with pytest.raises(UserError, match="--grasp-planner antipodal"):
            PickPlace(world, ExecutionConfig(hand="parallel-jaw", grasp_planner="suction")).run(
                pts, nrm, [translation([0, 0.3, 0])])


def _bar_after_planning(world: SimWorld, pp: PickPlace, half: list[float], centre: list[float]) -> None:
    """A fixed bar put across the carry once it is planned: something the plan could not foresee."""
    plan_motion = pp.plan_motion

    def plan_then_bar(choice, q_home):
        plan = plan_motion(choice, q_home)
        p = world.p
        shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=world.client)
        p.createMultiBody(0, shape, basePosition=centre, physicsClientId=world.client)
        return plan

    pp.plan_motion = plan_then_bar


def test_a_carry_stopped_by_the_scene_backs_off_and_is_planned_again():
    with SimWorld(small_scene()) as world:
        pp = PickPlace(world, ExecutionConfig())
        _bar_after_planning(world, pp, [0.06, 0.02, 0.02], [-0.05, -0.05, 0.16])
        pts, nrm = observed_surface(world, "box")
        res = pp.run(pts, nrm, [translation([-0.1, 0.3, 0.0])])
        assert res.outcome is Outcome.SUCCESS, res.message
        again = [p for p in res.planning if p["segment"] == "carry_again"]
        assert again and again[0]["waypoints"] >= 2 and "stopped" in again[0]["why"]
        assert res.position_error_m < 0.02 and at_home(world)


def test_a_carry_that_cannot_get_past_is_reported_blocked():
    # with no second plan allowed (no time), the object stopped on its way is released and said to be
    with SimWorld(small_scene()) as world:
        pp = PickPlace(world, ExecutionConfig())
        _bar_after_planning(world, pp, [0.06, 0.02, 0.02], [-0.05, -0.05, 0.16])
        plan = pp.plan_motion

        def no_second_plan(choice, q_home):
            out = plan(choice, q_home)
            pp.cfg.plan_time_s = 1e-5
            return out

        pp.plan_motion = no_second_plan
        pts, nrm = observed_surface(world, "box")
        res = pp.run(pts, nrm, [translation([-0.1, 0.3, 0.0])])
        assert res.outcome is Outcome.BLOCKED and "stopped by the scene" in res.message, res.message
        assert res.executed  # it was moved and let go: where it lies is measured


def test_a_grasp_without_a_motion_in_time_gives_way_to_the_next():
    """The first grasp's motion is not found in time: the next best grasp is planned and the box still placed."""
    from dream2real.execution.result import StepFailed

    with SimWorld(small_scene()) as world:
        pts, nrm = observed_surface(world, "box")
        pp = PickPlace(world, ExecutionConfig())
        plan_motion, chosen = pp.plan_motion, []

        def fail_first(choice, q_home):
            chosen.append((id(choice.grasp), choice.yaw))
            if len(chosen) == 1:
                raise StepFailed(Outcome.NO_PLAN, "no collision-free motion lift -> pre-place within 3.0 s (timeout)")
            return plan_motion(choice, q_home)

        pp.plan_motion = fail_first
        res = pp.run(pts, nrm, [translation([-0.1, 0.3, 0.0])])
        assert res.outcome is Outcome.SUCCESS, res.message
        assert len(chosen) == 2 and chosen[0] != chosen[1]  # another grasp, not the same one again
        assert "grasp 2, after grasp 1: no collision-free motion" in res.message
        assert res.grasps_given_up == ["grasp 1: no collision-free motion lift -> pre-place within 3.0 s (timeout)"]
        assert json.loads(json.dumps(res.to_dict()))["grasps_given_up"] == res.grasps_given_up


def test_grasp_retries_are_bounded_and_say_what_each_met():
    from dream2real.execution.result import StepFailed

    with SimWorld(small_scene()) as world:
        pts, nrm = observed_surface(world, "box")
        pp = PickPlace(world, ExecutionConfig(grasp_retries=1))
        calls = []

        def never(choice, q_home):
            calls.append(choice)
            raise StepFailed(Outcome.NO_PLAN, f"no motion {len(calls)}")

        pp.plan_motion = never
        res = pp.run(pts, nrm, [translation([-0.1, 0.3, 0.0])])
        assert res.outcome is Outcome.NO_PLAN and len(calls) == 2
        assert res.message == "grasp 1: no motion 1; grasp 2: no motion 2"
        assert at_home(world)


def test_a_preplace_that_leaves_the_object_over_an_edge_moves_further_back():
    # a goal on a low platform, come in to horizontally from the robot's side (as into a shelf level): 10 cm back
    # the box still hangs just above the platform's front edge, where a carry lagging under the load catches it
    platform = {"name": "platform", "description": "a low platform", "fixed": True,
                "shape": {"type": "box", "extents": [0.2, 0.2, 0.04]}, "position": [0.12, 0.05]}
    with SimWorld(small_scene(platform)) as world:
        pp = PickPlace(world, ExecutionConfig())
        pp._free_directions = lambda T: [np.array([-1.0, 0.0, 0.0])]  # towards the robot's base only
        plan_motion, seen = pp.plan_motion, []
        pp.plan_motion = lambda choice, q: (seen.append(choice), plan_motion(choice, q))[1]
        pts, nrm = observed_surface(world, "box")
        p0, _ = world.object_pose("box")
        res = pp.run(pts, nrm, [translation(np.array([0.1, 0.05, 0.062]) - p0)])
        assert res.outcome is Outcome.SUCCESS, res.message
        back = seen[0].T_preplace[:3, 3] - seen[0].T_place[:3, 3]
        assert back[0] < -0.149  # 15 or 20 cm back (preplace_further), not 10
        lo, _ = world.object_aabb("platform")
        # there the box (5 cm wide, grasped at its top's centre) is clear of the platform's front face
        assert seen[0].T_preplace[0, 3] + 0.025 < lo[0] - 0.02
