"""Instruction to goal on the open suite's episodes: parse + imagine with the offline relations scorer, per
category, tabletop (yaw orientations) and 6-DoF goals apart, this checkout against a baseline checkout's ``src``
in the same run (the machine is shared and noisy: compare the two, not the figures across runs).

    python benchmarks/imagination_open_bench.py --episodes SUITE/dev/episodes.yaml --scans SCANS \\
        [--per-category 6] [--baseline-src /tmp/wt-base/src] [--json out.json]

SCANS holds the episodes' perceived scans (``<scene>-seed0-...`` folders with a ``scene_model``, as
``dream2real bench --split dev`` leaves them); the models are read as they are (perception is not timed here).
Targets (issue 19): median at most 1 s on tabletop goals and 2 s on 6-DoF goals. Use the dev split.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"


def episodes(path: Path, per_category: int) -> list[dict]:
    """The first ``per_category`` episodes of each category (file order: deterministic)."""
    import yaml

    out, seen = [], {}
    for t in yaml.safe_load(path.read_text())["tasks"]:
        cat = t.get("category", "?")
        if seen.get(cat, 0) < per_category:
            seen[cat] = seen.get(cat, 0) + 1
            out.append({"name": t["name"], "category": cat, "instruction": t["instruction"],
                        "scene": Path(t["scene"]).stem})
    return out


def worker(eps: list[dict], scans: Path) -> list[dict]:
    """Time each episode in this process (the code on sys.path)."""
    import numpy as np

    from dream2real.benchmark.methods import Variant, run_config
    from dream2real.errors import UserError
    from dream2real.perception.model import SceneModel
    from dream2real.pipeline import Pipeline

    models: dict[str, SceneModel] = {}
    rows = []
    for e in eps:
        scan = next(iter(sorted(scans.glob(f"{e['scene']}-seed0-*"))), None)
        if scan is None or not (scan / "scene_model" / "model.json").is_file():
            rows.append({**e, "error": "no perceived scan"})
            continue
        model = models.get(e["scene"]) or models.setdefault(e["scene"], SceneModel.load(scan / "scene_model", scan))
        pipe = Pipeline(run_config(Variant("d2r", "oracle-labels", "relations"), e["scene"], 0))
        t0 = time.perf_counter()
        try:
            task = pipe.parse(model, e["instruction"])
            t1 = time.perf_counter()
            r = pipe.imagine(model, task)
        except UserError as exc:  # refused: not an imagination time
            rows.append({**e, "error": str(exc).split(";")[0][:80]})
            continue
        t2 = time.perf_counter()
        tilted = bool(np.any(np.abs(r.grid.rotations[:, 2, 2]) < 0.999))  # any orientation off the yaw set
        rows.append({**e, "parse_s": t1 - t0, "imagine_s": t2 - t1, "goal_s": t2 - t0,
                     "kind": "6-DoF" if tilted else "tabletop", "orientations": len(r.grid.rotations)})
    return rows


def run_with(src: Path, eps: list[dict], scans: Path) -> list[dict]:
    env = {**os.environ, "PYTHONPATH": str(src), "DREAM2REAL_QUIET": "1"}
    proc = subprocess.run([sys.executable, __file__, "--worker", "--scans", str(scans)], input=json.dumps(eps),
                          capture_output=True, text=True, env=env, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _median(rows: list[dict], key: str = "goal_s") -> float | None:
    v = [r[key] for r in rows if key in r]
    return round(statistics.median(v), 3) if v else None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=Path)
    ap.add_argument("--scans", type=Path, required=True)
    ap.add_argument("--per-category", type=int, default=6)
    ap.add_argument("--baseline-src", type=Path)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        print(json.dumps(worker(json.loads(sys.stdin.read()), args.scans)))
        return 0
    eps = episodes(args.episodes, args.per_category)
    res = {"this checkout": run_with(SRC, eps, args.scans)}
    if args.baseline_src:
        res["baseline"] = run_with(args.baseline_src, eps, args.scans)
    cats = sorted({e["category"] for e in eps})
    print(f"{len(eps)} episodes; median instruction-to-goal seconds (parse + imagine), refused ones left out")
    print(f"{'':16s} {'tabletop':>9s} {'6-DoF':>7s} " + " ".join(f"{c:>10s}" for c in cats))
    for name, rows in res.items():
        by_kind = [_median([r for r in rows if r.get("kind") == k]) for k in ("tabletop", "6-DoF")]
        by_cat = [_median([r for r in rows if r["category"] == c]) for c in cats]
        print(f"{name:16s} " + " ".join(f"{v if v is not None else '-':>9}" for v in by_kind[:1])
              + f" {by_kind[1] if by_kind[1] is not None else '-':>7} " + " ".join(f"{v if v is not None else '-':>10}"
                                                                            for v in by_cat))
    if args.json:
        args.json.write_text(json.dumps(res, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
