"""What a pick-and-place produced: its outcome, the result of each step, and the record they make.

The steps of :class:`~dream2real.execution.pick_place.PickPlace` each return one of the dataclasses
here (:class:`GraspChoice` -> :class:`MotionPlan` -> :class:`ExecutionTrace` -> :class:`Measurement`);
a step that cannot be done raises :class:`StepFailed` with its :class:`Outcome`.
:class:`ExecutionResult` is built from them and is what ``execution.json`` records.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.spatial.transform import Rotation

if TYPE_CHECKING:
    from dream2real.execution.grasp import GraspCandidate
    from dream2real.execution.planning import PlanResult


class Outcome(str, Enum):
    """How a pick-and-place ended. A ``str`` so that records and ``outcome == "success"`` keep working."""

    SUCCESS = "success"
    MISSED_GOAL = "missed_goal"
    NO_GRASP_CANDIDATES = "no_grasp_candidates"
    NO_REACHABLE_GRASP = "no_reachable_grasp"
    NO_PLAN = "no_plan"
    NO_CONTACT = "no_contact"
    SLIPPED = "slipped"
    BLOCKED = "blocked"  # the held object was stopped on its way, and a second way was not found

    def __str__(self) -> str:  # f-strings and print show "success", not "Outcome.SUCCESS", on every Python
        return self.value


def pose_dict(T: np.ndarray) -> dict[str, Any]:
    return {"position": np.round(T[:3, 3], 5).tolist(),
            "quaternion": np.round(Rotation.from_matrix(T[:3, :3]).as_quat(), 6).tolist()}


def up_angle(a: np.ndarray, b: np.ndarray) -> float:
    """Degrees between the object's directions that point up in two poses (4x4): 0 the same way up, 180 over."""
    ua, ub = a[:3, :3].T @ np.array([0.0, 0.0, 1.0]), b[:3, :3].T @ np.array([0.0, 0.0, 1.0])
    return float(np.degrees(np.arccos(np.clip(ua @ ub, -1.0, 1.0))))


def pose_error(achieved: np.ndarray, goal: np.ndarray) -> tuple[float, float]:
    """Position (m) and orientation (deg) error between two 4x4 poses."""
    dp = float(np.linalg.norm(achieved[:3, 3] - goal[:3, 3]))
    dr = Rotation.from_matrix(achieved[:3, :3]) * Rotation.from_matrix(goal[:3, :3]).inv()
    return dp, float(np.rad2deg(dr.magnitude()))


@dataclass
class GraspChoice:
    """Step 1: the grasp (and cup roll) that reaches the best-ranked goal, with the poses and IK of the motion.

    Tool poses are of ``panda_grasptarget``; each ``q_*`` is the IK solution of the pose of the same name.
    """

    grasp: GraspCandidate
    yaw: float  # roll of the cup about the approach (rad)
    body: int  # the simulated body under the grasp point, for planning; execution matches by contact
    tool_to_object: np.ndarray  # (4, 4) the object in the tool frame while held
    goal_index: int  # the chosen goal among the candidates (0 = imagine's best)
    goal_pose: np.ndarray  # (4, 4) where the object should end up: goal motion @ its pose at the start
    goals_unreachable: int  # goal candidates the chosen grasp cannot reach (removed)
    place_raise_m: float  # how far the place pose is raised above the goal to clear the scene
    T_pregrasp: np.ndarray
    T_grasp: np.ndarray  # the fingertips (the cup) at the surface point
    T_press: np.ndarray  # where the tool is commanded at the grasp (contact_offset along the approach)
    T_lift: np.ndarray
    T_preplace: np.ndarray
    T_place: np.ndarray  # raised by place_raise_m; execution re-solves it from the grasp as actually held
    q_pregrasp: np.ndarray
    q_grasp: np.ndarray  # solves T_press
    q_lift: np.ndarray
    q_preplace: np.ndarray
    q_place: np.ndarray
    # the way in grazes what the object comes to rest against, as deep as the place pose may (none reached without)
    grazing: bool = False
    # a pick out of a confined place: off the support by T_rise, then out level to T_lift (None: straight up)
    T_rise: np.ndarray | None = None
    q_rise: np.ndarray | None = None

    def record(self) -> dict[str, Any]:
        return {**self.grasp.to_dict(), "yaw_deg": round(float(np.rad2deg(self.yaw)), 1),
                "tool_pose": pose_dict(self.T_grasp)}


