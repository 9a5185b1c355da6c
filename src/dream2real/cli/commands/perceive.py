"""``dream2real perceive``: build (or reuse) a scan's SceneModel and show what was found."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

NAME = "perceive"
HELP = "build the scene model of a scan (objects, names, meshes, distance fields), cached in SCAN/scene_model"
ORDER = 30


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scan", type=Path, help="scan folder (from `dream2real scan` or `dream2real import`)")
    parser.add_argument("--segmenter", default="geometric",
                        help="first-view segmentation: geometric (default, no weights), sam, oracle (privileged)")
    parser.add_argument("--labels", default="auto",
                        help="object names: auto (clip if its weights are found, else basic), clip, llm, basic, "
                             "oracle (privileged: simulated scans only)")
    parser.add_argument("--voxel-size", type=float, default=0.004, help="TSDF voxel in metres (default 0.004)")
    parser.add_argument("--views", type=int, default=0, help="use at most this many views (default: all)")
    parser.add_argument("--one-view", action="store_true", help="use the first view only (D2R-One-View)")
    parser.add_argument("--clip-model", default=None, help="CLIP model folder or hub id (read from the local cache)")
    parser.add_argument("--sam-model", default=None, help="Segment Anything model folder or hub id")
    parser.add_argument("--rebuild", action="store_true", help="ignore a cached scene model and build it again")


def run(args: argparse.Namespace) -> int:
    from dream2real.errors import UserError
    from dream2real.perception import LABELERS, SEGMENTERS, PerceptionConfig, load_or_build
    from dream2real.perception.pipeline import CACHE_DIR

    if args.segmenter not in SEGMENTERS:
        raise UserError(f"unknown segmenter {args.segmenter!r}; choose one of: {', '.join(SEGMENTERS.names())}")
    if args.labels != "auto" and args.labels not in LABELERS:
        raise UserError(f"unknown labeler {args.labels!r}; choose one of: auto, {', '.join(LABELERS.names())}")
    if not 0 < args.voxel_size <= 0.05:
        raise UserError("--voxel-size must be in (0, 0.05] metres, e.g. 0.004")
    if args.views < 0:
        raise UserError("--views must be >= 0")
    cfg = PerceptionConfig(segmenter=args.segmenter, labels=args.labels, voxel_size=args.voxel_size,
                           views=args.views, one_view=args.one_view)
    if args.clip_model:
        cfg.clip_model = args.clip_model
    if args.sam_model:
        cfg.sam_model = args.sam_model
    t0 = time.perf_counter()
    model = load_or_build(args.scan, cfg, rebuild=args.rebuild)
    dt = time.perf_counter() - t0
    folder = args.scan / CACHE_DIR
    how = "reused cached" if model.config.get("cached") else "built"
    n_views = len(model.config.get("used_views", []))
    print(f"{how} scene model of {args.scan} ({n_views} views, labels: {model.config.get('labeler', '?')}) "
          f"in {dt:.1f} s")
    if not np.allclose(model.scan_to_model, np.eye(4)):
        print("the scan's world z is not up: the model (centroids below, goal poses) is in a support-aligned frame, "
              "z up from the table; scan_to_model in scene_model/model.json converts (docs/REAL_SCANS.md)")
    rows = [("id", "name", "description", "size (cm)", "centroid (m)")]
    for o in model.objects:
        rows.append((str(o.id), o.name, o.description, " x ".join(f"{100 * s:.1f}" for s in o.size),
                     ", ".join(f"{c:+.3f}" for c in o.centroid)))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for k, r in enumerate(rows):
        print("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip())
        if k == 0:
            print("  ".join("-" * w for w in widths))
    if not model.objects:
        print("(no objects found)")
    print(f"objects: {folder / 'objects.json'}")
    print(f"overview: {folder / 'overview.png'}")
    return 0
