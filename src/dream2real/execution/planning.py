"""Joint-space motion planning for the Panda: RRT-Connect (OMPL) with path shortcutting.

Collision checking uses the simulator's own collision geometry of the world the
robot acts in (the arm, the scene's bodies and, while carrying, the held object
rigidly attached to the tool).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from dream2real.errors import UserError

if TYPE_CHECKING:
    from dream2real.sim.robot import Panda
    from dream2real.sim.world import SimWorld

# links of the hand that the held object may touch without it counting as a collision
HAND_LINKS = (7, 8, 9, 10, 11)


OMPL_SEED = 1
_SEEDED = False


class PlannerUnavailableError(UserError):
    """OMPL (the `ompl` Python wheel) is not installed."""


def _ompl():
    try:
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou
    except ImportError as exc:
        raise PlannerUnavailableError(
            f"motion planning needs OMPL's Python bindings ({exc}); install them with `pip install ompl` "
            "(or `pip install dream2real[plan]`)") from None
    ou.setLogLevel(ou.LogLevel.LOG_WARN)  # OMPL's Info lines would drown the CLI's progress output
    global _SEEDED
    if not _SEEDED:
        # OMPL takes one seed per process, before its first random number: then `execute` plans the same paths
        # every time (a benchmark worker's plans also depend on the runs before it in that process)
        ou.RNG.setSeed(OMPL_SEED)
        _SEEDED = True
    return ob, og


@dataclass
class Held:
    """An object carried by the hand: its pose is ``tool_pose @ tool_to_object``."""

    body: int
    tool_to_object: np.ndarray  # (4, 4)


@dataclass
class PlanResult:
    path: list[np.ndarray] | None  # joint configurations, start to goal; None: no plan found
    time_s: float
    status: str
    checks: int = 0
    waypoints_raw: int = 0


@dataclass
class CollisionChecker:
    """Is a joint configuration free of collisions? (arm vs scene, arm vs itself, held object vs scene)."""

    world: SimWorld
    held: Held | None = None
    ignore_bodies: set[int] = field(default_factory=set)  # e.g. the object about to be grasped
    margin: float = 0.0  # penetration (m) tolerated: contact at exactly 0 is fine
    # distance (m) the held object must keep from the scene's bodies (not from the arm holding it, which is
    # checked with ``margin`` as before); 0: only ``margin`` applies
    held_clearance: float = 0.0
    fingers: float | None = None  # each finger's opening (m) to check with; None: as they are
    # bodies the held object may graze as deep as ``graze_margin`` (what it comes to rest against at a place)
    graze: frozenset[int] = frozenset()
    graze_margin: float = 0.0
    checks: int = 0

    def __post_init__(self) -> None:
        robot = self.world.robot
        assert robot is not None
        self.robot: Panda = robot
        self.p = self.world.p
        self.cid = self.world.client

    def _held_pose(self) -> None:
        from scipy.spatial.transform import Rotation

        assert self.held is not None
        T = self.robot.tool_pose() @ self.held.tool_to_object
        self.p.resetBasePositionAndOrientation(self.held.body, T[:3, 3].tolist(),
                                               Rotation.from_matrix(T[:3, :3]).as_quat().tolist(),
                                               physicsClientId=self.cid)

    def set_config(self, q: np.ndarray) -> None:
        self.robot.set_joints(q)
        if self.fingers is not None:
            self.robot.set_fingers(self.fingers)
        if self.held is not None:
            self._held_pose()

    def valid(self, q: np.ndarray) -> bool:
        self.checks += 1
        lo, hi = np.array(self.robot.lower), np.array(self.robot.upper)
        if np.any(q < lo - 1e-6) or np.any(q > hi + 1e-6):
            return False
        self.set_config(q)
        p, rb = self.p, self.robot.body
        p.performCollisionDetection(physicsClientId=self.cid)
        held = self.held.body if self.held is not None else None
        for c in p.getContactPoints(bodyA=rb, physicsClientId=self.cid):
            if c[8] >= -self.margin:
                continue
            other, la, lb = c[2], c[3], c[4]
            if other == rb:
                # self-collision: adjacent links and the hand cluster touch by design
                if abs(la - lb) > 2 and not (la in HAND_LINKS and lb in HAND_LINKS):
                    return False
                continue
            if other in self.ignore_bodies:
                continue
            if other == held and la in HAND_LINKS:
                continue
            return False
        if held is not None:
            # the held object against the scene from fresh closest-point queries: set to one pose after another
            # (a place pose raised in 3 mm steps, a way in), it keeps contact points in PyBullet's persistent
            # manifold, measured along the normal they were found with, that report centimetres of penetration
            # where there is none (780 of 5,300 checks of a box placed into another box); its contacts with the
            # arm are the arm's, above
            for body in self._scene_near(held):
                limit = self.graze_margin if body in self.graze else self.margin
                if any(c[8] < -limit for c in p.getClosestPoints(held, body, 0.0, physicsClientId=self.cid)):
                    return False
            if self.held_clearance > 0 and not self._held_clear(held):
                return False
        return True

    def held_touches(self, q: np.ndarray) -> frozenset[int]:
        """The scene's bodies the held object penetrates at ``q`` (the arm and the ignored bodies aside)."""
        assert self.held is not None
        self.set_config(q)
        p, held = self.p, self.held.body
        return frozenset(b for b in self._scene_near(held)
                         if any(c[8] < 0 for c in p.getClosestPoints(held, b, 0.0, physicsClientId=self.cid)))

    def _scene_near(self, held: int, grow: float = 0.0) -> set[int]:
        """The scene's bodies (the arm and the ignored bodies aside) whose boxes overlap the held object's,
        grown by ``grow``."""
        lo, hi = self.p.getAABB(held, physicsClientId=self.cid)
        near = self.p.getOverlappingObjects([v - grow for v in lo], [v + grow for v in hi],
                                            physicsClientId=self.cid) or []
        return {b for b, _ in near} - {held, self.robot.body, *self.ignore_bodies}

    def _held_clear(self, held: int) -> bool:
        """Is the held object at least ``held_clearance`` from every scene body? Contact points stop at the
        touching distance, so the bodies near its box are asked for their closest points within it."""
        d = self.held_clearance
        return not any(self.p.getClosestPoints(held, body, d, physicsClientId=self.cid)
                       for body in self._scene_near(held, d))


