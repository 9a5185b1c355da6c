"""``dream2real info``: validate a scan folder and summarise it."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "info"
HELP = "validate a scan folder and print a summary (views, camera, depth range, ground truth)"
ORDER = 22


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scan", type=Path, help="scan folder")


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from dream2real.scan.format import load_scan

    scan = load_scan(args.scan)
    intr = scan.intrinsics
    d = scan.depth(0)
    valid = d[d > 0]
    centres = scan.poses[:, :3, 3]
    print(f"scan {args.scan}: {scan.num_views} views, {intr.width}x{intr.height}, "
          f"fx={intr.fx:.1f} fy={intr.fy:.1f} cx={intr.cx:.1f} cy={intr.cy:.1f}, depth scale {scan.depth_scale:g}")
    if valid.size:
        print(f"view 0 depth: {valid.min():.3f}-{valid.max():.3f} m, {100 * (1 - valid.size / d.size):.1f}% holes")
    spread = np.linalg.norm(centres - centres.mean(0), axis=1).max() if len(centres) > 1 else 0.0
    print(f"camera centres within {spread:.3f} m of their mean")
    if scan.has_ground_truth:
        gt = scan.ground_truth()
        names = ", ".join(o["name"] for o in gt.get("objects", []))
        print(f"simulated scene {gt.get('scene')!r} with ground truth for: {names}")
    return 0
