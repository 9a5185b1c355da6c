"""Imagination benchmarks on this machine (run on demand, not in the tests).

    python benchmarks/imagination_bench.py [--quick] [--out results.json]

Measures, on the benchmark scenes (SceneModels built from the procedural assets):
- validity: candidate poses/s of the FFT checks on the paper's grids, peak memory on the shelf
  grid, agreement with the exact mesh check on a random sample, and the one-by-one PyBullet
  ``getClosestPoints`` loop on the same candidates (speed ratio);
- rendering: renders/s at 224 x 224 (batched point splatting, background cached);
- search: coarse-to-fine vs dense with the offline relations scorer (scored fraction, same cell);
- instruction -> goal pose wall time (parse + imagine) per task, median over the tabletop tasks.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from imagination_common import TABLETOP, TASKS, log, scene_model, task_for  # noqa: E402

from dream2real.imagination import ImagineConfig, imagine  # noqa: E402
from dream2real.imagination.exact import exact_check, pybullet_check  # noqa: E402
from dream2real.imagination.poses import build_grid  # noqa: E402
from dream2real.imagination.render import PointRenderer  # noqa: E402
from dream2real.imagination.validity import check_grid  # noqa: E402


def bench_validity(samples: int, repeats: int = 5) -> list[dict]:
    out = []
    for scene, instr, preset in [TASKS[0], TASKS[5], TASKS[7]]:
        model = scene_model(scene)
        task = task_for(model, instr)
        mov = model.object(task.movable)
        cfg = ImagineConfig.preset(preset, scorer="relations")
        grid = build_grid(model, mov, cfg)
        check_grid(model, mov, grid, cfg, False)  # warm-up (imports, FFT plans)
        tracemalloc.start()
        res = check_grid(model, mov, grid, cfg, False)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        times = []
        load = os.getloadavg()[0]
        for _ in range(repeats):  # the machine is shared: report the median and the best of a few runs
            t = time.perf_counter()
            res = check_grid(model, mov, grid, cfg, False)
            times.append(time.perf_counter() - t)
        dt = statistics.median(times)
        load = round(max(load, os.getloadavg()[0]), 2)  # 1-minute load average around the timed runs
        rng = np.random.default_rng(0)
        idx = rng.choice(grid.size, min(samples, grid.size), replace=False)
        R, T = grid.rotation_of(idx), grid.translations(idx)
        t = time.perf_counter()
        ex = exact_check(model, mov, R, T, cfg, (grid.workspace.lo, grid.workspace.hi), effective=res.effective)
        t_exact = time.perf_counter() - t
        coll_pb, t_pb = pybullet_check(model, mov, R, T, cfg)
        fft_valid = res.valid.reshape(-1)[idx]
        row = {
            "scene": scene, "grid": list(grid.shape), "poses": grid.size, "seconds": round(dt, 3),
            "repeats": repeats, "load_average": load,
            "poses_per_s": round(grid.size / dt), "best_poses_per_s": round(grid.size / min(times)),
            "correlation_only_poses_per_s": round(
                grid.size / res.seconds["correlation"]),
            "background_s": round(res.seconds["background"], 3), "lattice": list(res.lattice_shape),
            "voxel_mm": [round(v * 1000, 2) for v in res.voxel], "peak_traced_MB": round(peak / 2**20, 1),
            "valid": int(res.valid.sum()), "sample": len(idx),
            "effective": {k: np.round(np.asarray(v, float), 4).tolist() for k, v in res.effective.items()},
            "agreement_valid": round(float((fft_valid == ex["valid"]).mean()), 4),
            "agreement_colliding": round(float((res.colliding.reshape(-1)[idx] == ex["colliding"]).mean()), 4),
            "agreement_unsupported": round(float((res.unsupported.reshape(-1)[idx] == ex["unsupported"]).mean()), 4),
            "agreement_unstable": round(float((res.unstable.reshape(-1)[idx] == ex["unstable"]).mean()), 4),
            "exact_check_s_per_pose": round(t_exact / len(idx), 5),
            "pybullet_s_per_pose": round(t_pb / len(idx), 6),
            "pybullet_poses_per_s": round(len(idx) / t_pb),
            "speed_ratio_vs_pybullet": round((grid.size / dt) / (len(idx) / t_pb), 1),
            "pybullet_collision_agreement": round(float((coll_pb == res.colliding.reshape(-1)[idx]).mean()), 4),
        }
        log(f"validity {row}")
        out.append(row)
    return out


def bench_render(n: int = 512, batch: int = 64) -> dict:
    model = scene_model("shopping")
    task = task_for(model, TASKS[0][1])
    cfg = ImagineConfig.preset("shopping", scorer="relations")
    grid = build_grid(model, model.object(task.movable), cfg)
    res = check_grid(model, model.object(task.movable), grid, cfg, False)
    flat = np.nonzero(res.valid.reshape(-1))[0]
    flat = flat[np.random.default_rng(0).choice(len(flat), n, replace=False)]
    r = PointRenderer(model, task.movable, task.relevant, 224)
    r.render(grid.poses(flat[:batch]))
    times = []
    for s in range(0, n, batch):
        poses = grid.poses(flat[s:s + batch])
        t = time.perf_counter()
        r.render(poses)
        times.append(time.perf_counter() - t)
    dt = sum(times)
    row = {"size": 224, "renders": n, "batch": batch, "seconds": round(dt, 3), "renders_per_s": round(n / dt, 1),
           "median_batch_renders_per_s": round(batch / statistics.median(times), 1),
           "best_batch_renders_per_s": round(batch / min(times), 1), "object_points": len(r.q)}
    log(f"render {row}")
    return row


def bench_pipeline(seeds: list[int | None], with_shelf: bool) -> dict:
    rows = []
    for scene, instr, preset in TASKS:
        if scene not in TABLETOP and not with_shelf:
            continue
        for seed in seeds if scene in TABLETOP else [None]:
            model = scene_model(scene, seed)
            cfg = ImagineConfig.preset(preset, scorer="relations")
            t = time.perf_counter()
            task = task_for(model, instr)
            r = imagine(model, task, cfg, show_progress=False)
            dt = time.perf_counter() - t
            d = imagine(model, task, cfg.replace(**{"search.coarse_to_fine": False}), show_progress=False)
            row = {"scene": scene, "seed": seed, "instruction": instr, "seconds": round(dt, 3),
                   "timings": {k: round(v, 3) for k, v in r.timings.items()},
                   "sampled": r.counts["sampled"], "valid": r.counts["valid"], "scored": r.counts["scored"],
                   "scored_fraction_of_grid": round(r.counts["scored"] / r.counts["sampled"], 4),
                   "scored_fraction_of_valid": round(r.counts["scored"] / r.counts["valid"], 4),
                   "same_cell_as_dense": r.best_index == d.best_index, "goal": np.round(r.goal_position, 3).tolist(),
                   "dense_goal": np.round(d.goal_position, 3).tolist(), "score": round(r.score, 4)}
            log(f"pipeline {row}")
            rows.append(row)
    tab = [r["seconds"] for r in rows if r["scene"] in TABLETOP]
    return {"tasks": rows, "tabletop_median_s": round(statistics.median(tab), 3) if tab else None,
            "same_cell_rate": round(float(np.mean([r["same_cell_as_dense"] for r in rows])), 4),
            "max_scored_fraction_of_grid": max(r["scored_fraction_of_grid"] for r in rows)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="smaller samples, no shuffled repeats")
    ap.add_argument("--out", type=Path, default=None, help="write the figures as JSON here")
    ap.add_argument("--only", choices=["validity", "render", "pipeline"], default=None)
    args = ap.parse_args()
    res: dict = {}
    if args.only in (None, "validity"):
        res["validity"] = bench_validity(300 if args.quick else 1000)
    if args.only in (None, "render"):
        res["render"] = bench_render()
    if args.only in (None, "pipeline"):
        res["pipeline"] = bench_pipeline([None] if args.quick else [None, 1, 2, 3], with_shelf=True)
    text = json.dumps(res, indent=2)
    print(text)
    if args.out:
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
