"""``dream2real execute``: pick and place the goal of an ``imagine`` run with the simulated Panda."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "execute"
HELP = "pick and place a run's goal pose with the simulated Panda (suction or its two fingers, IK, RRT-Connect)"
DESCRIPTION = (HELP + ". Reads RUN/result.json (from `dream2real imagine`) and SCAN's scene model, rebuilds the "
               "simulated world of SCAN, executes, and writes execution.json, before/after images, motion.gif and "
               "an execution section of the report into RUN.")
ORDER = 60
INPUTS = ("scan",)  # paths it reads (no output may touch them)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from dream2real.config import Dream2RealConfig
    from dream2real.utils.config import add_options

    parser.add_argument("scan", type=Path, help="simulated scan folder (with scene.json)")
    parser.add_argument("run", type=Path, help="run folder written by `dream2real imagine`")
    parser.add_argument("--no-gif", action="store_true", help="do not record motion.gif (faster)")
    add_options(parser, Dream2RealConfig, ("execution",))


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
    from dream2real.config import Dream2RealConfig
    from dream2real.execution import GRASP_PLANNERS, Outcome
    from dream2real.pipeline import CONFIG_FILE, Pipeline
    from dream2real.utils.config import from_args

    cfg, chosen = from_args(Dream2RealConfig, args, base=args.run / CONFIG_FILE)  # the run's own config first
    from dream2real.execution.hands import HANDS

    HANDS.get(cfg.execution.hand)  # unknown names fail before any work
    if cfg.execution.grasp_planner:
        GRASP_PLANNERS.get(cfg.execution.grasp_planner)
    rec = Pipeline(cfg, chosen).execute(args.scan, args.run, gif=not args.no_gif)
    print(add_execution_summary(rec))
    print(f"wrote {args.run / 'execution.json'} and images to {args.run}")
    return 0 if rec["outcome"] == Outcome.SUCCESS else 1