def plan_rrt_connect(checker: CollisionChecker, q_start: np.ndarray, q_goal: np.ndarray, time_limit: float = 2.0,
                     simplify_time: float = 0.3, resolution: float = 0.01) -> PlanResult:
    """Plan a collision-free joint path with RRT-Connect, then shortcut and smooth it.

    ``resolution`` (rad) is the largest joint step between collision checks along motions
    (1 cm at the tool for a 1 m lever; the arm links are checked with zero margin); the final path is
    checked again at half that step.

    Returns a :class:`PlanResult` with ``path=None`` when the start or goal is in
    collision or no exact solution is found within ``time_limit`` seconds.
    """
    ob, og = _ompl()
    robot = checker.robot
    t0 = time.perf_counter()
    q_start = np.asarray(q_start, float)
    q_goal = np.asarray(q_goal, float)
    saved = robot.joints()
    try:
        if not checker.valid(q_start):
            return PlanResult(None, time.perf_counter() - t0, "start_in_collision", checker.checks)
        if not checker.valid(q_goal):
            return PlanResult(None, time.perf_counter() - t0, "goal_in_collision", checker.checks)
        # a straight joint-space segment is the best plan when it is free
        if _segment_free(checker, q_start, q_goal, resolution):
            return PlanResult([q_start, q_goal], time.perf_counter() - t0, "direct", checker.checks, 2)
        space = ob.RealVectorStateSpace(7)
        bounds = ob.RealVectorBounds(7)
        for i, (lo, hi) in enumerate(zip(robot.lower, robot.upper, strict=True)):
            bounds.setLow(i, float(lo))
            bounds.setHigh(i, float(hi))
        space.setBounds(bounds)
        ss = og.SimpleSetup(space)
        ss.setStateValidityChecker(lambda s: checker.valid(np.array([s[i] for i in range(7)])))
        si = ss.getSpaceInformation()
        # resolution is a fraction of the space's extent; ~0.01 rad steps between checks
        si.setStateValidityCheckingResolution(resolution / space.getMaximumExtent())
        start, goal = space.allocState(), space.allocState()
        for i in range(7):
            start[i] = float(q_start[i])
            goal[i] = float(q_goal[i])
        ss.setStartAndGoalStates(start, goal)
        ss.setPlanner(og.RRTConnect(si))
        for _ in range(3):
            left = float(time_limit) - (time.perf_counter() - t0)
            if left <= 0:
                break
            ss.clear()
            status = ss.solve(left)
            name = status.asString().lower().replace(" ", "_")
            if not bool(status) or "exact" not in name:
                return PlanResult(None, time.perf_counter() - t0, "timeout" if "approx" in name or "timeout" in name
                                  else name, checker.checks)
            raw = ss.getSolutionPath().getStateCount()
            ss.simplifySolution(float(simplify_time))
            sol = ss.getSolutionPath()
            path = [np.array([sol.getState(k)[i] for i in range(7)]) for k in range(sol.getStateCount())]
            path = shortcut(checker, path, resolution)
            # OMPL checks motions at its own subdivision: a segment can graze an obstacle between its samples.
            # Checked again at half the step, a path that grazes is planned anew (a few percent of plans)
            if all(_segment_free(checker, a, b, 0.5 * resolution) for a, b in zip(path[:-1], path[1:],
                                                                                strict=True)):
                return PlanResult(path, time.perf_counter() - t0, "exact", checker.checks, raw)
        return PlanResult(None, time.perf_counter() - t0, "timeout", checker.checks)
    finally:
        checker.set_config(saved)


def _segment_free(checker: CollisionChecker, a: np.ndarray, b: np.ndarray, resolution: float) -> bool:
    n = max(2, int(np.ceil(np.abs(b - a).max() / resolution)) + 1)
    return all(checker.valid(a + (b - a) * t) for t in np.linspace(0, 1, n)[1:-1])


def shortcut(checker: CollisionChecker, path: list[np.ndarray], resolution: float = 0.01,
             passes: int = 2) -> list[np.ndarray]:
    """Greedy shortcutting: from each waypoint jump to the farthest one reachable in a straight line."""
    for _ in range(passes):
        if len(path) <= 2:
            break
        out = [path[0]]
        i = 0
        while i < len(path) - 1:
            j = len(path) - 1
            while j > i + 1 and not _segment_free(checker, path[i], path[j], resolution):
                j -= 1
            out.append(path[j])
            i = j
        if len(out) == len(path):
            break
        path = out
    return path


def interpolate(path: list[np.ndarray], max_step: float) -> list[np.ndarray]:
    """Densify a joint path so no joint moves more than ``max_step`` rad between points."""
    out = [np.asarray(path[0], float)]
    for a, b in zip(path[:-1], path[1:], strict=True):
        n = max(1, int(np.ceil(np.abs(b - a).max() / max_step)))
        out.extend(a + (b - a) * t for t in np.linspace(0, 1, n + 1)[1:])
    return out