@dataclass
class MotionPlan:
    """Step 2: the free-space segments, planned before the arm moves (the short ones are straight lines)."""

    home_to_pregrasp: PlanResult
    lift_to_preplace: PlanResult  # with the object held

    def segments(self) -> dict[str, PlanResult]:
        return {"home_to_pregrasp": self.home_to_pregrasp, "lift_to_preplace": self.lift_to_preplace}

    def failed(self) -> tuple[str, PlanResult] | None:
        """The first segment without a path, if any."""
        return next(((name, pr) for name, pr in self.segments().items() if pr.path is None), None)

    def record(self) -> list[dict[str, Any]]:
        return [{"segment": name, "status": pr.status, "time_s": round(pr.time_s, 4),
                 "waypoints": len(pr.path) if pr.path else 0, "collision_checks": pr.checks}
                for name, pr in self.segments().items()]


@dataclass
class ExecutionTrace:
    """Step 3: what happened under physics. Filled in as it goes, so a failure reports how far it got."""

    contact: bool = False  # the cup found a surface at the grasp point
    body: int | None = None  # the body it touched (and held)
    attached: bool = False
    released: bool = False
    q_place: np.ndarray | None = None  # the place configuration executed
    lowered_m: float = 0.0  # how far below the place pose the object was lowered until it touched
    final_arm: str = "home"  # "home", or "above_scene" when no free path home was found
    sim_steps: int = 0
    rest_pose: np.ndarray | None = None  # where a slipped object came to rest
    # the carry was stopped by the scene and planned again from where the arm backed off: that plan's record
    carry_again: dict[str, Any] | None = None


@dataclass
class Measurement:
    """Step 4: the achieved pose of the object at rest against its goal."""

    achieved_pose: np.ndarray
    goal_pose: np.ndarray
    position_error_m: float
    orientation_error_deg: float
    place_raise_m: float  # released this far above the goal (the error is still against the goal itself)
    other_body: bool  # the cup attached to a different body than the planned one
    # which way up: the angle between the object's directions that point up at rest and at the goal, and how far
    # the goal tilts the object from how it stood at the start (0 for a goal that only moves or turns it)
    tilt_error_deg: float = 0.0
    goal_tilt_deg: float = 0.0
    # the same angle up to the object's perceived symmetry (none for a ball, the axis's for a can rolled about
    # it), for every goal; None where the symmetry is not known (the hand used without a perceived model)
    rest_tilt_deg: float | None = None

    def verdict(self, success_tol_m: float, tilt_tol_deg: float = 25.0) -> tuple[Outcome, str]:
        if self.position_error_m > success_tol_m:
            return Outcome.MISSED_GOAL, (f"placed {self.position_error_m * 100:.1f} cm from the goal (tolerance "
                                         f"{success_tol_m * 100:.1f} cm)")
        # a goal that turns the object over or onto its side is met only the right way up (where it is does not
        # say: a can upright and upside down stand on the same spot); a ball's tilt is never asked about
        if self.goal_tilt_deg > 30.0 and self.tilt_error_deg > tilt_tol_deg:
            return Outcome.MISSED_GOAL, (f"placed at the goal but resting {self.tilt_error_deg:.0f} deg from the "
                                         f"goal's way up (tolerance {tilt_tol_deg:.0f} deg)")
        # a goal that only moves the object is not met either by one that ends leaning (a box on a rim it caught)
        if self.rest_tilt_deg is not None and self.rest_tilt_deg > tilt_tol_deg:
            return Outcome.MISSED_GOAL, (f"placed at the goal's position but resting tilted {self.rest_tilt_deg:.0f} "
                                         f"deg from the goal's way up (tolerance {tilt_tol_deg:.0f} deg)")
        note = "note: the cup attached to a different body than the planned one" if self.other_body else ""
        return Outcome.SUCCESS, note or "placed at the goal"


class StepFailed(Exception):
    """A step that could not be done: the run's outcome, why, and the failing step's partial result."""

    def __init__(self, outcome: Outcome, message: str, partial: MotionPlan | ExecutionTrace | None = None) -> None:
        super().__init__(f"{outcome.value}: {message}")
        self.outcome = outcome
        self.message = message
        self.partial = partial


