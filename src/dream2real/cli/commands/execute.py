"""``dream2real execute``: pick and place the goal of an ``imagine`` run with the simulated Panda."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "execute"
HELP = "pick and place a run's goal pose with the simulated Panda (suction grasp, IK, RRT-Connect)"
DESCRIPTION = (HELP + ". Reads RUN/result.json (from `dream2real imagine`) and SCAN's scene model, rebuilds the "
               "simulated world of SCAN, executes, and writes execution.json, before/after images, motion.gif and "
               "an execution section of the report into RUN.")
ORDER = 60


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scan", type=Path, help="simulated scan folder (with scene.json)")
    parser.add_argument("run", type=Path, help="run folder written by `dream2real imagine`")
    parser.add_argument("--grasp-planner", default="suction", help="grasp planner back-end (default: suction)")
    parser.add_argument("--plan-time", type=float, default=3.0, help="RRT-Connect time limit per segment (s)")
    parser.add_argument("--max-goals", type=int, default=50, help="goal candidates checked for reachability")
    parser.add_argument("--no-gif", action="store_true", help="do not record motion.gif (faster)")


def add_execution_summary(rec: dict) -> str:
    err = rec.get("position_error_m")
    parts = [f"outcome: {rec['outcome']} ({rec['message']})"]
    if err is not None:
        parts.append(f"position error {err * 100:.2f} cm, orientation error {rec['orientation_error_deg']:.1f} deg")
    parts.append(f"{rec['goals_unreachable']} of {rec['goals_considered']} goal candidates unreachable and removed")
    if rec.get("in_success_region") is not None:
        parts.append("inside the task's success region" if rec["in_success_region"]
                     else "outside the task's success region")
    return "; ".join(parts)


def run(args: argparse.Namespace) -> int:
    from dream2real.errors import UserError
    from dream2real.execution import GRASP_PLANNERS, ExecutionConfig, execute_run

    if args.plan_time <= 0 or args.max_goals < 1:
        raise UserError("--plan-time must be > 0 and --max-goals >= 1")
    GRASP_PLANNERS.get(args.grasp_planner)  # unknown names fail before any work
    cfg = ExecutionConfig(grasp_planner=args.grasp_planner, plan_time_s=args.plan_time, max_goals=args.max_goals)
    rec = execute_run(args.scan, args.run, cfg, gif=not args.no_gif)
    print(add_execution_summary(rec))
    print(f"wrote {args.run / 'execution.json'} and images to {args.run}")
    return 0 if rec["outcome"] == "success" else 1
