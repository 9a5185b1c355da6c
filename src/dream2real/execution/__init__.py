"""Execution: goal pose -> suction grasp, IK, RRT-Connect, pick and place in PyBullet, measured result.

Public API::

    from dream2real.execution import ExecutionConfig, Outcome, PickPlace, execute_run
    result = PickPlace(world, ExecutionConfig()).run(points, normals, [goal_transform, ...])
    result.outcome is Outcome.SUCCESS                 # a str enum: == "success" works too
    record = execute_run(scan_root, run_dir)          # acts on a result of `imagine`

Grasp planners are registered in :data:`dream2real.execution.grasp.GRASP_PLANNERS`.
"""

from __future__ import annotations

from dream2real.execution.config import ExecutionConfig
from dream2real.execution.grasp import GRASP_PLANNERS, GraspCandidate, GraspPlanner, SuctionGraspPlanner
from dream2real.execution.pick_place import PickPlace
from dream2real.execution.result import ExecutionResult, Outcome, pose_error
from dream2real.execution.run import execute_run, read_result

__all__ = ["GRASP_PLANNERS", "ExecutionConfig", "ExecutionResult", "GraspCandidate", "GraspPlanner", "Outcome",
           "PickPlace", "SuctionGraspPlanner", "execute_run", "pose_error", "read_result"]
