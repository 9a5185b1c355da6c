"""Regrasping: when no single grasp realises the goal, go through an intermediate resting pose.

A goal that turns the object over (a can or a jar stood on its lid, a box on its side) often has no grasp that
is reachable both where the object is and at the goal: suction takes it from above, and from above the cup
would have to end under it. The object is then put down in between, on the spot it already occupies (free by
construction), in one of its stable resting poses (the convex hull's resting faces, trimesh), taken again with
another grasp and placed at the goal: two pick-and-places, the fewest that can help. An intermediate pose is
chosen only when both steps are checked reachable before anything moves (the second with the object put
there for the check), preferring those that leave the least turn to make after it; after the first step the
wrist camera finds where the object came to rest, and the second starts from there.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from dream2real.execution.result import ExecutionResult, Outcome, StepFailed

if TYPE_CHECKING:
    from dream2real.execution.pick_place import PickPlace


@dataclass
class Intermediate:
    """A resting pose on the object's own spot, as a motion from its scan pose."""

    motion: np.ndarray  # (4, 4)
    turn_deg: float  # the rotation left between it and the goal
    probability: float  # trimesh's quasi-static probability of this resting face


def resting_rotations(points: np.ndarray, min_probability: float = 0.02,
                      join_deg: float = 15.0) -> list[tuple[np.ndarray, float]]:
    """The rotations (3x3, world frame) that stand the object's convex hull on each of its stable faces, most
    probable first, with the probability of resting so.

    The faces of a rounded side (a can or a bottle lying: dozens of hull facets, a percent or two each) are one
    way of resting: faces whose downward directions, in the object's frame, chain within ``join_deg`` of each
    other are joined, their probabilities summed, the likeliest face standing for them."""
    import trimesh
    from scipy.sparse.csgraph import connected_components

    hull = trimesh.Trimesh(np.asarray(points, float)).convex_hull
    if hull.volume <= 1e-9:
        return []
    transforms, probs = hull.compute_stable_poses()
    if not len(transforms):
        return []
    rots = np.asarray(transforms)[:, :3, :3]
    down = np.einsum("nji,j->ni", rots, np.array([0.0, 0.0, -1.0]))  # R^T (0, 0, -1): the face, object frame
    near = down @ down.T > np.cos(np.radians(join_deg))
    _, group = connected_components(near, directed=False)
    out = []
    for g in np.unique(group):
        members = np.flatnonzero(group == g)
        best = members[np.argmax(probs[members])]
        out.append((rots[best], float(probs[members].sum())))
    out.sort(key=lambda rp: -rp[1])
    return [(R, p) for R, p in out if p >= min_probability]


