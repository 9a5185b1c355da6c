"""``dream2real view``: a 3D recording of a scan or a run, for the rerun viewer."""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from pathlib import Path

NAME = "view"
HELP = "write a 3D recording (rerun .rrd) of a scan or a run: cameras, objects, supports, candidates, goal, arm path"
DESCRIPTION = (HELP + ". SCAN_OR_RUN is a scan folder (its scene model is shown, built first if there is none) or "
               "a run folder from `dream2real imagine` (its scan is read from RUN/config.yaml). The recording "
               "goes to SCAN_OR_RUN/view.rrd unless --out says otherwise; open it with `rerun FILE` (the viewer "
               "installed with dream2real), or pass --serve to host the web viewer, or --open on a desktop.")
ORDER = 70


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("target", type=Path, metavar="SCAN_OR_RUN", help="scan folder or run folder")
    parser.add_argument("--scan", type=Path, default=None, help="the run's scan, when it has moved")
    parser.add_argument("--out", type=Path, default=None, help="recording file (default SCAN_OR_RUN/view.rrd)")
    parser.add_argument("--serve", action="store_true",
                        help="after writing, host the web viewer on --port (until Ctrl-C) and print its address")
    parser.add_argument("--port", type=int, default=9090, help="web viewer port for --serve (default 9090)")
    parser.add_argument("--open", action="store_true", help="after writing, open the native viewer (needs a display)")


def viewer_binary() -> str | None:
    """The rerun viewer's command: beside this interpreter (a venv's bin/), else on the PATH."""
    here = Path(sys.executable).with_name("rerun")
    return str(here) if here.is_file() else shutil.which("rerun")


def run(args: argparse.Namespace) -> int:
    from dream2real.config import Dream2RealConfig
    from dream2real.errors import UserError
    from dream2real.pipeline import CONFIG_FILE, Pipeline
    from dream2real.utils.config import load_yaml
    from dream2real.viewer import describe, run_scan

    target = args.target
    if not target.is_dir():
        raise UserError(f"{target} is not a folder: give a scan folder or a run folder")
    run_dir = target if (target / "result.json").is_file() else None
    if run_dir is None and not (target / "poses.txt").is_file():
        raise UserError(f"{target} is neither a scan (no poses.txt) nor a run (no result.json)")
    scan = args.scan or (run_scan(run_dir) if run_dir is not None else target)
    if run_dir is not None:
        cfg, chosen = load_yaml(Dream2RealConfig, run_dir / CONFIG_FILE), {"perception"}
    else:
        cfg, chosen = Dream2RealConfig(), set()
    out = args.out or target / "view.rrd"
    if out.suffix != ".rrd":
        raise UserError(f"--out {out}: a rerun recording ends in .rrd")
    from dream2real.utils.io import check_output_file

    check_output_file(out)
    path, notes = Pipeline(cfg, chosen).view(scan, out, run_dir)
    for n in notes:
        print(f"note: {n}", file=sys.stderr)
    print(f"wrote {describe(path)}")
    viewer = viewer_binary()
    if args.serve or args.open:
        if viewer is None:
            raise UserError("the rerun viewer binary is not installed (pip install rerun-sdk); the recording is "
                            f"written: {path}")
        if args.open and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise UserError(f"--open needs a display; use --serve for the web viewer (recording: {path})")
    if args.serve:
        print(f"serving the web viewer at http://localhost:{args.port} (Ctrl-C stops)", flush=True)
        try:
            return subprocess.call([viewer, "--serve-web", "--web-viewer-port", str(args.port), str(path)])
        except KeyboardInterrupt:
            return 0
    if args.open:
        subprocess.Popen([viewer, str(path)], start_new_session=True)
    else:
        print(f"open it with: {viewer or 'rerun'} {path}")
    return 0
