"""EVALUATION CODE (privileged): judge one open-benchmark episode from the simulator's scene.json only.

1. Which object did the method move? The perceived object it chose is matched to the ground-truth
   object most of its fused surface points lie on (within 1.5 cm of the true mesh). Moving any
   other object is a failure, whatever the pose.
2. The predicted world motion is applied to that object's true scanned pose, the object is put
   there in PyBullet (penetration recorded) and let settle for a second (settling distance
   recorded); the episode's predicate is tested on the settled pose.

Every failure gets one cause, so the report can group them: ``refused`` (the instruction was not
understood), ``perception`` / ``imagination`` / ``error`` (a stage failed), ``wrong object``,
``unstable`` (the asked-for pose satisfied the goal but did not survive settling) and ``wrong pose``.
"""

from __future__ import annotations

import functools
import json
from typing import Any

import numpy as np

MATCH_DISTANCE = 0.015


@functools.lru_cache(maxsize=256)
def _surface(shape_json: str) -> np.ndarray:
    import trimesh

    from dream2real.sim.assets import generate

    mesh = generate(json.loads(shape_json)).mesh
    pts, _ = trimesh.sample.sample_surface(mesh, 4000, seed=0)
    return np.vstack([np.asarray(pts, float), np.asarray(mesh.vertices, float)])


def match_object(points: np.ndarray, gt: dict[str, Any]) -> tuple[str | None, float]:
    """(the ground-truth object most of ``points`` lie on, the fraction that do), or (None, 0)."""
    from scipy.spatial import cKDTree
    from scipy.spatial.transform import Rotation

    pts = np.asarray(points, float)
    if len(pts) == 0:
        return None, 0.0
    if len(pts) > 3000:
        pts = pts[np.random.default_rng(0).choice(len(pts), 3000, replace=False)]
    best, frac = None, 0.0
    for o in gt["objects"]:
        R = Rotation.from_quat(o["quaternion"]).as_matrix()
        surf = _surface(json.dumps(o["shape"], sort_keys=True)) @ R.T + np.asarray(o["position"], float)
        d, _ = cKDTree(surf).query(pts, distance_upper_bound=MATCH_DISTANCE)
        f = float(np.mean(np.isfinite(d)))
        if f > frac:
            best, frac = o["name"], f
    return best, frac


def moved_object(model: Any, movable_id: int, gt: dict[str, Any]) -> tuple[str | None, float]:
    """The ground-truth object that the method's chosen (perceived) object is, and the fraction of its points on it."""
    obj = next((o for o in model.objects if o.id == movable_id), None)
    return match_object(obj.points if obj is not None else np.zeros((0, 3)), gt)


def judge_episode(task: Any, gt: dict[str, Any], model: Any, movable_id: int, motion: np.ndarray,
                  settler: Any) -> tuple[bool, dict[str, Any]]:
    """(success, detail) of one episode whose method moved perceived object ``movable_id`` by ``motion``."""
    moved, frac = moved_object(model, movable_id, gt)
    detail: dict[str, Any] = {"moved_object": moved, "match_fraction": round(frac, 3), "expected": task.movable}
    return judge_motion(task, gt, moved, motion, settler, detail)


def judge_motion(task: Any, gt: dict[str, Any], moved: str | None, motion: np.ndarray, settler: Any,
                 detail: dict[str, Any]) -> tuple[bool, dict[str, Any]]:
    """Apply ``motion`` to ground-truth object ``moved``, settle it and test the predicate (also for re-judging)."""
    from dream2real.benchmark.success import evaluate, gt_object, predicted_true_pose

    if moved != task.movable:
        return False, {**detail, "cause": "wrong object"}
    start = gt_object(gt, moved)
    pos, quat = predicted_true_pose(start, motion)
    asked = evaluate(task.success, gt, moved, pos, quat)
    before = evaluate(task.success, gt, moved, np.asarray(start["position"], float),
                      np.asarray(start["quaternion"], float))
    settled = settler.settle(moved, pos, quat)
    outcome = evaluate(task.success, gt, moved, settled.position, settled.quaternion)
    detail = {**detail, **outcome.to_dict(), **settled.to_dict(), "asked_success": bool(asked.success),
              "already_satisfied": bool(before.success), "goal_position": np.round(pos, 5).tolist()}
    if not outcome.success:
        detail["cause"] = "unstable" if asked.success else "wrong pose"
    return bool(outcome.success), detail


def cause_of_error(stage: str, message: str) -> str:
    """The failure cause of a run that raised in ``stage``."""
    if stage == "language":
        return "refused"
    if stage in ("perception", "imagination", "scan"):
        return stage
    return "error"