def intermediates(points: np.ndarray, goal: np.ndarray, yaw_steps: int = 12, lift: float = 0.003,
                  min_turn_deg: float = 15.0) -> list[Intermediate]:
    """Resting poses at the object's own place (its centroid's x-y, its lowest point where it is now, plus
    ``lift``), each at the yaw about the vertical that comes closest to the goal's orientation and at the yaw
    that is a half turn from it; those within ``min_turn_deg`` of the pose the object has now are left out (that
    is no regrasp). Ordered by the turn left to the goal, then by probability."""
    pts = np.asarray(points, float)
    c0 = pts.mean(0)
    z0 = float(pts[:, 2].min())
    Rg = np.asarray(goal[:3, :3], float)
    yaws = Rotation.from_euler("z", np.linspace(0.0, 2 * np.pi, yaw_steps, endpoint=False)[:, None]).as_matrix()
    out: list[Intermediate] = []
    for Rs, prob in resting_rotations(pts):
        turns = np.array([np.degrees(Rotation.from_matrix(Rg @ (Ry @ Rs).T).magnitude()) for Ry in yaws])
        best = int(np.argmin(turns))
        for k in (best, (best + yaw_steps // 2) % yaw_steps):
            R = yaws[k] @ Rs
            if np.degrees(Rotation.from_matrix(R).magnitude()) < min_turn_deg:
                continue
            q = (pts - c0) @ R.T
            M = np.eye(4)
            M[:3, :3] = R
            # x -> R (x - c0) + its new centre: the same x-y, its lowest point back on what it stands on
            M[:3, 3] = np.array([c0[0], c0[1], z0 - float(q[:, 2].min()) + lift]) - R @ c0
            out.append(Intermediate(M, float(turns[k]), prob))
    out.sort(key=lambda i: (round(i.turn_deg / 15.0), -i.probability))
    return out


def _moved(points: np.ndarray, normals: np.ndarray, M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return points @ M[:3, :3].T + M[:3, 3], normals @ M[:3, :3].T


def _from(goals: list[np.ndarray], M: np.ndarray) -> list[np.ndarray]:
    """The goals (motions from the scan pose) as motions from where ``M`` put the object."""
    inv = np.linalg.inv(M)
    return [G @ inv for G in goals]


def _second_step_reachable(pick: PickPlace, body: int, M: np.ndarray, points: np.ndarray, normals: np.ndarray,
                           goals: list[np.ndarray], q_home: np.ndarray) -> bool:
    """Whether, with the object put at the intermediate pose ``M`` for the check, a grasp there reaches a goal."""
    pose0 = dict(pick._pose0)
    T = M @ pose0[body]
    pick._pose0[body] = T
    pick.p.resetBasePositionAndOrientation(body, *pick._pos_quat(T), physicsClientId=pick.cid)
    try:
        grasps = pick.grasp_candidates(*_moved(points, normals, M))
        pick.choose_grasp(grasps, _from(goals, M), q_home)
        return True
    except StepFailed:
        return False
    finally:
        pick._pose0 = pose0
        pick._reset_body(body)
        pick.robot.set_joints(q_home)


def plan_intermediate(pick: PickPlace, points: np.ndarray, normals: np.ndarray, goals: list[np.ndarray],
                      tries: int, budget: int) -> Intermediate | None:
    """The first intermediate pose (best ordered) that one grasp reaches from where the object is and another
    grasp reaches the goal from; None when none of ``tries`` checked within ``budget`` goal placements does
    (a count, not seconds: the same run ends the same way on a loaded machine)."""
    q_home = pick.robot.joints()
    pick._pose0 = {b: pick.body_pose(b) for b in pick.bodies}
    try:
        grasps = pick.grasp_candidates(points, normals)
    except StepFailed:
        return None
    left = intermediates(points, goals[0])
    start = pick.placements_checked
    for _ in range(tries):
        if not left or pick.placements_checked - start > budget:
            break
        try:
            first = pick.choose_grasp(grasps, [i.motion for i in left], q_home)
        except StepFailed:
            return None  # no intermediate pose is reachable from where the object is
        pick_i = left.pop(first.goal_index)
        if _second_step_reachable(pick, first.body, pick_i.motion, points, normals, goals, q_home):
            return pick_i
    return None


def regrasp(pick: PickPlace, points: np.ndarray, normals: np.ndarray, goals: list[np.ndarray],
            look, tries: int = 6, budget: int = 3000, max_intermediates: int = 2) -> ExecutionResult | None:
    """Pick and place through an intermediate resting pose; None when none makes the goal reachable (nothing
    has moved then). ``look(motion)`` returns the wrist camera's sighting of the object (a
    :class:`~dream2real.execution.closed_loop.Sighting`, motions from the scan pose) where ``motion`` put it.

    One intermediate pose first (two pick-and-places). Where the object comes to rest is not exactly where it
    was put, and from there the goal can be out of reach after all: then one more intermediate pose from
    where it lies, up to ``max_intermediates``."""
    t0 = time.perf_counter()
    start = pick.placements_checked
    q_home = np.array(pick.home_joints, float)
    M = np.eye(4)  # the object's scan pose -> where it is now
    steps: list[dict] = []
    attempts: list[dict] = []
    result: ExecutionResult | None = None
    for _ in range(max_intermediates):
        here_p, here_n = _moved(points, normals, M)
        inter = plan_intermediate(pick, here_p, here_n, _from(goals, M), tries,
                                  budget - (pick.placements_checked - start))
        if inter is None:
            break
        first = pick.run(here_p, here_n, [inter.motion])
        put = inter.motion @ M  # where it was put, from its scan pose
        step = {"intermediate_motion": np.round(put, 6).tolist(),
                "turn_left_deg": round(inter.turn_deg, 1), "resting_probability": round(inter.probability, 3),
                "outcome": Outcome(first.outcome).value}
        steps.append(step)
        if not first.executed:  # not let go anywhere new: the object is where the last step left it
            attempts.append(first.summary())
            first.message = f"regrasp: the step to an intermediate pose failed: {first.message}"
            result = first
            break
        seen = look(put)
        first.sighting = seen.to_dict()
        attempts.append(first.summary())
        pick.move_to(q_home)
        # where the wrist camera sees it; if it could not, where it was put (lowered onto its own spot)
        M = seen.motion if seen.motion is not None else put
        step["sighted"] = seen.motion is not None
        result = pick.run(*_moved(points, normals, M), _from(goals, M))
        if result.outcome is Outcome.NO_REACHABLE_GRASP and seen.motion is not None:
            # a registration off by a centimetre puts every grasp beside the object: from where it was put
            alt = pick.run(*_moved(points, normals, put), _from(goals, put))
            if alt.outcome is not Outcome.NO_REACHABLE_GRASP:
                result, M, step["sighted"] = alt, put, False
        if result.executed and result.goal_index is not None:
            pick.measure_from_scan(result, goals[result.goal_index])
        attempts.append(result.summary())
        if not result.executed:
            result.object_body = first.object_body  # it lies at the intermediate pose
        if result.outcome is not Outcome.NO_REACHABLE_GRASP:
            break
    if result is None:
        return None
    result.attempts = attempts
    result.regrasp = {"steps": steps, "seconds": round(time.perf_counter() - t0, 2)}
    result.frames = pick.frames
    result.tool_path = pick.tool_path
    turns = ", ".join(f"{s['turn_left_deg']:.0f}" for s in steps)
    result.message = f"regrasp through {len(steps)} intermediate pose{'s' if len(steps) > 1 else ''} " \
                     f"({turns} deg left to turn): {result.message}"
    return result
