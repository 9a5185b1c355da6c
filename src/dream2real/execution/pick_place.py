"""Pick and place with the simulated Panda and a suction cup, as the paper's robot did.

Stages: suction grasp candidates on the perceived surface -> IK for pre-grasp,
grasp, lift, pre-place and place (goal candidates unreachable with the chosen
grasp are dropped) -> RRT-Connect between them -> execution under physics with
position control -> settle -> measure. Every loop is bounded in steps or time,
so a bad case ends with an outcome, never a hang, and the arm is left above the
scene or at home.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.spatial.transform import Rotation

from dream2real.execution.grasp import GRASP_PLANNERS, GraspCandidate
from dream2real.execution.planning import CollisionChecker, Held, interpolate, plan_rrt_connect

if TYPE_CHECKING:
    from dream2real.sim.world import SimWorld

# the closed fingertips of the Panda form the "cup"; their tips sit at the grasp target
TIP_LINKS = (9, 10)
ARM_FORCES = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)  # the Panda's joint torque limits (N m)

OUTCOMES = ("success", "missed_goal", "no_grasp_candidates", "no_reachable_grasp", "no_plan", "no_contact",
            "slipped")


@dataclass
class ExecutionConfig:
    grasp_planner: str = "suction"
    max_grasps: int = 10  # best-ranked grasp candidates considered
    yaws_deg: tuple[float, ...] = (0.0, 90.0, -90.0, 180.0)  # roll of the cup about the approach (free for suction)
    max_goals: int = 50  # goal candidates (best first) checked for reachability
    pregrasp_dist: float = 0.08  # approach this far along the normal
    # where the rigid fingertips stop relative to the surface (+ = into it); the compliant cup bridges
    # the gap (attach_dist). Pressing in would push round objects away before they are held.
    contact_offset: float = -0.002
    cup_compliance: float = 0.008  # how far the cup may be pressed into the object at the grasp (m)
    place_clearance: float = 0.003  # release this far above the goal rather than pressing into the support
    lift_height: float = 0.12
    preplace_height: float = 0.10
    ik_tol_m: float = 0.004
    ik_tol_deg: float = 3.0
    place_margin: float = 0.006  # penetration of the held object at the place pose tolerated (resting contact)
    # a perceived object lacks its unseen underside, so an imagined goal can sink it into the support by about
    # that much; the place pose is raised in place_raise_step steps, up to this, until the held object is clear
    max_place_raise: float = 0.025
    place_raise_step: float = 0.003
    plan_time_s: float = 3.0  # RRT-Connect time limit per query
    attach_dist: float = 0.005  # suction engages when the tip is this close to a surface
    suction_force: float = 60.0  # N; a heavier or badly held object sags / slips off
    slip_tol: float = 0.02  # held object drifting this far from the cup counts as slipped
    max_joint_speed: float = 2.0  # rad/s while tracking a path (the Panda's limits are 2.2-2.6)
    contact_speed: float = 0.3  # rad/s for the last centimetres to a contact (grasp, place)
    settle_s: float = 1.5
    success_tol_m: float = 0.03  # achieved-vs-goal position error counted as placed where asked
    gif_every: int = 0  # record a frame every N physics steps (0: no GIF)
    gif_size: tuple[int, int] = (160, 120)
    time_step: float = 1.0 / 240.0


@dataclass
class ExecutionResult:
    outcome: str
    message: str
    grasp: dict[str, Any] | None = None
    goal_index: int | None = None  # index of the chosen goal among the candidates (0 = imagine's best)
    goals_considered: int = 0
    goals_unreachable: int = 0
    grasps_considered: int = 0
    place_raise_m: float = 0.0  # how far the place pose was raised above the goal to clear the scene
    planning: list[dict[str, Any]] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)
    goal_pose: dict[str, Any] | None = None
    achieved_pose: dict[str, Any] | None = None
    position_error_m: float | None = None
    orientation_error_deg: float | None = None
    object_body: int | None = None
    final_arm: str = "home"
    frames: list[np.ndarray] = field(default_factory=list, repr=False)

    def to_dict(self) -> dict[str, Any]:
        d = {k: v for k, v in self.__dict__.items() if k != "frames"}
        d["num_frames"] = len(self.frames)
        return d


def overview_camera(width: int = 320, height: int = 240):
    """A fixed camera beside the table that sees the arm and the scene (before/after images, GIF)."""
    from dream2real.scan.camera import Intrinsics, look_at

    return Intrinsics.from_fov(width, height, 50.0), look_at(np.array([0.7, -0.85, 0.8]), np.array([-0.12, 0.0, 0.15]))


def render_rgb(world: SimWorld, intr, cam: np.ndarray, shadows: bool = True) -> np.ndarray:
    """An RGB image of the world; without shadows for GIF frames (TinyRenderer's shadow pass doubles the cost)."""
    from dataclasses import replace

    saved = world.render_cfg
    world.render_cfg = replace(saved, shadows=shadows and saved.shadows)
    try:
        return world.render(intr, cam)[0]
    finally:
        world.render_cfg = saved


def pose_dict(T: np.ndarray) -> dict[str, Any]:
    return {"position": np.round(T[:3, 3], 5).tolist(),
            "quaternion": np.round(Rotation.from_matrix(T[:3, :3]).as_quat(), 6).tolist()}


def pose_error(achieved: np.ndarray, goal: np.ndarray) -> tuple[float, float]:
    """Position (m) and orientation (deg) error between two 4x4 poses."""
    dp = float(np.linalg.norm(achieved[:3, 3] - goal[:3, 3]))
    dr = Rotation.from_matrix(achieved[:3, :3]) * Rotation.from_matrix(goal[:3, :3]).inv()
    return dp, float(np.rad2deg(dr.magnitude()))


def _shift(T: np.ndarray, d: np.ndarray) -> np.ndarray:
    out = T.copy()
    out[:3, 3] = T[:3, 3] + d
    return out


@dataclass
class _GraspPlan:
    grasp: GraspCandidate
    yaw: float
    body: int
    T_grasp: np.ndarray
    q_pre: np.ndarray
    q_grasp: np.ndarray
    q_lift: np.ndarray
    tool_to_object: np.ndarray
    # (goal idx, q_preplace, q_place, raise of the place pose above the goal in m)
    reachable: list[tuple[int, np.ndarray, np.ndarray, float]] = field(default_factory=list)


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
        self.frames: list[np.ndarray] = []
        self._steps = 0
        self._constraint: int | None = None
        self._cam = None
        # every body but the arm: the table, the floor and the scene's objects
        self.bodies = [b for b in range(self.p.getNumBodies(physicsClientId=self.cid))
                       if self.p.getBodyUniqueId(b, physicsClientId=self.cid) != self.robot.body]
        # the closed fingertips are the suction cup
        for j in self.robot.finger_joints:
            self.p.resetJointState(self.robot.body, j, 0.0, physicsClientId=self.cid)
        self.cup_offset = self._measure_cup_offset()

    def _measure_cup_offset(self) -> float:
        """How far the closed fingertips reach beyond the tool point, along the tool's z (m)."""
        T = self.robot.tool_pose()
        z, o = T[:3, 2], T[:3, 3]
        hit = self.p.rayTest((o + 0.05 * z).tolist(), o.tolist(), physicsClientId=self.cid)[0]
        if hit[0] != self.robot.body or hit[1] not in TIP_LINKS:
            return 0.0
        return float(np.dot(np.array(hit[3]) - o, z))

    # ------------------------------------------------------------------ kinematics
    def _ik(self, T: np.ndarray, rest) -> np.ndarray | None:
        q, dp, dr = self.robot.solve_ik(T, rest=tuple(rest))
        return q if dp <= self.cfg.ik_tol_m and dr <= self.cfg.ik_tol_deg else None

    def _body_at(self, grasp: GraspCandidate) -> tuple[int, float] | None:
        """The body the cup would touch: cast a ray along the approach through the grasp point."""
        a = grasp.approach / np.linalg.norm(grasp.approach)
        start = grasp.position - 0.05 * a
        hit = self.p.rayTest(start.tolist(), (grasp.position + 0.02 * a).tolist(), physicsClientId=self.cid)[0]
        if hit[0] < 0 or hit[0] == self.robot.body:
            return None
        return hit[0], float(np.linalg.norm(np.array(hit[3]) - grasp.position))

    def _body_pose(self, body: int) -> np.ndarray:
        pos, quat = self.p.getBasePositionAndOrientation(body, physicsClientId=self.cid)
        T = np.eye(4)
        T[:3, :3] = Rotation.from_quat(quat).as_matrix()
        T[:3, 3] = pos
        return T

    def _grasp_plan(self, g: GraspCandidate, yaw: float, q_home: np.ndarray) -> _GraspPlan | None:
        cfg = self.cfg
        self.robot.set_joints(q_home)  # the ray test below must not hit the arm left over the object
        found = self._body_at(g)
        if found is None or found[1] > 0.01:
            return None  # the perceived surface point has no simulated surface under it
        body = found[0]
        if body in (self.world._table, self.world._floor):
            return None
        a = g.approach / np.linalg.norm(g.approach)
        # the tool point stands off so that the fingertips (the cup) touch the surface point
        T_grasp = _shift(g.tool_pose(yaw), -self.cup_offset * a)
        T_press = _shift(T_grasp, cfg.contact_offset * a)
        q_pre = self._ik(_shift(T_grasp, -cfg.pregrasp_dist * a), q_home)
        if q_pre is None:
            return None
        q_grasp = self._ik(T_press, q_pre)
        if q_grasp is None:
            return None
        q_lift = self._ik(_shift(T_grasp, np.array([0, 0, cfg.lift_height])), q_grasp)
        if q_lift is None:
            return None
        tool_to_object = np.linalg.inv(T_grasp) @ self._body_pose(body)
        free = CollisionChecker(self.world)
        if not free.valid(q_pre):
            return None
        # at the stand-off the fingertips are just short of the surface: nothing, the object included, may be hit
        if not CollisionChecker(self.world, ignore_bodies={body}, margin=0.001).valid(q_grasp):
            return None
        # the compliant cup may press a few millimetres into the object (perceived surfaces are
        # a few mm off and the closed fingertips are wider than a point); the rigid hand may not
        if not CollisionChecker(self.world, margin=cfg.cup_compliance).valid(q_grasp):
            return None
        carry = CollisionChecker(self.world, held=Held(body, tool_to_object))
        ok = carry.valid(q_lift)
        self.world.p.resetBasePositionAndOrientation(body, *self._pos_quat(self._pose0[body]),
                                                     physicsClientId=self.cid)
        if not ok:
            return None
        return _GraspPlan(g, yaw, body, T_grasp, q_pre, q_grasp, q_lift, tool_to_object)

    @staticmethod
    def _pos_quat(T: np.ndarray) -> tuple[list[float], list[float]]:
        return T[:3, 3].tolist(), Rotation.from_matrix(T[:3, :3]).as_quat().tolist()

    def _place_configs(self, gp: _GraspPlan, G: np.ndarray,
                       q_seed: np.ndarray) -> tuple[np.ndarray, np.ndarray, float] | None:
        """Pre-place and place joint configurations for goal ``G`` with grasp ``gp``, and how far the place
        pose had to be raised above the goal for the held object to clear the scene (None: unreachable)."""
        cfg = self.cfg
        T_place = G @ gp.T_grasp  # the object moves by G, and the cup with it
        q_pp = self._ik(_shift(T_place, np.array([0, 0, cfg.preplace_height])), q_seed)
        if q_pp is None:
            return None
        held = Held(gp.body, gp.tool_to_object)
        try:
            if not CollisionChecker(self.world, held=held).valid(q_pp):
                return None
            checker = CollisionChecker(self.world, held=held, margin=cfg.place_margin)
            n_raise = int(np.floor(cfg.max_place_raise / cfg.place_raise_step + 1e-9)) if cfg.place_raise_step else 0
            q_prev = q_pp
            for i in range(n_raise + 1):
                dz = i * cfg.place_raise_step
                q_place = self._ik(_shift(T_place, np.array([0, 0, dz])), q_prev)
                if q_place is None:
                    return None
                if checker.valid(q_place):
                    return q_pp, q_place, dz
                q_prev = q_place
            return None
        finally:
            self.p.resetBasePositionAndOrientation(gp.body, *self._pos_quat(self._pose0[gp.body]),
                                                   physicsClientId=self.cid)

    # ------------------------------------------------------------------ physics
    def _record(self) -> None:
        if self._cam is None:
            self._cam = overview_camera(*self.cfg.gif_size)
        self.frames.append(render_rgb(self.world, *self._cam, shadows=False))

    def _step(self, n: int = 1) -> None:
        for _ in range(n):
            self.p.stepSimulation(physicsClientId=self.cid)
            self._steps += 1
            if self.cfg.gif_every and self._steps % self.cfg.gif_every == 0:
                self._record()

    def _command(self, q: np.ndarray) -> None:
        p = self.p
        p.setJointMotorControlArray(self.robot.body, self.robot.arm_joints, p.POSITION_CONTROL,
                                    targetPositions=[float(v) for v in q], forces=list(ARM_FORCES),
                                    positionGains=[0.3] * 7, velocityGains=[1.0] * 7, physicsClientId=self.cid)
        p.setJointMotorControlArray(self.robot.body, self.robot.finger_joints, p.POSITION_CONTROL,
                                    targetPositions=[0.0, 0.0], forces=[20.0, 20.0], physicsClientId=self.cid)

    def track(self, path: list[np.ndarray], hold_steps: int = 240, tol: float = 2e-3,
              speed: float | None = None) -> float:
        """Follow a joint path under physics; returns the final max joint error (rad). Bounded in steps."""
        step = (speed or self.cfg.max_joint_speed) * self.cfg.time_step * 2
        for q in interpolate(path, step)[1:]:
            self._command(q)
            self._step(2)
        goal = np.asarray(path[-1], float)
        err = float(np.abs(self.robot.joints() - goal).max())
        for _ in range(hold_steps):  # converge on the last waypoint, bounded
            if err < tol:
                break
            self._step(1)
            err = float(np.abs(self.robot.joints() - goal).max())
        return err

    def settle(self, body: int) -> None:
        """Step physics until ``body`` comes to rest, at most ``settle_s`` of simulated time."""
        for _ in range(max(1, int(self.cfg.settle_s / self.cfg.time_step) // 24)):
            self._step(24)
            v, w = self.p.getBaseVelocity(body, physicsClientId=self.cid)
            if np.linalg.norm(v) < 2e-3 and np.linalg.norm(w) < 2e-2:
                break

    def _tip_distance(self, body: int) -> float:
        d = [c[8] for link in TIP_LINKS
             for c in self.p.getClosestPoints(self.robot.body, body, 0.05, linkIndexA=link, physicsClientId=self.cid)]
        return min(d) if d else np.inf

    def _contact_body(self, gp: _GraspPlan) -> int | None:
        """The body the suction cup touches now (the perceived object is matched to a body only here)."""
        a = gp.grasp.approach / np.linalg.norm(gp.grasp.approach)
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

    def _attach(self, body: int) -> None:
        p = self.p
        T_tool = self.robot.tool_pose()
        rel = np.linalg.inv(self._body_pose(body)) @ T_tool  # tool in the object's frame, as it is now
        pos, quat = self._pos_quat(rel)
        self._constraint = p.createConstraint(self.robot.body, self.robot.tool_link, body, -1, p.JOINT_FIXED,
                                              [0, 0, 0], [0, 0, 0], pos, childFrameOrientation=quat,
                                              physicsClientId=self.cid)
        p.changeConstraint(self._constraint, maxForce=self.cfg.suction_force, physicsClientId=self.cid)
        for link in range(-1, p.getNumJoints(self.robot.body, physicsClientId=self.cid)):
            if link >= 7:  # the cup is compliant: the hand does not push the object it holds
                p.setCollisionFilterPair(self.robot.body, body, link, -1, 0, physicsClientId=self.cid)
        self._held = Held(body, np.linalg.inv(rel))

    def _release(self) -> None:
        if self._constraint is not None:
            self.p.removeConstraint(self._constraint, physicsClientId=self.cid)
            self._constraint = None

    def _restore_collisions(self, body: int) -> None:
        for link in range(7, self.p.getNumJoints(self.robot.body, physicsClientId=self.cid)):
            self.p.setCollisionFilterPair(self.robot.body, body, link, -1, 1, physicsClientId=self.cid)

    def _drift(self) -> float:
        held = self._held
        T = self.robot.tool_pose() @ held.tool_to_object
        return float(np.linalg.norm(self._body_pose(held.body)[:3, 3] - T[:3, 3]))

    # ------------------------------------------------------------------ the whole task
    def run(self, points: np.ndarray, normals: np.ndarray, goals: list[np.ndarray]) -> ExecutionResult:
        cfg = self.cfg
        t_all = time.perf_counter()
        q_home = self.robot.joints()
        self._pose0 = {b: self._body_pose(b) for b in self.bodies}
        if cfg.gif_every:
            self._record()
        res = ExecutionResult("no_grasp_candidates", "", goals_considered=min(len(goals), cfg.max_goals))
        goals = [np.asarray(G, float) for G in goals[: cfg.max_goals]]

        t0 = time.perf_counter()
        planner = GRASP_PLANNERS.create(cfg.grasp_planner)
        grasps = planner.candidates(points, normals)[: cfg.max_grasps]
        res.timings["grasp_candidates_s"] = time.perf_counter() - t0
        res.grasps_considered = len(grasps)
        if not grasps:
            res.message = "no suction grasp candidate on the object's observed surface (no flat, upward-facing patch)"
            return self._finish(res, t_all)

        # choose the grasp that reaches the best-ranked goal; the goals it cannot reach are dropped
        t0 = time.perf_counter()
        best: tuple[int, _GraspPlan] | None = None
        any_grasp = False
        for g in grasps:
            for yaw in np.deg2rad(cfg.yaws_deg):
                gp = self._grasp_plan(g, float(yaw), q_home)
                if gp is None:
                    continue
                any_grasp = True
                limit = best[0] if best else len(goals)
                for k in range(limit):
                    if self._place_configs(gp, goals[k], gp.q_lift) is not None:
                        best = (k, gp)
                        break
                if best and best[0] == 0:
                    break
            if best and best[0] == 0:
                break
        self.robot.set_joints(q_home)
        res.timings["reachability_s"] = time.perf_counter() - t0
        if best is None:
            res.outcome = "no_reachable_grasp"
            res.message = ("no grasp candidate is reachable by the arm" if not any_grasp else
                           f"none of the {len(goals)} goal candidates is reachable with any reachable grasp")
            return self._finish(res, t_all)
        k_best, gp = best
        for k, G in enumerate(goals):  # full count of what the chosen grasp cannot reach, for the report
            pc = self._place_configs(gp, G, gp.q_lift)
            if pc is not None:
                gp.reachable.append((k, *pc))
        self.robot.set_joints(q_home)
        res.goals_unreachable = len(goals) - len(gp.reachable)
        res.goal_index = k_best
        q_pp, q_place, place_raise = next((a, b, dz) for k, a, b, dz in gp.reachable if k == k_best)
        res.place_raise_m = place_raise
        res.grasp = {**gp.grasp.to_dict(), "yaw_deg": round(float(np.rad2deg(gp.yaw)), 1),
                     "tool_pose": pose_dict(gp.T_grasp)}
        G = goals[k_best]
        T_goal = G @ self._pose0[gp.body]
        res.goal_pose = pose_dict(T_goal)

        # plan every free-space segment before moving, so "no plan" leaves the arm at home
        t0 = time.perf_counter()
        p1 = plan_rrt_connect(CollisionChecker(self.world), q_home, gp.q_pre, cfg.plan_time_s)
        held = Held(gp.body, gp.tool_to_object)
        p2 = plan_rrt_connect(CollisionChecker(self.world, held=held), gp.q_lift, q_pp, cfg.plan_time_s)
        self.p.resetBasePositionAndOrientation(gp.body, *self._pos_quat(self._pose0[gp.body]),
                                               physicsClientId=self.cid)
        self.robot.set_joints(q_home)
        res.timings["planning_s"] = time.perf_counter() - t0
        for name, pr in (("home_to_pregrasp", p1), ("lift_to_preplace", p2)):
            res.planning.append({"segment": name, "status": pr.status, "time_s": round(pr.time_s, 4),
                                 "waypoints": len(pr.path) if pr.path else 0, "collision_checks": pr.checks})
        if p1.path is None or p2.path is None:
            res.outcome = "no_plan"
            bad = "home -> pre-grasp" if p1.path is None else "lift -> pre-place"
            status = (p1 if p1.path is None else p2).status
            res.message = f"no collision-free motion {bad} within {cfg.plan_time_s:.1f} s ({status})"
            return self._finish(res, t_all)

        # ---- execute under physics
        t0 = time.perf_counter()
        self._command(q_home)
        self.track(p1.path)
        self.track([gp.q_pre, gp.q_grasp], hold_steps=60, speed=cfg.contact_speed)
        body = self._contact_body(gp)
        if body is None:
            self.track([self.robot.joints(), gp.q_pre])
            res.final_arm = self._go_home(q_home, gp.q_pre)
            res.outcome = "no_contact"
            res.message = f"the suction cup found no surface within {cfg.attach_dist * 1000:.0f} mm at the grasp point"
            res.timings["execution_s"] = time.perf_counter() - t0
            return self._finish(res, t_all)
        res.object_body = int(body)
        self._attach(body)
        self._step(24)  # let the cup seal
        # place with the grasp as it actually is (the object may have shifted slightly before contact)
        T_place = T_goal @ np.linalg.inv(self._held.tool_to_object)
        state = self.p.saveState(physicsClientId=self.cid)  # IK moves the joints: keep the physical arm where it is
        q_real = self._ik(_shift(T_place, np.array([0, 0, cfg.place_clearance + place_raise])), q_place)
        self.p.restoreState(state, physicsClientId=self.cid)
        self.p.removeState(state, physicsClientId=self.cid)
        if q_real is not None:
            q_place = q_real
        self.track([self.robot.joints(), gp.q_lift])
        if self._drift() > cfg.slip_tol:
            return self._slipped(res, q_home, gp.q_lift, t0, t_all, "while lifting")
        self.track(p2.path)
        if self._drift() > cfg.slip_tol:
            return self._slipped(res, q_home, q_pp, t0, t_all, "while carrying")
        self.track([q_pp, q_place], hold_steps=120, speed=cfg.contact_speed)
        self._release()
        self._step(24)
        self.track([self.robot.joints(), q_pp])
        self._restore_collisions(body)
        res.final_arm = self._go_home(q_home, q_pp)
        self.settle(body)
        res.timings["execution_s"] = time.perf_counter() - t0
        res.timings["sim_steps"] = float(self._steps)

        T_ach = self._body_pose(body)
        res.achieved_pose = pose_dict(T_ach)
        res.position_error_m, res.orientation_error_deg = pose_error(T_ach, T_goal)
        if body != gp.body:
            res.message = "note: the cup attached to a different body than the planned one"
        if res.position_error_m <= cfg.success_tol_m:
            res.outcome = "success"
            res.message = res.message or "placed at the goal"
        else:
            res.outcome = "missed_goal"
            res.message = f"placed {res.position_error_m * 100:.1f} cm from the goal (tolerance " \
                          f"{cfg.success_tol_m * 100:.0f} cm)"
        return self._finish(res, t_all)

    def _slipped(self, res: ExecutionResult, q_home: np.ndarray, q_now: np.ndarray, t0: float, t_all: float,
                 when: str) -> ExecutionResult:
        self._release()
        self._restore_collisions(self._held.body)
        res.final_arm = self._go_home(q_home, self.robot.joints())
        self.settle(self._held.body)
        res.outcome = "slipped"
        res.message = f"the object slipped off the suction cup {when}; released it"
        res.timings["execution_s"] = time.perf_counter() - t0
        T = self._body_pose(self._held.body)
        res.achieved_pose = pose_dict(T)
        return self._finish(res, t_all)

    def _go_home(self, q_home: np.ndarray, q_now: np.ndarray) -> str:
        """Return home if a free path exists; otherwise stay where it is (above the scene)."""
        pr = plan_rrt_connect(CollisionChecker(self.world, margin=0.002), self.robot.joints(), q_home,
                              self.cfg.plan_time_s)
        if pr.path is None:
            self._command(self.robot.joints())
            return "above_scene"
        self.track(pr.path)
        return "home"

    def _finish(self, res: ExecutionResult, t_all: float) -> ExecutionResult:
        res.timings["total_s"] = time.perf_counter() - t_all
        res.timings = {k: round(v, 4) for k, v in res.timings.items()}
        if self.cfg.gif_every:
            self._record()
        res.frames = self.frames
        return res
