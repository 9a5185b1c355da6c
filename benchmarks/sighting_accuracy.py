"""How well the closed loop's wrist camera tells where an object is after a placement (run on demand).

For each executed run of an open-suite benchmark folder (``dream2real bench --execute`` leaves one), the
simulated scene is set up with the moved object where the run left it (its achieved pose, or moved
``--shift`` metres sideways in a direction drawn from the episode's name, then settled by physics); the arm
brings the wrist camera over the goal and ``execution.closed_loop.look`` registers the object's perceived
points there, as the closed loop does. The sighting is compared with the truth (EVALUATION: the simulator's
pose of the object is read only here, to score the sighting):

- *false alarms*: at the goal (truly within the retry tolerance) but seen further off: the closed loop would
  take a placed object again;
- *detected*: truly further off than the tolerance and seen so (with ``--shift``);
- *off*: sightings whose centroid is more than 1.5 cm from the true one, or none.

    python benchmarks/sighting_accuracy.py BENCH [--shift 0 0.04] [--only success] [--json out.json]

Use the dev split's folders while working on the closed loop.
"""

from __future__ import annotations

import argparse
import json
import sys
import zlib
from pathlib import Path

import numpy as np


def runs(bench: Path, only: str) -> list[tuple[str, Path, dict]]:
    """(episode, run folder, execution record) of the executed runs, by name."""
    out = []
    for rec_path in sorted(bench.glob("runs/*/*/r00-seed0/execution.json")):
        rec = json.loads(rec_path.read_text())
        if rec.get("achieved_pose") is None or rec.get("goal_index") is None:
            continue
        if only == "success" and rec["outcome"] != "success":
            continue
        out.append((rec_path.parents[2].name, rec_path.parent, rec))
    return out


def sighting(bench: Path, episode: str, run: Path, rec: dict, movable: str, shift: float) -> dict:
    from scipy.spatial.transform import Rotation

    from dream2real.execution.closed_loop import look
    from dream2real.execution.config import ExecutionConfig
    from dream2real.execution.pick_place import PickPlace
    from dream2real.execution.run import (
        goals_to_execute,
        load_movable_surface,
        load_scene_model,
        movable_of,
        read_result,
    )
    from dream2real.imagination.validity import background_union
    from dream2real.scan.format import load_scan
    from dream2real.sim.scene import scene_from_ground_truth
    from dream2real.sim.world import SimWorld

    cfg = ExecutionConfig()
    scan = next(p for p in (bench / "scans").iterdir() if p.name.startswith(episode.rsplit("-e", 1)[0] + "-"))
    inp = read_result(run)
    points, _, sym = load_movable_surface(scan, inp.movable_id, inp.movable_name)
    G = goals_to_execute(inp, sym, cfg)[rec["goal_index"]]
    model = load_scene_model(scan)
    bg = background_union(model, movable_of(model, scan, inp.movable_id, inp.movable_name).id)
    gt = load_scan(scan, check_images=False).ground_truth()
    with SimWorld(scene_from_ground_truth(gt)) as world:
        pick = PickPlace(world, cfg)
        T_scan = pick.body_pose(world.objects[movable].body)
        pos = np.asarray(rec["achieved_pose"]["position"], float)
        quat = np.asarray(rec["achieved_pose"]["quaternion"], float)
        if shift:
            a = (zlib.crc32(episode.encode()) % 3600) / 3600 * 2 * np.pi  # the same direction every run
            pos = pos + shift * np.array([np.cos(a), np.sin(a), 0.0])
        world.set_object_pose(movable, pos, quat)
        for _ in range(240):  # 1 s of physics: it settles where it was set down
            world.p.stepSimulation(physicsClientId=world.client)
        p_now, q_now = world.object_pose(movable)
        seen = look(pick, points, bg, G, cfg.success_tol_m)
    T_now = np.eye(4)
    T_now[:3, :3] = Rotation.from_quat(q_now).as_matrix()
    T_now[:3, 3] = p_now
    M_true = T_now @ np.linalg.inv(T_scan)  # EVALUATION: where the object truly is, as a motion from its scan pose
    c = points.mean(0)
    true_c = float(np.linalg.norm((M_true[:3, :3] @ c + M_true[:3, 3]) - (G[:3, :3] @ c + G[:3, 3])))
    seen_c = None if seen.motion is None else seen.motion[:3, :3] @ c + seen.motion[:3, 3]
    true_now = M_true[:3, :3] @ c + M_true[:3, 3]
    return {"episode": episode, "shift_m": shift, "true_error_m": round(true_c, 4),
            "seen_error_m": None if seen.error_m is None else round(seen.error_m, 4),
            "sighting_off_m": None if seen_c is None else round(float(np.linalg.norm(seen_c - true_now)), 4),
            "fitness": round(seen.fitness, 3), "seen_through": round(getattr(seen, "seen_through", 0.0), 3),
            "message": seen.message}


def summary(rows: list[dict], tol: float) -> dict:
    at_goal = [r for r in rows if r["true_error_m"] <= tol]
    off = [r for r in rows if r["true_error_m"] > tol]

    def seen_off(r: dict) -> bool:
        return r["seen_error_m"] is not None and r["seen_error_m"] > tol

    return {"sightings": len(rows),
            "false_alarms": sum(seen_off(r) for r in at_goal), "at_goal": len(at_goal),
            "detected": sum(seen_off(r) for r in off), "truly_off": len(off),
            "off_by_more_than_1.5cm_or_none": sum(r["sighting_off_m"] is None or r["sighting_off_m"] > 0.015
                                                 for r in rows)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("bench", nargs="+", type=Path, help="benchmark folders of executed open-suite runs")
    ap.add_argument("--shift", type=float, nargs="+", default=[0.0, 0.04],
                    help="metres the object is moved aside before looking (0: where the run left it)")
    ap.add_argument("--only", choices=("success", "all"), default="success",
                    help="which runs: those that succeeded (the object is at its goal), or every executed one")
    ap.add_argument("--json", type=Path, help="write every sighting and the summary here")
    args = ap.parse_args()
    from dream2real.benchmark.tasks import load_task_file
    from dream2real.execution.config import ExecutionConfig

    tol = ExecutionConfig().retry_tol_m
    rows = []
    for bench in args.bench:
        tasks = {t.name: t for y in bench.glob("suite/*/episodes.yaml") for t in load_task_file(y, check=False)}
        todo = [(e, r, rec) for e, r, rec in runs(bench, args.only) if e in tasks]
        if not todo:
            sys.exit(f"error: {bench} has no executed open-suite runs (runs/*/*/r00-seed0/execution.json with "
                     "suite/*/episodes.yaml beside them); run `dream2real bench --split dev --execute --out DIR` first")
        for shift in args.shift:
            for i, (episode, run, rec) in enumerate(todo):
                row = sighting(bench, episode, run, rec, tasks[episode].movable, shift)
                rows.append(row)
                print(f"[{i + 1}/{len(todo)}] {episode} shift {shift:.2f} m: true {row['true_error_m'] * 100:.1f} cm, "
                      f"{row['message']}", file=sys.stderr, flush=True)
    out = {"retry_tol_m": tol, "summary": summary(rows, tol),
           "by_shift": {str(s): summary([r for r in rows if r["shift_m"] == s], tol) for s in args.shift}}
    print(json.dumps(out, indent=2))
    if args.json:
        args.json.write_text(json.dumps({**out, "rows": rows}, indent=2) + "\n")


if __name__ == "__main__":
    main()