@dataclass
class ExecutionResult:
    outcome: Outcome
    message: str
    grasp: dict[str, Any] | None = None
    goal_index: int | None = None  # index of the chosen goal among the candidates (0 = imagine's best)
    goals_considered: int = 0
    goals_unreachable: int = 0
    grasps_considered: int = 0
    place_raise_m: float = 0.0  # how far the place pose was raised above the goal to clear the scene
    way_in_grazes: bool = False  # no goal was reached with a way in free of what the object comes to rest against
    confined_pick: bool = False  # no grasp from above was reachable: picked from its side and backed out level
    lowered_m: float = 0.0  # how far below the place pose it was lowered until it touched, before release
    planning: list[dict[str, Any]] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)
    goal_pose: dict[str, Any] | None = None
    achieved_pose: dict[str, Any] | None = None
    position_error_m: float | None = None
    orientation_error_deg: float | None = None
    object_body: int | None = None
    final_arm: str = "home"
    tool_path: list[list[float]] = field(default_factory=list, repr=False)  # the tool point over the run (m)
    frames: list[np.ndarray] = field(default_factory=list, repr=False)
    # the closed loop: what the wrist camera saw after each attempt, and the attempts (when there were two)
    sighting: dict[str, Any] | None = None
    attempts: list[dict[str, Any]] = field(default_factory=list)
    regrasp: dict[str, Any] | None = None  # the intermediate pose and its step, when the goal needed a regrasp
    grasps_given_up: list[str] = field(default_factory=list)  # each grasp tried before the last, and why it failed
    no_goal_reached: bool = False  # a grasp was reachable, but no goal with it (run.py then tries side grasps)

    @property
    def executed(self) -> bool:
        """The arm moved the object and let it go (it may lie anywhere now)."""
        return self.outcome in (Outcome.SUCCESS, Outcome.MISSED_GOAL, Outcome.SLIPPED, Outcome.BLOCKED)

    def summary(self) -> dict[str, Any]:
        return {"outcome": Outcome(self.outcome).value, "message": self.message, "goal_index": self.goal_index,
                "position_error_m": self.position_error_m, "orientation_error_deg": self.orientation_error_deg,
                "sighting": self.sighting}

    def __post_init__(self) -> None:
        self.outcome = Outcome(self.outcome)  # a plain string from older callers still gets checked

    @classmethod
    def from_steps(cls, outcome: Outcome, message: str, *, goals_considered: int, grasps_considered: int,
                   choice: GraspChoice | None = None, plan: MotionPlan | None = None,
                   trace: ExecutionTrace | None = None, measurement: Measurement | None = None,
                   timings: dict[str, float] | None = None,
                   frames: list[np.ndarray] | None = None,
                   tool_path: list[list[float]] | None = None) -> ExecutionResult:
        """The record of a run from the results of the steps it got through (None: not reached)."""
        res = cls(outcome, message, goals_considered=goals_considered, grasps_considered=grasps_considered,
                  timings=dict(timings or {}), frames=frames if frames is not None else [],
                  tool_path=list(tool_path or []))
        if choice is not None:
            res.grasp = choice.record()
            res.goal_index = choice.goal_index
            res.goals_unreachable = choice.goals_unreachable
            res.place_raise_m = choice.place_raise_m
            res.way_in_grazes = choice.grazing
            res.confined_pick = choice.T_rise is not None
            res.goal_pose = pose_dict(choice.goal_pose)
        if plan is not None:
            res.planning = plan.record()
        if trace is not None:
            res.object_body = trace.body
            res.final_arm = trace.final_arm
            res.lowered_m = round(float(trace.lowered_m), 4)
            if trace.carry_again is not None:
                res.planning.append(trace.carry_again)
            if trace.rest_pose is not None:
                res.achieved_pose = pose_dict(trace.rest_pose)
        if measurement is not None:
            res.achieved_pose = pose_dict(measurement.achieved_pose)
            res.position_error_m = measurement.position_error_m
            res.orientation_error_deg = measurement.orientation_error_deg
        return res

    def to_dict(self) -> dict[str, Any]:
        d = {k: v for k, v in self.__dict__.items() if k != "frames"}
        d["outcome"] = Outcome(self.outcome).value  # the plain string on disk, whatever json would make of an enum
        d["num_frames"] = len(self.frames)
        return d
