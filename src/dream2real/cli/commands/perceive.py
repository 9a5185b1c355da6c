"""``dream2real perceive``: build (or reuse) a scan's SceneModel and show what was found."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

NAME = "perceive"
HELP = "build the scene model of a scan (objects, names, meshes, distance fields), cached in SCAN/scene_model"
ORDER = 30


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from dream2real.config import Dream2RealConfig
    from dream2real.utils.config import add_options

    parser.add_argument("scan", type=Path, help="scan folder (from `dream2real scan` or `dream2real import`)")
    parser.add_argument("--rebuild", action="store_true",
                        help="build the scan's scene model again (with the options given, else those it had)")
    add_options(parser, Dream2RealConfig, ("perception",))


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from dream2real.config import Dream2RealConfig
    from dream2real.errors import UserError
    from dream2real.perception import LABELERS, SEGMENTERS
    from dream2real.pipeline import Pipeline
    from dream2real.utils.config import from_args

    cfg, chosen = from_args(Dream2RealConfig, args)
    p = cfg.perception
    if p.segmenter not in SEGMENTERS:
        raise UserError(f"unknown segmenter {p.segmenter!r}; choose one of: {', '.join(SEGMENTERS.names())}")
    if p.labels != "auto" and p.labels not in LABELERS:
        raise UserError(f"unknown labeler {p.labels!r}; choose one of: auto, {', '.join(LABELERS.names())}")
    t0 = time.perf_counter()
    model = Pipeline(cfg, chosen).perceive(args.scan, rebuild=args.rebuild)
    dt = time.perf_counter() - t0
    folder = Path(model.config["folder"])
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
    described = [o for o in model.objects if o.label_source == "basic"]
    if described:
        example = described[0]
        print(f"{len(described)} object(s) are named by how they look (no learned labels): instructions may use "
              f"everyday nouns (\"the apple\"), matched to shape, colour and size; to say what they are, name them "
              f"by id: dream2real name {args.scan} {example.id}=\"...\"")
    return 0
