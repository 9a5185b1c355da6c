"""Settings of one simulated pick-and-place (:class:`~dream2real.execution.pick_place.PickPlace`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from dream2real.utils.config import opt


@dataclass
class ExecutionConfig:
    RETIRED: ClassVar[dict[str, str]] = {"regrasp_budget_s": "regrasp_budget counts goal placements instead"}

    hand: str = opt("suction", "end effector: suction (the paper's compliant cup) or parallel-jaw (the Panda's own "
                               "two fingers, holding by friction)", flag="--hand")
    grasp_planner: str = opt("", "grasp planner back-end (default: the hand's own: suction or antipodal)",
                             flag="--grasp-planner")
    grip_force: float = 35.0  # N per finger for the parallel jaw (the Panda's hand: 70 N continuous in all)
    max_grasps: int = 20  # best-ranked grasp candidates considered
    yaws_deg: tuple[float, ...] = (0.0, 90.0, -90.0, 180.0)  # roll of the cup about the approach (free for suction)
    max_goals: int = opt(80, "goal candidates (best first, with their turns about the axis of a round object) "
                             "checked for reachability", flag="--max-goals")
    # candidates scoring below this fraction of the chosen goal's score are not executed (they do not do what was
    # asked as well: a bottle stood on its cap, a ball beside the gap rather than in it)
    min_goal_score_ratio: float = 0.5
    # an object round about an axis (a bottle, a can) is tried at this many turns about it at each goal: the same
    # goal, but the hand arrives from another side (1: only the goals as imagined)
    axis_turns: int = 12
    closed_loop: bool = opt(True, "after letting go, look with the wrist camera and, if the object is not at the "
                                  "goal, try once more from where it is", flag="--no-closed-loop")
    regrasp: bool = opt(True, "when no single grasp reaches the goal, put the object down in between in another "
                              "resting pose and take it again", flag="--no-regrasp")
    regrasp_tries: int = 6  # intermediate poses checked (both steps reachable) before giving up
    # goal placements checked for them, at most: a count, not seconds, so that a run ends the same way on a loaded
    # machine (a dev run found its intermediate pose after 2,417, 76 s here, and failed under load with 60 s)
    regrasp_budget: int = 3000
    retry_tol_m: float = 0.03  # the closed loop tries again when it sees the object further than this from the goal
    pregrasp_dist: float = 0.08  # approach this far along the normal
    # where the rigid fingertips stop relative to the surface (+ = into it); the compliant cup bridges
    # the gap (attach_dist). Pressing in would push round objects away before they are held.
    contact_offset: float = -0.002
    cup_compliance: float = 0.008  # how far the cup may be pressed into the object at the grasp (m)
    place_clearance: float = 0.003  # reach the goal this far above it rather than pressing into the support
    # then lower it in these steps until it touches (at most max_lower): released in contact, it does not fall
    # and roll (0: release at place_clearance)
    lower_step: float = 0.001
    max_lower: float = 0.02
    lift_height: float = 0.12
    preplace_height: float = 0.10
    # the held object at the pre-place is kept this far from the scene where a pre-place further back along the
    # same way in (preplace_further) gives it that: 10 cm back from a goal deep in a shelf level it still hangs
    # over the board's front edge, and the carry's joint-space line, lagging under the load, catches the edge
    preplace_clearance: float = 0.02
    preplace_further: tuple[float, ...] = (0.15, 0.2)
    ik_tol_m: float = 0.004
    ik_tol_deg: float = 3.0
    place_margin: float = 0.006  # penetration of the held object at the place pose tolerated (resting contact)
    graze_way_in: bool = True  # no goal reachable: try again letting the way in's last stretch graze (choose_grasp)
    # no grasp reachable (an object inside a shelf level or a cabinet): try again with the confined_grasps best
    # grasps on its sides facing the robot (suction patches up to side_tilt_deg from straight down), IK from
    # ik_seeds more seeds, and a lift confined_rise off the support, then lift_height out level. More grasps than
    # from above: an object's sides are more surface than its top, and most of it is where the arm cannot come
    # in (a glass standing behind a box is reached only over the box, near its rim: no such grasp was among the 20
    # best, which sit lower on its side)
    confined_picks: bool = True
    confined_grasps: int = 60
    side_tilt_deg: float = 100.0
    ik_seeds: int = 6
    ik_seed: int = 0
    confined_rise: float = 0.015
    # a grasp from above is reachable but no goal is with any, nor through an intermediate pose: try again with the
    # max_grasps best side grasps (seeded IK, the usual lift; run.py)
    side_grasps_for_goals: bool = True
    # a perceived object lacks its unseen underside, so an imagined goal can sink it into the support by about
    # that much; the place pose is raised in place_raise_step steps, up to this, until the held object is clear
    max_place_raise: float = 0.025
    place_raise_step: float = 0.003
    # after a grasp whose motion was not found in time or whose cup sealed on nothing (the arm back home, the
    # object where it was), the next best grasp is tried, at most this many times
    grasp_retries: int = 2
    plan_time_s: float = opt(3.0, "RRT-Connect time limit per query, seconds", flag="--plan-time")
    attach_dist: float = 0.005  # suction engages when the tip is this close to a surface
    suction_force: float = 60.0  # N; a heavier or badly held object sags / slips off
    slip_tol: float = 0.02  # held object drifting this far from the cup counts as slipped
    # the arm stopped this far (rad, any joint) short of a carry path's end with the held object touching the
    # scene: it met something (short of it with nothing touching, it only lags under the load)
    blocked_tol: float = 0.1
    # m kept from the scene by the held object on the carry where a plan that keeps it exists (else none is
    # kept): under the load the arm tracks the carry up to a centimetre low, onto a shelf board's front edge
    carry_clearance: float = 0.01
    max_joint_speed: float = 2.0  # rad/s while tracking a path (the Panda's limits are 2.2-2.6)
    # the path's target waits (at most max_lag_steps simulation steps at each of its points) while any joint is
    # more than this (rad) behind it; 0: the target moves on at max_joint_speed regardless
    max_lag: float = 0.03
    max_lag_steps: int = 24
    contact_speed: float = 0.3  # rad/s for the last centimetres to a contact (grasp, place)
    settle_s: float = 1.5
    # achieved-vs-goal position error counted as placed where asked: as tight as the tightest success regions
    # (1.5 cm for a ball in a pattern), so that "placed at the goal" is never said of a pose outside them
    success_tol_m: float = 0.015
    # and, for a goal that tilts the object over or onto its side, resting within this of the goal's way up
    success_tilt_deg: float = 25.0
    gif_every: int = 0  # record a frame every N physics steps (0: no GIF)
    gif_size: tuple[int, int] = (160, 120)
    time_step: float = 1.0 / 240.0

    def __post_init__(self) -> None:
        from dream2real.errors import UserError

        if self.plan_time_s <= 0 or self.max_goals < 1 or self.max_grasps < 1 or self.grasp_retries < 0:
            raise UserError("execution plan time must be > 0 s, max goals and max grasps >= 1, and grasp retries "
                            ">= 0")
