"""Execution: goal pose -> suction grasp, IK, RRT-Connect, pick and place in PyBullet, measured result.

Public API::

    from dream2real.execution import ExecutionConfig, Outcome, PickPlace, execute_run
    result = PickPlace(world, ExecutionConfig()).run(points, normals, [goal_transform, ...])
    result.outcome is Outcome.SUCCESS                 # a str enum: == "success" works too
    record = execute_run(scan_root, run_dir)          # acts on a result of `imagine`

Grasp planners are registered in :data:`dream2real.execution.grasp.GRASP_PLANNERS`.
"""

from __future__ import annotations

import importlib
from typing import Any

from dream2real.execution.config import ExecutionConfig

# the rest loads on first use (PyBullet, scipy): the config tree imports ExecutionConfig for every command's --help
_LAZY = {"GRASP_PLANNERS": "grasp", "GraspCandidate": "grasp", "GraspPlanner": "grasp", "SuctionGraspPlanner": "grasp",
         "PickPlace": "pick_place", "ExecutionResult": "result", "Outcome": "result", "pose_error": "result",
         "execute_run": "run", "read_result": "run"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["GRASP_PLANNERS", "ExecutionConfig", "ExecutionResult", "GraspCandidate", "GraspPlanner", "Outcome",
           "PickPlace", "SuctionGraspPlanner", "execute_run", "pose_error", "read_result"]
