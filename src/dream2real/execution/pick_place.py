"""Pick and place with the simulated Panda: a suction cup, as the paper's robot did, or its own two fingers.

:meth:`PickPlace.run` is a sequence of steps, each returning a dataclass of :mod:`.result`:

1. :meth:`~PickPlace.grasp_candidates` and :meth:`~PickPlace.choose_grasp` -> :class:`GraspChoice`:
   grasps of the hand (:mod:`.hands`) on the perceived surface, IK for pre-grasp, grasp, lift, pre-place and place
   (goal candidates unreachable with the chosen grasp are dropped);
2. :meth:`~PickPlace.plan_motion` -> :class:`MotionPlan`: RRT-Connect between them, before moving;
3. :meth:`~PickPlace.execute` -> :class:`ExecutionTrace`: the motion under physics with position control;
4. :meth:`~PickPlace.measure` -> :class:`Measurement`: the object's pose at rest against the goal.

A step that cannot be done raises :class:`StepFailed` with its :class:`Outcome`. Every loop is bounded
in steps or time, so a bad case ends with an outcome, never a hang, and the arm is left above the scene
or at home.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, NoReturn

import numpy as np
from scipy.spatial.transform import Rotation

from dream2real.errors import UserError
from dream2real.execution.config import ExecutionConfig
from dream2real.execution.grasp import GRASP_PLANNERS, GraspCandidate, GraspPlanner, SuctionGraspPlanner
from dream2real.execution.hands import FINGER_LINKS, HANDS, shift
from dream2real.execution.planning import CollisionChecker, Held, PlanResult, interpolate, plan_rrt_connect
from dream2real.execution.result import (
    ExecutionResult,
    ExecutionTrace,
    GraspChoice,
    Measurement,
    MotionPlan,
    Outcome,
    StepFailed,
    pose_dict,
    pose_error,
    up_angle,
)
from dream2real.execution.symmetry import Symmetry, way_up_error
from dream2real.execution.views import overview_camera, render_rgb

if TYPE_CHECKING:
    from dream2real.sim.world import SimWorld

ARM_FORCES = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)  # the Panda's joint torque limits (N m)


@contextmanager
def _timed(timings: dict[str, float], key: str) -> Iterator[None]:
    """Add the wall time of a step to ``key``, also when it fails (the report shows where time went; a step done
    again for another grasp counts twice)."""
    t0 = time.perf_counter()
    try:
        yield
    finally:
        timings[key] = timings.get(key, 0.0) + time.perf_counter() - t0


@dataclass
class _GraspPlan:
    """One grasp and cup roll that is reachable and collision-free up to the lift (before any goal)."""

    grasp: GraspCandidate
    yaw: float
    body: int
    T_pregrasp: np.ndarray
    T_grasp: np.ndarray
    T_press: np.ndarray
    T_lift: np.ndarray
    q_pre: np.ndarray
    q_grasp: np.ndarray
    q_lift: np.ndarray
    tool_to_object: np.ndarray
    # a pick out of a confined place: first up off the support by this pose, then the lift backs out level
    T_rise: np.ndarray | None = None
    q_rise: np.ndarray | None = None


@dataclass
class _Placement:
    """Pre-place and place for one goal with one grasp."""

    T_preplace: np.ndarray
    T_place: np.ndarray  # raised by ``raise_m`` above the goal
    q_preplace: np.ndarray
    q_place: np.ndarray
    raise_m: float


TOOL_PATH_EVERY = 8  # simulation steps between two recorded tool positions (a few hundred per run)


class _NoGoalReached(StepFailed):
    """A grasp is reachable, but no goal with it."""


class _NoGraspReached(StepFailed):
    """No grasp candidate is reachable."""


class PickPlace:
    """Runs one pick-and-place in a :class:`SimWorld` (with its robot)."""

    def __init__(self, world: SimWorld, cfg: ExecutionConfig | None = None) -> None:
        if world.robot is None:
            raise ValueError("execution needs a world with the robot loaded")
        self.world = world
        self.robot = world.robot
        self.p = world.p
        self.cid = world.client
        self.cfg = cfg or ExecutionConfig()
        self.hand = HANDS.create(self.cfg.hand)
        self.frames: list[np.ndarray] = []
        self.tool_path: list[list[float]] = []  # the tool point every TOOL_PATH_EVERY steps (world, m), for viewers
        self._steps = 0
        self.placements_checked = 0  # goal placements checked (a deterministic measure of reachability work)
        self._constraint: int | None = None
        self._cam = None
        self._graze = False  # the way in's last stretch may graze as deep as the place pose (choose_grasp)
        self._confined = False  # picking out of a confined place (run): side grasps, seeded IK, a level lift
        self._side = False  # side grasps for goals no grasp from above reaches (run): seeded IK
        self._pose0: dict[int, np.ndarray] = {}  # every body's pose at the start: checks move bodies, this restores
        # every body but the arm: the table, the floor and the scene's objects
        self.bodies = [b for b in range(self.p.getNumBodies(physicsClientId=self.cid))
                       if self.p.getBodyUniqueId(b, physicsClientId=self.cid) != self.robot.body]
        # the arm starts with its fingers closed (the suction cup; the jaw opens them on the way to a grasp)
        self.robot.set_fingers(0.0)
        self.home_joints = self.robot.joints()  # where the arm starts (and returns to)
        self.finger_target, self.finger_force = 0.0, 20.0
        self._q_cmd: np.ndarray | None = None  # the arm's last commanded joints
        self.cup_offset = self._measure_cup_offset()
        # where every body was when the executor started (the scan's poses): goals are motions from there
        self.scan_poses = {b: self.body_pose(b) for b in self.bodies}
        # the held object's perceived symmetry (run.py sets it): the verdict then asks every goal which way up the
        # object rests, up to it; unknown (None), only goals that turn the object are asked
        self.symmetry: Symmetry | None = None

    def _measure_cup_offset(self) -> float:
        """How far the closed fingertips reach beyond the tool point, along the tool's z (m)."""
        T = self.robot.tool_pose()
        z, o = T[:3, 2], T[:3, 3]
        hit = self.p.rayTest((o + 0.05 * z).tolist(), o.tolist(), physicsClientId=self.cid)[0]
        if hit[0] != self.robot.body or hit[1] not in FINGER_LINKS:
            return 0.0
        return float(np.dot(np.array(hit[3]) - o, z))

    # ------------------------------------------------------------------ the whole task
    def run(self, points: np.ndarray, normals: np.ndarray, goals: list[np.ndarray],
            side: bool = False) -> ExecutionResult:
        """Pick the object seen as ``points``/``normals`` and place it by the best reachable goal motion.
        ``side``: with its side grasps only (:meth:`side_candidates`), for goals no grasp from above reaches."""
        cfg = self.cfg
        t_all = time.perf_counter()
        q_home = self.robot.joints()
        self._pose0 = {b: self.body_pose(b) for b in self.bodies}
        if cfg.gif_every:
            self._record()
        goals = [np.asarray(G, float) for G in goals[: cfg.max_goals]]
        timings: dict[str, float] = {}
        grasps: list[GraspCandidate] = []
        choice: GraspChoice | None = None
        plan: MotionPlan | None = None
        trace: ExecutionTrace | None = None
        measurement: Measurement | None = None
        no_goal = False
        tried: set[tuple[int, float]] = set()  # (grasp index, yaw) of the choices given up
        retries: list[str] = []  # why each was given up
        last: StepFailed | None = None  # how the last grasp given up ended
        try:
            with _timed(timings, "grasp_candidates_s"):
                grasps = self.side_candidates(points, normals) if side else self.grasp_candidates(points, normals)
            if not grasps:
                raise StepFailed(Outcome.NO_GRASP_CANDIDATES, "no grasp candidate on the object's sides")
            self._confined = False
            self._side = side
            while True:
                try:
                    with _timed(timings, "reachability_s"):
                        try:
                            choice = self.choose_grasp(grasps, goals, q_home, exclude=frozenset(tried))
                        except _NoGraspReached:
                            if not cfg.confined_picks or self._confined or self._side or tried:
                                raise
                            # no grasp is reachable from above: the object is in a confined place (a shelf
                            # level, a cabinet); again with grasps from its sides, facing the robot
                            self._confined = True
                            grasps = self.confined_candidates(points, normals)
                            try:
                                choice = self.choose_grasp(grasps, goals, q_home)
                            except _NoGraspReached:
                                raise StepFailed(Outcome.NO_REACHABLE_GRASP, "no grasp candidate is reachable by "
                                                 "the arm, from above or from the object's sides") from None
                except StepFailed as failed:
                    if last is None:
                        raise
                    # no other grasp reaches a goal: the run ends as the last grasp tried ended
                    raise StepFailed(last.outcome, f"{'; '.join(retries)}; no other grasp reaches a goal",
                                     last.partial) from failed
                plan = trace = None
                try:
                    with _timed(timings, "planning_s"):
                        plan = self.plan_motion(choice, q_home)
                    with _timed(timings, "execution_s"):
                        trace = self.execute(choice, plan, q_home)
                    break
                except StepFailed as failed:
                    # no motion found in time, or a cup that sealed on nothing: the arm is home and the object
                    # where it was, so the next best grasp is worth a try (a bounded number of times)
                    if failed.outcome not in (Outcome.NO_PLAN, Outcome.NO_CONTACT) or len(tried) >= cfg.grasp_retries:
                        if retries:
                            failed.message = f"{'; '.join(retries)}; grasp {len(tried) + 1}: {failed.message}"
                        raise
                    last = failed
                    # (the choice's grasp may be a variant of a candidate: the same contact and approach)
                    tried.add((next(i for i, c in enumerate(grasps) if np.array_equal(c.position, choice.grasp.position)
                                    and np.array_equal(c.approach, choice.grasp.approach)), choice.yaw))
                    retries.append(f"grasp {len(tried)}: {failed.message}")
                    self.robot.set_joints(q_home)
            timings["sim_steps"] = float(trace.sim_steps)
            measurement = self.measure(choice, trace)
            outcome, message = measurement.verdict(cfg.success_tol_m, cfg.success_tilt_deg)
            if retries:
                message = f"{message} (grasp {len(tried) + 1}, after {'; '.join(retries)})"
        except StepFailed as failed:
            outcome, message = failed.outcome, failed.message
            no_goal = isinstance(failed, _NoGoalReached)
            if isinstance(failed.partial, MotionPlan):
                plan = failed.partial
            elif isinstance(failed.partial, ExecutionTrace):
                trace = failed.partial
        self._confined = self._side = False
        timings["total_s"] = time.perf_counter() - t_all
        if cfg.gif_every:
            self._record()
        result = ExecutionResult.from_steps(
            outcome, message, goals_considered=len(goals), grasps_considered=len(grasps), choice=choice, plan=plan,
            trace=trace, measurement=measurement, timings={k: round(v, 4) for k, v in timings.items()},
            frames=self.frames, tool_path=self.tool_path)
        result.grasps_given_up = retries
        result.no_goal_reached = no_goal
        return result

    # ------------------------------------------------------------------ step 1: grasp choice
    def confined_candidates(self, points: np.ndarray, normals: np.ndarray) -> list[GraspCandidate]:
        """Grasps for an object no grasp from above reaches: the planner's candidates with its sides allowed
        (a suction cup sealing on a side face, approached level), ranked by quality plus how squarely they face
        away from the robot (a shelf opens toward the arm)."""
        cfg = self.cfg
        planner = self._planner()
        if isinstance(planner, SuctionGraspPlanner):
            planner = SuctionGraspPlanner(replace(planner.cfg, max_tilt_deg=cfg.side_tilt_deg,
                                                  top_k=10 * cfg.max_grasps, max_samples=4 * planner.cfg.max_samples))
        base = np.asarray(self.robot.base_position, float)

        def facing(g: GraspCandidate) -> float:
            out = g.position - base
            out[2] = 0.0
            return float(g.approach @ out / max(float(np.linalg.norm(out)), 1e-9))

        # from above (a top grasp that fits under the next board, whose lift must back out level) or from the
        # robot's side; never from behind
        cands = [g for g in planner.candidates(points, normals) if facing(g) > -0.2]
        cands.sort(key=lambda g: -(g.quality + 0.5 * facing(g)))
        return cands[: cfg.confined_grasps]

    def side_candidates(self, points: np.ndarray, normals: np.ndarray) -> list[GraspCandidate]:
        """The confined picks' candidates that are not from above (steeper than the planner's own): the
        ``max_grasps`` best of them (none for a planner without a tilt limit: its grasps were all tried)."""
        planner = self._planner()
        if not isinstance(planner, SuctionGraspPlanner):
            return []
        steep = np.cos(np.deg2rad(planner.cfg.max_tilt_deg))
        return [g for g in self.confined_candidates(points, normals)
                if -g.approach[2] / np.linalg.norm(g.approach) < steep][: self.cfg.max_grasps]

    def _planner(self) -> GraspPlanner:
        name = self.cfg.grasp_planner or self.hand.planner
        return GRASP_PLANNERS.create(name)

    def grasp_candidates(self, points: np.ndarray, normals: np.ndarray) -> list[GraspCandidate]:
        """The best-ranked grasps of the configured planner on the perceived surface."""
        name = self.cfg.grasp_planner or self.hand.planner
        planner = self._planner()
        if getattr(planner, "hand", self.cfg.hand) != self.cfg.hand:
            raise UserError(f"grasp planner {name!r} proposes grasps for the {planner.hand} hand, not "
                            f"{self.cfg.hand}; pass --grasp-planner {self.hand.planner} (the hand's own, "
                            "also used when none is set)")
        grasps = planner.candidates(points, normals)[: self.cfg.max_grasps]
        if not grasps:
            why = {"suction": "no flat, upward-facing patch", "antipodal": "no two surface points facing away from "
                   "each other within the fingers' opening"}.get(name, "none proposed")
            raise StepFailed(Outcome.NO_GRASP_CANDIDATES, f"no {name} grasp candidate on the object's observed "
                                                          f"surface ({why})")
        return grasps

    def choose_grasp(self, grasps: list[GraspCandidate], goals: list[np.ndarray], q_home: np.ndarray,
                     exclude: frozenset[tuple[int, float]] = frozenset()) -> GraspChoice:
        """The grasp that reaches the best-ranked goal; the goals it cannot reach are dropped and counted.
        ``exclude``: (index in ``grasps``, yaw) of grasps already given up.

        When a grasp is reachable but no goal is, the goals are tried again with a way in on which the held
        object may touch what it touches at the place pose as deeply as the place pose may (``place_margin``):
        a box turned to fit another box's diagonal overlaps the simulated rim by 4 mm on its way down as at the
        place, and slides in. Only then, so every goal reached without it is reached as before."""
        try:
            return self._choose_grasp(grasps, goals, q_home, exclude)
        except _NoGoalReached as failed:
            if not self.cfg.graze_way_in:
                raise
            self._graze = True
            try:
                choice = self._choose_grasp(grasps, goals, q_home, exclude)
            except StepFailed:
                raise failed from None
            finally:
                self._graze = False
            choice.grazing = True
            return choice

    def _choose_grasp(self, grasps: list[GraspCandidate], goals: list[np.ndarray], q_home: np.ndarray,
                      exclude: frozenset[tuple[int, float]]) -> GraspChoice:
        best: tuple[int, _GraspPlan] | None = None
        any_grasp = False
        for (i, g), yaw in itertools.product(enumerate(grasps), self.hand.yaws(self)):
            if (i, float(yaw)) in exclude:
                continue
            gp = self._grasp_plan(g, float(yaw), q_home)
            if gp is None:
                continue
            any_grasp = True
            # a later grasp only counts if it reaches a better-ranked goal than the best so far
            for k in range(best[0] if best else len(goals)):
                if self._placement(gp, goals[k], gp.q_lift) is not None:
                    best = (k, gp)
                    break
            if best and best[0] == 0:
                break
        self.robot.set_joints(q_home)
        if best is None:
            if not any_grasp:
                raise _NoGraspReached(Outcome.NO_REACHABLE_GRASP, "no grasp candidate is reachable by the arm")
            raise _NoGoalReached(Outcome.NO_REACHABLE_GRASP,
                                 f"none of the {len(goals)} goal candidates is reachable with any reachable grasp")
        k_best, gp = best
        # every goal with the chosen grasp, for the full count of what it cannot reach
        reachable = {k: pl for k, G in enumerate(goals) if (pl := self._placement(gp, G, gp.q_lift)) is not None}
        self.robot.set_joints(q_home)
        pl = reachable[k_best]
        return GraspChoice(
            grasp=gp.grasp, yaw=gp.yaw, body=gp.body, tool_to_object=gp.tool_to_object, goal_index=k_best,
            goal_pose=goals[k_best] @ self._pose0[gp.body], goals_unreachable=len(goals) - len(reachable),
            place_raise_m=pl.raise_m, T_pregrasp=gp.T_pregrasp, T_grasp=gp.T_grasp, T_press=gp.T_press,
            T_lift=gp.T_lift, T_preplace=pl.T_preplace, T_place=pl.T_place, q_pregrasp=gp.q_pre,
            q_grasp=gp.q_grasp, q_lift=gp.q_lift, q_preplace=pl.q_preplace, q_place=pl.q_place,
            T_rise=gp.T_rise, q_rise=gp.q_rise)

    def _ik(self, T: np.ndarray, rest: np.ndarray) -> np.ndarray | None:
        q, dp, dr = self.robot.solve_ik(T, rest=tuple(rest))
        return q if dp <= self.cfg.ik_tol_m and dr <= self.cfg.ik_tol_deg else None

    def _ik_free(self, T: np.ndarray, rest: np.ndarray, checker: CollisionChecker) -> np.ndarray | None:
        """An IK solution of ``T`` that ``checker`` passes: from ``rest``, then (confined picks) from the arm
        turned toward the target and from ``ik_seeds`` fixed random configurations. PyBullet's IK follows one
        branch from its seed: reaching level into a shelf, that branch's elbow is often the one in the board."""
        seeds = [np.asarray(rest, float)]
        if self._confined or self._side:
            toward = np.asarray(self.home_joints, float).copy()
            d = T[:3, 3] - np.asarray(self.robot.base_position, float)
            toward[0] = np.arctan2(d[1], d[0])
            lo, hi = np.array(self.robot.lower), np.array(self.robot.upper)
            rng = np.random.default_rng(self.cfg.ik_seed)  # the same seeds every time: deterministic plans
            seeds += [toward, *(lo + (hi - lo) * rng.random(7) for _ in range(self.cfg.ik_seeds))]
        for seed in seeds:
            q = self._ik(T, seed)
            if q is not None and checker.valid(q):
                return q
        return None

    def _body_at(self, grasp: GraspCandidate) -> tuple[int, float] | None:
        """The body the cup would touch: cast a ray along the approach through the grasp point."""
        a = grasp.approach / np.linalg.norm(grasp.approach)
        start = grasp.position - 0.05 * a
        hit = self.p.rayTest(start.tolist(), (grasp.position + 0.02 * a).tolist(), physicsClientId=self.cid)[0]
        if hit[0] < 0 or hit[0] == self.robot.body:
            return None
        return hit[0], float(np.linalg.norm(np.array(hit[3]) - grasp.position))

    def body_pose(self, body: int) -> np.ndarray:
        pos, quat = self.p.getBasePositionAndOrientation(body, physicsClientId=self.cid)
        T = np.eye(4)
        T[:3, :3] = Rotation.from_quat(quat).as_matrix()
        T[:3, 3] = pos
        return T

    def _reset_body(self, body: int) -> None:
        """Put a body back where it was at the start (collision checks with a held object move it)."""
        self.p.resetBasePositionAndOrientation(body, *self._pos_quat(self._pose0[body]), physicsClientId=self.cid)

    @staticmethod
    def _pos_quat(T: np.ndarray) -> tuple[list[float], list[float]]:
        return T[:3, 3].tolist(), Rotation.from_matrix(T[:3, :3]).as_quat().tolist()

    def _grasp_plan(self, g: GraspCandidate, yaw: float, q_home: np.ndarray) -> _GraspPlan | None:
        self.robot.set_joints(q_home)  # the ray test below must not hit the arm left over the object
        found = self._body_at(g)
        # the perceived surface point has no simulated surface under it (a jaw grasp's centre is inside the object:
        # its surface is hit before, at most the opening away)
        if found is None or found[1] > (0.01 if g.width is None else max(0.01, g.width)):
            return None
        body = found[0]
        if body in (self.world._table, self.world._floor):
            return None
        # the hand's alternatives, best first: where it holds (its tool poses), then how it opens for that
        for T_grasp, T_press in self.hand.tool_poses(self, g, yaw):
            for gv in self.hand.variants(g):
                gp = self._grasp_plan_at(gv, yaw, body, T_grasp, T_press, q_home)
                if gp is not None:
                    return gp
        return None

    def _grasp_plan_at(self, g: GraspCandidate, yaw: float, body: int, T_grasp: np.ndarray, T_press: np.ndarray,
                       q_home: np.ndarray) -> _GraspPlan | None:
        cfg = self.cfg
        a = g.approach / np.linalg.norm(g.approach)
        T_pregrasp = shift(T_grasp, -cfg.pregrasp_dist * a)
        T_rise = q_rise = None
        if self._confined:
            # off the support, then back out level: toward where the cup came from, or toward the robot when it
            # came from above (a shelf's next board is closer than a lift's height)
            back = -a.copy()
            back[2] = 0.0
            if np.linalg.norm(back) < 0.3:
                back = np.asarray(self.robot.base_position, float) - T_grasp[:3, 3]
                back[2] = 0.0
            T_rise = shift(T_grasp, np.array([0.0, 0.0, cfg.confined_rise]))
            T_lift = shift(T_rise, cfg.lift_height * back / max(float(np.linalg.norm(back)), 1e-9))
        else:
            T_lift = shift(T_grasp, np.array([0, 0, cfg.lift_height]))
        approach = CollisionChecker(self.world, fingers=self.hand.opening(g, False))
        q_pre = self._ik_free(T_pregrasp, q_home, approach)
        if q_pre is None:
            return None
        q_grasp = self._ik(T_press, q_pre)
        if q_grasp is None:
            return None
        if T_rise is not None:
            q_rise = self._ik(T_rise, q_grasp)
            if q_rise is None:
                return None
        q_lift = self._ik(T_lift, q_grasp if q_rise is None else q_rise)
        if q_lift is None:
            return None
        tool_to_object = np.linalg.inv(T_grasp) @ self.body_pose(body)
        if not self.hand.grasp_free(self, q_grasp, g, body):
            return None
        # the way in is the straight tool line: free up to the last centimetre (the grasp's own check)
        way = self.straight(q_pre, T_pregrasp, T_press, kept=False)
        if way is None or not all(approach.valid(q) for q in way[1:-2]):
            return None
        carry = CollisionChecker(self.world, held=Held(body, tool_to_object), fingers=self.hand.opening(g, True))
        ok = carry.valid(q_lift)
        if ok and T_rise is not None:
            # the level way out, as a straight tool line with the object held, must be free
            out = self.straight(q_rise, T_rise, T_lift, kept=False)
            ok = out is not None and all(carry.valid(q) for q in out[1:])
        self._reset_body(body)
        if not ok:
            return None
        return _GraspPlan(g, yaw, body, T_pregrasp, T_grasp, T_press, T_lift, q_pre, q_grasp, q_lift, tool_to_object,
                          T_rise, q_rise)

    def _placement(self, gp: _GraspPlan, G: np.ndarray, q_seed: np.ndarray) -> _Placement | None:
        """Pre-place and place for goal ``G`` with grasp ``gp``, the place pose raised as far as the held
        object needs to clear the scene (None: unreachable)."""
        self.placements_checked += 1
        T_place = G @ gp.T_grasp  # the object moves by G, and the cup with it
        for back in self._free_directions(T_place):
            pl = self._placement_from(gp, T_place, back, q_seed)
            if pl is not None:
                return pl
        # an imagined goal can float up to a centimetre above its support (execution lowers it until it rests):
        # under a shelf's next board that centimetre can be all the headroom there is, so try it lowered to rest
        drop = self._rest_drop(gp.body, G)
        if drop < 0.002:
            return None
        T_low = shift(T_place, np.array([0.0, 0.0, -drop]))
        for back in self._free_directions(T_low):
            pl = self._placement_from(gp, T_low, back, q_seed, -drop)
            if pl is not None:
                return pl
        return None

    def _rest_drop(self, body: int, G: np.ndarray) -> float:
        """How far the object at goal ``G`` goes down before it rests on something under it (at most
        ``max_lower``), less a millimetre: the object alone, moved there (no arm, no IK)."""
        cfg = self.cfg
        T = G @ self._pose0[body]
        drop = 0.0
        try:
            for k in range(1, int(round(cfg.max_lower / 0.002)) + 1):
                pos, quat = self._pos_quat(shift(T, np.array([0.0, 0.0, -0.002 * k])))
                self.p.resetBasePositionAndOrientation(body, pos, quat, physicsClientId=self.cid)
                self.p.performCollisionDetection(physicsClientId=self.cid)
                if self._resting(body, depth=0.001):
                    break
                drop = 0.002 * k
        finally:
            self._reset_body(body)
        return max(0.0, drop - 0.001)

    def _free_directions(self, T_place: np.ndarray) -> list[np.ndarray]:
        """Directions (unit, world) to come in from and leave along at a goal, most natural first: from above;
        back along the cup's approach (a grasp turned sideways with the object, e.g. a lying bottle stood up);
        horizontally from the robot's side (into a shelf level, whose upper board closes the way from above)."""
        up = np.array([0.0, 0.0, 1.0])
        dirs = [up, -T_place[:3, 2]]
        side = np.asarray(self.robot.base_position, float) - T_place[:3, 3]
        side[2] = 0.0
        if np.linalg.norm(side) > 1e-6:
            dirs.append(side / np.linalg.norm(side))
        out: list[np.ndarray] = []
        for d in dirs:
            d = d / np.linalg.norm(d)
            if all(float(d @ e) < 0.9 for e in out):  # distinct ways in only
                out.append(d)
        return out

    def _placement_from(self, gp: _GraspPlan, T_place: np.ndarray, back: np.ndarray,
                        q_seed: np.ndarray, base_dz: float = 0.0) -> _Placement | None:
        """Pre-place ``preplace_height`` back from ``T_place`` along ``back`` (further back where the held object
        would be within ``preplace_clearance`` of the scene there and is not further back), then the place."""
        cfg = self.cfg
        held = Held(gp.body, gp.tool_to_object)
        try:
            fingers = self.hand.opening(gp.grasp, True)
            free = CollisionChecker(self.world, held=held, fingers=fingers)
            clear = CollisionChecker(self.world, held=held, held_clearance=cfg.preplace_clearance, fingers=fingers)
            T_pp = shift(T_place, cfg.preplace_height * back)
            q_pp = self._ik_free(T_pp, q_seed, free)
            if q_pp is None:
                return None
            if cfg.preplace_clearance > 0 and not clear.valid(q_pp):
                for dist in cfg.preplace_further:
                    T_far = shift(T_place, dist * back)
                    q_far = self._ik(T_far, q_seed)
                    if q_far is not None and clear.valid(q_far):
                        pl = self._place_from(gp, T_place, T_far, q_far, free, fingers, base_dz)
                        if pl is not None:
                            return pl
            return self._place_from(gp, T_place, T_pp, q_pp, free, fingers, base_dz)
        finally:
            self._reset_body(gp.body)

    def _place_from(self, gp: _GraspPlan, T_place: np.ndarray, T_preplace: np.ndarray, q_pp: np.ndarray,
                    free: CollisionChecker, fingers: float | None, base_dz: float) -> _Placement | None:
        """The place pose reached on the straight tool line from a reachable pre-place, raised as far as the
        held object needs to clear the scene (None: not within ``max_place_raise``)."""
        cfg = self.cfg
        checker = CollisionChecker(self.world, held=free.held, margin=cfg.place_margin, fingers=fingers)
        n_raise = int(np.floor(cfg.max_place_raise / cfg.place_raise_step + 1e-9)) if cfg.place_raise_step else 0
        q_prev = q_pp
        for i in range(n_raise + 1):
            dz = i * cfg.place_raise_step
            T_raised = shift(T_place, np.array([0, 0, dz]))
            q_place = self._ik(T_raised, q_prev)
            if q_place is None:
                return None
            # the way in is the straight tool line: its inner points must be free too
            if checker.valid(q_place):
                way = self.straight(q_pp, T_preplace, T_raised, kept=False)
                # grazing (choose_grasp): on the way in the held object may touch what it rests against at the
                # place as deeply as it does there (sliding down a wall it overlaps); the arm stays clear
                along = replace(free, graze=checker.held_touches(q_place), graze_margin=cfg.place_margin) \
                    if self._graze else free
                if way is not None and np.abs(way[-1] - q_place).max() <= 0.3 and \
                        all(along.valid(q) for q in way[1:-1]):
                    return _Placement(T_preplace, T_raised, q_pp, q_place, base_dz + dz)
            q_prev = q_place  # the next, higher pose starts from this solution
        return None

    # ------------------------------------------------------------------ step 2: motion planning
    def plan_motion(self, choice: GraspChoice, q_home: np.ndarray) -> MotionPlan:
        """Plan every free-space segment before moving, so that "no plan" leaves the arm at home."""
        cfg = self.cfg
        hand = self.hand
        p1 = plan_rrt_connect(CollisionChecker(self.world, fingers=hand.opening(choice.grasp, False)), q_home,
                              choice.q_pregrasp, cfg.plan_time_s)
        p2 = self._plan_carry(Held(choice.body, choice.tool_to_object), hand.opening(choice.grasp, True),
                              choice.q_lift, choice.q_preplace)
        self.robot.set_fingers(0.0)
        self._reset_body(choice.body)
        self.robot.set_joints(q_home)
        plan = MotionPlan(p1, p2)
        failed = plan.failed()
        if failed is not None:
            name, pr = failed
            bad = {"home_to_pregrasp": "home -> pre-grasp", "lift_to_preplace": "lift -> pre-place"}[name]
            raise StepFailed(Outcome.NO_PLAN,
                             f"no collision-free motion {bad} within {cfg.plan_time_s:.1f} s ({pr.status})", plan)
        return plan

    def _plan_carry(self, held: Held, fingers: float | None, q_from: np.ndarray, q_to: np.ndarray) -> PlanResult:
        """A carry with the held object kept ``carry_clearance`` from the scene where such a way is found in
        time, else one where it may touch it."""
        pr = None
        for clearance in (self.cfg.carry_clearance, 0.0):
            pr = plan_rrt_connect(CollisionChecker(self.world, held=held, held_clearance=clearance, fingers=fingers),
                                  q_from, q_to, self.cfg.plan_time_s)
            if pr.path is not None:
                break
        assert pr is not None
        return pr

    # ------------------------------------------------------------------ step 3: execution under physics
    def execute(self, choice: GraspChoice, plan: MotionPlan, q_home: np.ndarray) -> ExecutionTrace:
        """Approach, grasp by contact, lift, carry, place, release and return home under physics."""
        cfg = self.cfg
        trace = ExecutionTrace()
        assert plan.home_to_pregrasp.path is not None and plan.lift_to_preplace.path is not None
        hand = self.hand
        self.set_finger_target(hand.opening(choice.grasp, False), cfg.grip_force)  # (the jaw opens on the way)
        self._command(q_home)
        self.track(plan.home_to_pregrasp.path)
        self._track_straight(choice.q_grasp, choice.T_press, hold_steps=60, speed=cfg.contact_speed)
        held = hand.grip(self, choice.grasp)
        if held is None:
            self._track_straight(choice.q_pregrasp, choice.T_pregrasp)
            trace.final_arm = self._go_home(q_home)
            trace.sim_steps = self._steps
            raise StepFailed(Outcome.NO_CONTACT, f"the {hand.what} caught nothing at the grasp point" +
                             (f" (no surface within {cfg.attach_dist * 1000:.0f} mm)" if choice.grasp.width is None
                              else ""), trace)
        body = held.body
        trace.contact, trace.body = True, int(body)
        trace.attached = True
        self.step(24)  # let the cup seal / the grip settle
        trace.q_place = q_place = self._place_as_held(choice, held)
        if choice.T_rise is not None and choice.q_rise is not None:
            self._track_straight(choice.q_rise, choice.T_rise)  # off the support first, then out level
        self._track_straight(choice.q_lift, choice.T_lift)
        if self._drift(held) > cfg.slip_tol:
            self._drop(held, choice, trace, q_home, "while lifting")
        carried = self._carry(plan.lift_to_preplace.path, held, choice, trace)
        if self._drift(held) > cfg.slip_tol:
            self._drop(held, choice, trace, q_home, "while carrying")
        if not carried:
            self._drop(held, choice, trace, q_home, "on its way to the goal: stopped by the scene twice",
                       Outcome.BLOCKED)
        self._track_straight(q_place, self._place_pose_as_held(choice, held), hold_steps=120, speed=cfg.contact_speed)
        trace.lowered_m = self._lower_until_contact(choice, held)
        self.settle(held.body, seconds=1.0, every=8)  # still in the hand before it lets go
        hand.release(self, choice.grasp)
        trace.released = True
        # back out the way it came in: along the approach line, not across what it has just set down
        T_now = self.robot.tool_pose()
        self._track_straight(choice.q_preplace, shift(T_now, choice.T_preplace[:3, 3] - choice.T_place[:3, 3]))
        hand.restore(self, body)
        trace.final_arm = self._go_home(q_home)
        self.settle(body)
        trace.sim_steps = self._steps
        return trace

    def set_finger_target(self, opening: float, force: float) -> None:
        """Where the fingers are driven (each, m) and with what force (N), from the next command on."""
        self.finger_target, self.finger_force = float(opening), float(force)
        self._command(self.robot.joints() if self._q_cmd is None else self._q_cmd)

    def _place_pose_as_held(self, choice: GraspChoice, held: Held) -> np.ndarray:
        """The tool pose that puts the object, as it is actually held (it may have shifted slightly before
        contact), ``place_clearance`` above the (raised) goal."""
        T_place = choice.goal_pose @ np.linalg.inv(held.tool_to_object)
        return shift(T_place, np.array([0, 0, self.cfg.place_clearance + choice.place_raise_m]))

    def _place_as_held(self, choice: GraspChoice, held: Held) -> np.ndarray:
        """The place configuration of :meth:`_place_pose_as_held`; the planned one if IK fails."""
        q_real = self._ik_kept(self._place_pose_as_held(choice, held), choice.q_place)
        return q_real if q_real is not None else choice.q_place

    def _ik_kept(self, T: np.ndarray, seed: np.ndarray) -> np.ndarray | None:
        """IK without moving the physical arm (PyBullet's IK sets the joints: the state is restored)."""
        state = self.p.saveState(physicsClientId=self.cid)
        q = self._ik(T, seed)
        self.p.restoreState(state, physicsClientId=self.cid)
        self.p.removeState(state, physicsClientId=self.cid)
        return q

    def straight(self, q_start: np.ndarray, T_start: np.ndarray, T_goal: np.ndarray, step: float = 0.01,
                 kept: bool = True) -> list[np.ndarray] | None:
        """Joint waypoints that move the tool along the straight line from ``T_start`` to ``T_goal`` (turning
        evenly on the way), IK solved from each previous one without moving the arm; None if one fails.

        A straight joint-space line between the ends bows the tool off that line (centimetres over 10 cm):
        into a shelf's board, or across the object the hand has just let go of. ``kept``: restore the simulation
        after each IK (needed while physics runs; planning sets joints freely)."""
        from scipy.spatial.transform import Slerp

        d = float(np.linalg.norm(T_goal[:3, 3] - T_start[:3, 3]))
        ang = float((Rotation.from_matrix(T_start[:3, :3]).inv() * Rotation.from_matrix(T_goal[:3, :3])).magnitude())
        n = max(1, int(np.ceil(max(d / step, ang / np.deg2rad(5.0)))))
        slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([T_start[:3, :3], T_goal[:3, :3]])))
        path, q = [np.asarray(q_start, float)], np.asarray(q_start, float)
        for t in np.linspace(0.0, 1.0, n + 1)[1:]:
            T = np.eye(4)
            T[:3, :3] = slerp([t]).as_matrix()[0]
            T[:3, 3] = (1 - t) * T_start[:3, 3] + t * T_goal[:3, 3]
            q = self._ik_kept(T, q) if kept else self._ik(T, q)
            if q is None:
                return None
            path.append(q)
        return path

    def _track_straight(self, q_goal: np.ndarray, T_goal: np.ndarray, **kw) -> float:
        """Track the straight tool line from where the arm is to ``T_goal`` (the joint line to ``q_goal`` if
        IK fails along it)."""
        q_now = self.robot.joints()
        path = self.straight(q_now, self.robot.tool_pose(), T_goal)
        if path is None or np.abs(path[-1] - q_goal).max() > 0.3:  # another IK branch: keep the planned end
            path = [q_now, q_goal]
        return self.track(path, **kw)

    def _resting(self, body: int, depth: float | None = None) -> bool:
        """``body`` touches something below it that can bear it (a contact whose normal points up into it: its
        support, or an object it is set on), not just a neighbour at its side or a board above it; with
        ``depth``, only contacts that far into it count."""
        return any(c[2] != self.robot.body and c[7][2] > 0.5  # contactNormalOnB, from the other body into this one
                   and (depth is None or c[8] < -depth)
                   for c in self.p.getContactPoints(bodyA=body, physicsClientId=self.cid))

    def _lower_until_contact(self, choice: GraspChoice, held: Held) -> float:
        """Lower the held object from ``place_clearance`` above its (raised) goal in ``lower_step`` steps until it
        rests on something below it (a neighbour at its side does not stop it), at most ``max_lower`` below the
        release height: released in contact, a ball or a can on its side has no fall to turn into rolling.
        Returns how far it went down (m)."""
        cfg = self.cfg
        if cfg.lower_step <= 0:
            return 0.0
        T_place = choice.goal_pose @ np.linalg.inv(held.tool_to_object)
        top = cfg.place_clearance + choice.place_raise_m
        lowered = 0.0
        for k in range(1, int(round(cfg.max_lower / cfg.lower_step)) + 1):
            if self._resting(held.body):
                break
            q = self._ik_kept(shift(T_place, np.array([0, 0, top - k * cfg.lower_step])), self.robot.joints())
            if q is None:
                break
            self.track([self.robot.joints(), q], hold_steps=60, speed=cfg.contact_speed)
            lowered = k * cfg.lower_step
        return lowered

    def _carry(self, path: list[np.ndarray], held: Held, choice: GraspChoice, trace: ExecutionTrace) -> bool:
        """Track the planned carry. Where the arm stops short of its end (``blocked_tol``) with the held object
        touching the scene, the object met something the plan did not foresee (it is held a few millimetres from
        where the plan assumed, the arm lags round a corner under load): back along the way it came, which was
        free a moment ago, and plan once more with the object as it is held, kept ``carry_clearance`` from the
        scene. False when that does not get there either."""
        cfg = self.cfg
        if self.track(path) <= cfg.blocked_tol or not self._touching(held.body):
            return True  # there, or only lagging under the load (nothing holds the object back)
        q_now = self.robot.joints()
        # the segment it was on (nearest to where it stopped), then every waypoint back to the start
        d = [_segment_distance(q_now, np.asarray(a, float), np.asarray(b, float)) for a, b in itertools.pairwise(path)]
        i = int(np.argmin(d)) if d else 0
        self.track([q_now, *[np.asarray(q, float) for q in path[i::-1]]])
        if self._drift(held) > cfg.slip_tol:
            return True  # knocked in the cup: the caller reports the slip
        fingers = self.hand.opening(choice.grasp, True)
        state = self.p.saveState(physicsClientId=self.cid)  # the planner's checks set joints and the held pose
        t0 = time.perf_counter()
        try:
            pr = self._plan_carry(held, fingers, self.robot.joints(), choice.q_preplace)
        finally:
            self.p.restoreState(state, physicsClientId=self.cid)
            self.p.removeState(state, physicsClientId=self.cid)
        trace.carry_again = {"segment": "carry_again", "status": pr.status,
                             "time_s": round(time.perf_counter() - t0, 4),
                             "waypoints": len(pr.path) if pr.path is not None else 0,
                             "why": "the held object was stopped on the planned way; the arm backed off along it"}
        if pr.path is None:
            return False
        return self.track(pr.path, speed=0.5 * cfg.max_joint_speed) <= cfg.blocked_tol or not self._touching(held.body)

    def _touching(self, body: int) -> bool:
        """Is ``body`` in contact with anything but the robot (the held object pressed against the scene)?"""
        self.p.performCollisionDetection(physicsClientId=self.cid)
        return any(c[2] != self.robot.body and c[8] < 0.001
                   for c in self.p.getContactPoints(bodyA=body, physicsClientId=self.cid))

    def _drop(self, held: Held, choice: GraspChoice, trace: ExecutionTrace, q_home: np.ndarray,
              when: str, outcome: Outcome = Outcome.SLIPPED) -> NoReturn:
        """The object slipped (or could not be carried on): release it, go home, and fail with where it came to
        rest."""
        self.hand.release(self, choice.grasp)
        trace.released = True
        self.hand.restore(self, held.body)
        trace.final_arm = self._go_home(q_home)
        self.settle(held.body)
        trace.rest_pose = self.body_pose(held.body)
        trace.sim_steps = self._steps
        what = "slipped in the" if outcome == Outcome.SLIPPED else "was held by the"
        raise StepFailed(outcome, f"the object {what} {self.hand.what} {when}; released it", trace)

    def _go_home(self, q_home: np.ndarray) -> str:
        """Return home if a free path exists; otherwise stay where it is (above the scene)."""
        if self.move_to(q_home, keep_state=False):
            return "home"
        self._command(self.robot.joints())
        return "above_scene"

    def move_to(self, q: np.ndarray, keep_state: bool = True) -> bool:
        """Plan (RRT-Connect) and track a free path to ``q``; False if none is found. The planner's checks set
        joints: ``keep_state`` restores the whole physics state after planning (otherwise the planner puts the
        arm's joints back, at rest)."""
        state = self.p.saveState(physicsClientId=self.cid) if keep_state else None
        try:
            pr = plan_rrt_connect(CollisionChecker(self.world, margin=0.002), self.robot.joints(), q,
                                  self.cfg.plan_time_s)
        finally:
            if state is not None:
                self.p.restoreState(state, physicsClientId=self.cid)
                self.p.removeState(state, physicsClientId=self.cid)
        if pr.path is None:
            return False
        self.track(pr.path)
        return True

    def _record(self) -> None:
        if self._cam is None:
            self._cam = overview_camera(*self.cfg.gif_size, scan=getattr(self.world.scene, "scan", None))
        self.frames.append(render_rgb(self.world, *self._cam, shadows=False))

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            self.p.stepSimulation(physicsClientId=self.cid)
            self._steps += 1
            if self._steps % TOOL_PATH_EVERY == 0:
                self.tool_path.append(np.round(self.robot.tool_pose()[:3, 3], 4).tolist())
            if self.cfg.gif_every and self._steps % self.cfg.gif_every == 0:
                self._record()

    def _command(self, q: np.ndarray) -> None:
        p = self.p
        self._q_cmd = np.asarray(q, float)
        p.setJointMotorControlArray(self.robot.body, self.robot.arm_joints, p.POSITION_CONTROL,
                                    targetPositions=[float(v) for v in q], forces=list(ARM_FORCES),
                                    positionGains=[0.3] * 7, velocityGains=[1.0] * 7, physicsClientId=self.cid)
        p.setJointMotorControlArray(self.robot.body, self.robot.finger_joints, p.POSITION_CONTROL,
                                    targetPositions=[self.finger_target] * 2, forces=[self.finger_force] * 2,
                                    physicsClientId=self.cid)

    def track(self, path: list[np.ndarray], hold_steps: int = 240, tol: float = 2e-3,
              speed: float | None = None) -> float:
        """Follow a joint path under physics; returns the final max joint error (rad). Bounded in steps."""
        step = (speed or self.cfg.max_joint_speed) * self.cfg.time_step * 2
        lag, wait = self.cfg.max_lag, self.cfg.max_lag_steps
        for q in interpolate(path, step)[1:]:
            self._command(q)
            self.step(2)
            # the target waits for an arm that falls behind (a heavy load, a fast turn): joints lagging unequally
            # leave the planned line, and the held object meets what the plan cleared. Bounded: an arm held
            # back by the scene does not stop the loop (the caller sees the error at the end)
            for _ in range(wait if lag > 0 else 0):
                if float(np.abs(self.robot.joints() - q).max()) <= lag:
                    break
                self.step(1)
        goal = np.asarray(path[-1], float)
        err = float(np.abs(self.robot.joints() - goal).max())
        for _ in range(hold_steps):  # converge on the last waypoint, bounded
            if err < tol:
                break
            self.step(1)
            err = float(np.abs(self.robot.joints() - goal).max())
        return err

    def settle(self, body: int, seconds: float | None = None, every: int = 24) -> None:
        """Step physics until ``body`` comes to rest, at most ``seconds`` (default ``settle_s``) of simulated time,
        looking every ``every`` steps."""
        for _ in range(max(1, int((seconds or self.cfg.settle_s) / self.cfg.time_step) // every)):
            self.step(every)
            v, w = self.p.getBaseVelocity(body, physicsClientId=self.cid)
            if np.linalg.norm(v) < 2e-3 and np.linalg.norm(w) < 2e-2:
                break

    def _tip_distance(self, body: int) -> float:
        d = [c[8] for link in FINGER_LINKS
             for c in self.p.getClosestPoints(self.robot.body, body, 0.05, linkIndexA=link, physicsClientId=self.cid)]
        return min(d) if d else np.inf

    def contact_body(self, grasp: GraspCandidate) -> int | None:
        """The body the suction cup touches now (the perceived object is matched to a body only here)."""
        a = grasp.approach / np.linalg.norm(grasp.approach)
        tip = self.robot.tool_pose()[:3, 3] + self.cup_offset * a
        hit = self.p.rayTest((tip - 0.02 * a).tolist(), (tip + 0.02 * a).tolist(), physicsClientId=self.cid)[0]
        candidates = [hit[0]] if hit[0] >= 0 and hit[0] != self.robot.body else []
        candidates += [b for b in self.bodies if b not in candidates]
        for b in candidates:
            if b in (self.world._table, self.world._floor):
                continue
            if self._tip_distance(b) <= self.cfg.attach_dist:
                return b
        return None

    def attach(self, body: int) -> Held:
        """Suction on: a force-limited fixed constraint from the tool to ``body`` as they are now."""
        p = self.p
        T_tool = self.robot.tool_pose()
        rel = np.linalg.inv(self.body_pose(body)) @ T_tool  # tool in the object's frame, as it is now
        pos, quat = self._pos_quat(rel)
        self._constraint = p.createConstraint(self.robot.body, self.robot.tool_link, body, -1, p.JOINT_FIXED,
                                              [0, 0, 0], [0, 0, 0], pos, childFrameOrientation=quat,
                                              physicsClientId=self.cid)
        p.changeConstraint(self._constraint, maxForce=self.cfg.suction_force, physicsClientId=self.cid)
        for link in range(-1, p.getNumJoints(self.robot.body, physicsClientId=self.cid)):
            if link >= 7:  # the cup is compliant: the hand does not push the object it holds
                p.setCollisionFilterPair(self.robot.body, body, link, -1, 0, physicsClientId=self.cid)
        return Held(body, np.linalg.inv(rel))

    def detach(self) -> None:
        if self._constraint is not None:
            self.p.removeConstraint(self._constraint, physicsClientId=self.cid)
            self._constraint = None

    def restore_collisions(self, body: int) -> None:
        for link in range(7, self.p.getNumJoints(self.robot.body, physicsClientId=self.cid)):
            self.p.setCollisionFilterPair(self.robot.body, body, link, -1, 1, physicsClientId=self.cid)

    def _drift(self, held: Held) -> float:
        """How far the held object has moved from where the cup holds it (m): large means it slipped."""
        T = self.robot.tool_pose() @ held.tool_to_object
        return float(np.linalg.norm(self.body_pose(held.body)[:3, 3] - T[:3, 3]))

    # ------------------------------------------------------------------ step 4: measurement
    def measure(self, choice: GraspChoice, trace: ExecutionTrace) -> Measurement:
        """The pose of the body the cup held, at rest, against the goal pose."""
        assert trace.body is not None
        T_ach = self.body_pose(trace.body)
        m = _measurement(T_ach, choice.goal_pose, self._pose0[trace.body], choice.place_raise_m,
                         other_body=trace.body != choice.body)
        return self._with_rest_tilt(m, trace.body)

    def _with_rest_tilt(self, m: Measurement, body: int) -> Measurement:
        # the body the cup held is the perceived object unless it attached to another (then nothing is known)
        if self.symmetry is not None and not m.other_body and body in self.scan_poses:
            m.rest_tilt_deg = way_up_error(m.achieved_pose, m.goal_pose, self.scan_poses[body], self.symmetry)
        return m

    def measure_from_scan(self, result: ExecutionResult, G: np.ndarray) -> None:
        """Measure an executed run that started elsewhere (after a first attempt or an intermediate pose) against
        the goal as a motion ``G`` from where the object was at the start (its scan pose). That run's own goal
        came from where the wrist camera saw the object, which a symmetric object can fool (a can seen end for
        end), so only this says whether the object is where it was asked to be."""
        body = result.object_body
        if body is None or body not in self.scan_poses or result.outcome not in (Outcome.SUCCESS, Outcome.MISSED_GOAL):
            return
        T_goal, T_ach = G @ self.scan_poses[body], self.body_pose(body)
        m = self._with_rest_tilt(_measurement(T_ach, T_goal, self.scan_poses[body], result.place_raise_m,
                                              other_body=False), body)
        result.outcome, result.message = m.verdict(self.cfg.success_tol_m, self.cfg.success_tilt_deg)
        result.goal_pose, result.achieved_pose = pose_dict(T_goal), pose_dict(T_ach)
        result.position_error_m, result.orientation_error_deg = m.position_error_m, m.orientation_error_deg


def _measurement(T_ach: np.ndarray, T_goal: np.ndarray, T_start: np.ndarray, place_raise_m: float,
                 other_body: bool) -> Measurement:
    """The achieved pose against the goal, and how far the goal tilts the object from ``T_start``."""
    dp, dr = pose_error(T_ach, T_goal)
    return Measurement(T_ach, T_goal, dp, dr, place_raise_m, other_body=other_body,
                       tilt_error_deg=up_angle(T_ach, T_goal), goal_tilt_deg=up_angle(T_start, T_goal))


def _segment_distance(q: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Largest-joint distance from ``q`` to the joint-space segment a-b."""
    ab = b - a
    t = float(np.clip((q - a) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0))
    return float(np.abs(q - (a + t * ab)).max())
