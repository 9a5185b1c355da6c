"""The search's budget against the argmax: the budgeted search of image scorers vs the dense search, on the
paper's tasks, with the offline relations scorer standing in for CLIP (the same smooth, multi-modal score
fields over position and orientation; an image scorer's real scores need weights).

    python benchmarks/search_bench.py [--budget 900] [--json out.json]

For each task: poses scored (budgeted, coarse-to-fine as the offline scorers, dense), whether the budgeted
search picks the dense search's cell, and the budgeted pick's score as a fraction of the dense best.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from imagination_common import TASKS, scene_model, task_for  # noqa: E402

from dream2real.imagination import ImagineConfig  # noqa: E402
from dream2real.imagination.pipeline import lowest_of_stacks  # noqa: E402
from dream2real.imagination.poses import build_grid  # noqa: E402
from dream2real.imagination.scorers import SCORERS, ScoringContext  # noqa: E402
from dream2real.imagination.search import search  # noqa: E402
from dream2real.imagination.validity import check_grid  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=int, default=ImagineConfig().search.image_budget)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    rows = []
    print(f"{'task':62s} {'budgeted':>8s} {'c2f':>6s} {'dense':>7s} {'same cell':>9s} {'score/best':>10s}")
    for scene, instr, preset in TASKS:
        model = scene_model(scene)
        task = task_for(model, instr)
        cfg = ImagineConfig.preset(preset, scorer="relations")
        mov = model.object(task.movable)
        grid = build_grid(model, mov, cfg, task)
        resting = lowest_of_stacks(check_grid(model, mov, grid, cfg, False).valid)
        ctx = ScoringContext(model, task, grid, cfg, resting)
        scorer = SCORERS.create("relations", ctx)

        def fn(flat: np.ndarray, scorer=scorer, ctx=ctx) -> np.ndarray:
            return scorer.score(ctx, flat, None)

        sc = cfg.search
        kw = dict(sigma=sc.smooth_sigma, size=sc.smooth_size, modes=sc.modes, fraction=sc.fraction,
                  batch=65536, heights=cfg.grid[2])
        dense = search(resting, fn, coarse_to_fine=False, **kw)
        c2f = search(resting, fn, **kw)
        bud = search(resting, fn, budget=args.budget, **kw)
        best = float(dense.smoothed.reshape(-1)[dense.best])
        got = float(dense.smoothed.reshape(-1)[bud.best])
        row = {"scene": scene, "instruction": instr, "budgeted": bud.n_scored, "c2f": c2f.n_scored,
               "dense": dense.n_scored, "same_cell": bud.best == dense.best, "c2f_same_cell": c2f.best == dense.best,
               "score_fraction": round(got / best, 4) if best else None,
               "distance_cells": float(np.linalg.norm(np.subtract(np.unravel_index(bud.best, resting.shape)[:3],
                                                                  np.unravel_index(dense.best, resting.shape)[:3])))}
        rows.append(row)
        print(f"{scene + ': ' + instr:62s} {row['budgeted']:8d} {row['c2f']:6d} {row['dense']:7d} "
              f"{str(row['same_cell']):>9s} {row['score_fraction']:10.4f}", flush=True)
    same = sum(r["same_cell"] for r in rows)
    c2f_same = sum(r["c2f_same_cell"] for r in rows)
    print(f"coarse-to-fine (offline scorers' search): same cell as dense {c2f_same}/{len(rows)}")
    print(f"budgeted: same cell as dense {same}/{len(rows)}; most poses scored by the budgeted search: "
          f"{max(r['budgeted'] for r in rows)} (budget {args.budget})")
    if args.json:
        args.json.write_text(json.dumps({"budget": args.budget, "tasks": rows}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
