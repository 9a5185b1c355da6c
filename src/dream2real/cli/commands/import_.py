"""``dream2real import FORMAT SRC --out DIR``: convert a real RGB-D capture into a scan folder."""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

from dream2real.errors import UserError

NAME = "import"
HELP = "import a real RGB-D capture (TUM, 7-Scenes, nerfstudio, Redwood, folder, RealSense) as a scan"
ORDER = 25
INPUTS = ("src", "intrinsics", "color_intrinsics", "depth_to_color", "poses")  # paths it reads
# Listed here (not read from the registry) so `--help` does not import numpy and friends;
# tests check that the two agree.
FORMATS = ("tum", "7scenes", "nerfstudio", "redwood", "folder", "realsense")
DESCRIPTION = (
    "Convert an RGB-D capture into a dream2real scan folder (OpenCV camera axes, camera-to-world poses, "
    "uint16 depth). Formats: tum (rgb.txt, depth.txt, groundtruth.txt), 7scenes (frame-XXXXXX.color/"
    "depth/pose files, also 3DMatch), nerfstudio (transforms.json with depth), redwood (Open3D .log "
    "trajectory + colour/depth images), folder (colour + depth images + one intrinsics file, fixed camera "
    "at the origin), realsense (live capture; pip install dream2real[realsense]). See docs/REAL_SCANS.md."
)


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 640x480, got {text!r}") from None
    return w, h


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("format", metavar="FORMAT", help=f"source format: {', '.join(FORMATS)}")
    p.add_argument("src", metavar="SRC", nargs="?", type=Path,
                   help="source folder or file (realsense: a serial number, or - for the first camera)")
    p.add_argument("--out", required=True, type=Path, help="scan folder to write")
    p.add_argument("--overwrite", action="store_true", help="replace --out if it exists and is not empty")
    p.add_argument("--depth-scale", type=float, default=None, metavar="UNITS",
                   help="source depth units per metre (default: the format's own, e.g. TUM 5000, others 1000)")
    p.add_argument("--intrinsics", type=Path, default=None, metavar="FILE",
                   help="intrinsics file (JSON with fx, fy, cx, cy, or a 3x3 matrix) overriding the source's")
    p.add_argument("--color-intrinsics", type=Path, default=None, metavar="FILE",
                   help="unregistered RGB-D: the colour camera's intrinsics file; colour is then resampled onto "
                        "the depth pixels (needs --depth-to-color)")
    p.add_argument("--depth-to-color", type=Path, default=None, metavar="FILE",
                   help="4x4 rigid transform (text or JSON) from depth-camera to colour-camera coordinates, metres")
    p.add_argument("--poses", type=Path, default=None, metavar="FILE",
                   help="trajectory overriding the source's (tum: TUM trajectory file; redwood: .log)")
    p.add_argument("--start", type=int, default=0, help="first frame to import (default 0)")
    p.add_argument("--stride", type=int, default=1, help="import every N-th frame (default 1)")
    p.add_argument("--max-frames", type=int, default=None, metavar="N",
                   help="import at most N frames (realsense: frames to capture, default 1)")
    p.add_argument("--max-time-diff", type=float, default=0.02, metavar="SEC",
                   help="tum: largest time-stamp difference when associating colour, depth and poses (0.02)")
    p.add_argument("--size", type=_size, default=(640, 480), metavar="WxH",
                   help="realsense: capture resolution (default 640x480)")
    p.add_argument("--fps", type=int, default=30, help="realsense: frame rate (default 30)")


def run(args: argparse.Namespace) -> int:
    from dream2real.scan.format import load_scan
    from dream2real.scan.importers import IMPORTERS, ImportConfig, ScanImportWarning

    fmt = args.format.lower()
    importer = IMPORTERS.get(fmt)  # unknown names: a UserError listing the choices
    if args.src is None and fmt != "realsense":
        raise UserError(f"SRC is required for the {fmt} importer")
    cfg = ImportConfig(overwrite=args.overwrite, depth_scale=args.depth_scale, intrinsics=args.intrinsics,
                       poses=args.poses, start=args.start, stride=args.stride, max_frames=args.max_frames,
                       max_time_diff=args.max_time_diff, capture_size=args.size, capture_fps=args.fps,
                       color_intrinsics=args.color_intrinsics, depth_to_color=args.depth_to_color)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ScanImportWarning)
        try:
            out = importer(args.src if args.src is not None else Path("-"), args.out, cfg)
        finally:
            # Printed even when the import then fails: a warning often explains the error.
            notes = []
            for w in caught:
                if issubclass(w.category, ScanImportWarning):
                    notes.append(str(w.message))
                    print(f"dream2real import: warning: {w.message}", file=sys.stderr)
                else:  # someone else's warning: show it as Python would have
                    warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    scan = load_scan(out)  # the scan we wrote must pass the same validation as any other
    intr = scan.intrinsics
    summary = (f"imported {scan.num_views} frame{'s' if scan.num_views != 1 else ''} "
               f"({intr.width}x{intr.height}, depth scale {scan.depth_scale:g} units/m) "
               f"from {fmt} {args.src if args.src is not None else ''} into {out}".replace("  ", " "))
    if notes:
        summary += f"; {len(notes)} warning{'s' if len(notes) != 1 else ''} above"
    print(summary)
    return 0
