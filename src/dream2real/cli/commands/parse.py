"""``dream2real parse SCAN "instruction"``: print the TaskSpec the instruction means for this scene."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

NAME = "parse"
HELP = "interpret an instruction against a scan's objects and print the TaskSpec as JSON"
DESCRIPTION = (
    "Turn an instruction (\"put the apple inside the blue and white bowl\") into a TaskSpec: the object to "
    "move, the relevant objects, the goal and normalising captions and the spatial relation. Objects come "
    "from SCAN/scene_model/objects.json (written by `dream2real perceive`) or from --objects."
)
ORDER = 40
INPUTS = ("scan", "objects")  # paths it reads (no output may touch them)
OBJECTS_FILE = Path("scene_model") / "objects.json"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from dream2real.config import Dream2RealConfig
    from dream2real.utils.config import add_options

    parser.add_argument("scan", metavar="SCAN", help="scan folder (its scene_model/objects.json lists the objects)")
    parser.add_argument("instruction", help='what to do, e.g. "put the apple inside the bowl"')
    parser.add_argument("--objects", metavar="PATH", type=Path,
                        help="objects.json to use instead of SCAN/scene_model/objects.json")
    parser.add_argument("--out", metavar="FILE", type=Path, help="also write the TaskSpec JSON to FILE")
    add_options(parser, Dream2RealConfig, ("language",))


def objects_path(scan: Path, override: Path | None) -> Path:
    from dream2real.errors import UserError
    from dream2real.utils.io import require_dir

    if override is not None:
        if override.is_dir():
            raise UserError(f"--objects {override} is a folder; give an objects.json file")
        if not override.is_file():
            raise UserError(f"object list {override} not found (given with --objects)")
        return override
    require_dir(scan, "scan folder", "create one with `dream2real scan` or `dream2real import`")
    path = scan / OBJECTS_FILE
    if not path.is_file():
        raise UserError(f"{path} not found: build the scene model first with `dream2real perceive {scan}`, "
                        "or pass --objects PATH")
    return path


def _view(scan: Path):
    """Left and front as the scan's first camera sees them (the scene model's poses), else the default."""
    from dream2real.frame import ViewFrame

    try:
        poses = json.loads((scan / "scene_model" / "model.json").read_text())["poses"]
        return ViewFrame.from_poses(poses)
    except (OSError, ValueError, KeyError, TypeError):
        return None


def run(args: argparse.Namespace) -> int:
    from dream2real.config import Dream2RealConfig
    from dream2real.language import load_objects, parse_instruction
    from dream2real.utils.config import from_args
    from dream2real.utils.io import check_output_file, replace_file

    if args.out is not None:
        check_output_file(args.out)  # before any work: a missing folder, a folder, or one of the inputs
    lang = from_args(Dream2RealConfig, args)[0].language
    objects = load_objects(objects_path(Path(args.scan), args.objects))
    spec = parse_instruction(args.instruction, objects, parser=lang.parser, view=_view(Path(args.scan)),
                             **lang.options())
    data = spec.to_dict()
    for w in spec.warnings:
        print(f"dream2real parse: warning: {w}", file=sys.stderr)
    if args.out is not None:
        replace_file(Path(args.out), (json.dumps(data, indent=2) + "\n").encode())
    print(json.dumps(data, indent=2))
    return 0
