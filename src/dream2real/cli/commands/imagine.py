"""``dream2real imagine``: scan + instruction -> goal pose, heatmap, renders and report."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "imagine"
HELP = "imagine rearrangements of a scanned scene and pick the best goal pose for an instruction"
ORDER = 50
INPUTS = ("scan", "config")  # paths it reads (no output may touch them)
DESCRIPTION = (HELP + ". Uses the scan's perceived scene model (from `dream2real perceive`; built on first use). "
               "Writes result.json (goal position/quaternion/transform of the movable object's frame: origin at "
               "its scanned centroid, world axes), config.yaml (the whole config, to rerun with --config), "
               "heatmap.png, best.png, topk.png and report.html.")
SECTIONS = ("perception", "language", "imagination")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from dream2real.config import Dream2RealConfig
    from dream2real.utils.config import add_options

    parser.add_argument("scan", type=Path, help="scan folder (its scene model is built on first use and cached)")
    parser.add_argument("instruction", help='what to do, e.g. "put the apple inside the bowl"')
    parser.add_argument("--out", required=True, type=Path, help="output run folder")
    parser.add_argument("--grid", default=None,
                        help="preset shopping | pool | shelf | default (the default without --config), or NXxNYxNZ "
                             "(e.g. 60x60x5); sets imagination.grid and, for a preset, imagination.orientations")
    parser.add_argument("--rebuild", action="store_true", help="build the scan's scene model again")
    parser.add_argument("--overwrite", action="store_true", help="replace a non-empty output folder")
    add_options(parser, Dream2RealConfig, SECTIONS)


def pipeline_from_args(args: argparse.Namespace):
    """The Pipeline of a command: config file, then --grid, then --set and the named options."""
    from dream2real.config import Dream2RealConfig
    from dream2real.imagination.config import parse_grid
    from dream2real.pipeline import Pipeline
    from dream2real.utils.config import apply, from_args, options_given

    cfg, chosen = from_args(Dream2RealConfig, args)
    # without a config file the command starts from the "default" grid preset (60x60x5, 8 yaws), as it always has
    preset = getattr(args, "grid", None) or (None if getattr(args, "config", None) else "default")
    if preset:
        shape, ori = parse_grid(preset)
        grid = {"imagination.grid": shape, **({"imagination.orientations": ori} if ori else {})}
        cfg = apply(cfg, {**grid, **options_given(args)})  # explicit options win over the preset
        chosen |= set(grid)
    return Pipeline(cfg, chosen)


def run(args: argparse.Namespace) -> int:
    from dream2real.utils.io import check_output_dir

    check_output_dir(args.out, args.overwrite)
    pipe = pipeline_from_args(args)
    plan = pipe.plan(args.scan, args.instruction, rebuild=args.rebuild)
    pipe.write(plan.result, args.out, args.scan, args.instruction, overwrite=args.overwrite)
    result = plan.result
    p, q = result.goal_position, result.goal_quaternion
    print(f"{result.movable_name} -> position [{p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}] quaternion "
          f"[{q[0]:.3f}, {q[1]:.3f}, {q[2]:.3f}, {q[3]:.3f}] (score {result.score:.4f}, scorer {result.scorer}; "
          f"{result.counts['valid']} valid of {result.counts['sampled']}, {result.counts['scored']} scored) "
          f"in {result.timings['total']:.1f} s; wrote {args.out}")
    return 0
