"""EVALUATION CODE (privileged): execution success over the shopping (tabletop) tasks.

Run on demand: ``python -m dream2real.execution.bench [--repeats N] [--goals oracle|imagine]``.

For each task and shuffled repeat it rebuilds the world, takes the movable
object's observed surface and a goal, executes, and scores the achieved pose
against the goal and the task's ground-truth success region.

- ``--goals imagine`` runs the real pipeline (scan, perceive, parse, imagine)
  for the goal and uses perception's fused surface for the grasp.
- ``--goals oracle`` measures execution alone:
  the goal is the resting position found by dropping the object into / beside
  the reference in a copy of the world, with the scanned orientation kept (a
  physically valid goal of the kind imagine's tabletop grids produce), and the
  surface is the simulator mesh's upper half (what cameras above the table
  see). Clearly not the full system's figure.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from dream2real.execution.evaluate import beside, inside_receptacle
from dream2real.execution.pick_place import ExecutionConfig, PickPlace


@dataclass(frozen=True)
class Task:
    name: str
    instruction: str
    movable: str
    relation: str  # inside | beside
    reference: str


SHOPPING_TASKS = (
    Task("apple_in_bowl", "put the apple inside the blue and white bowl", "apple", "inside", "bowl"),
    Task("apple_beside_bowl", "put the apple beside the blue and white bowl", "apple", "beside", "bowl"),
    Task("orange_in_bowl", "put the orange inside the blue and white bowl", "orange", "inside", "bowl"),
    Task("cookies_in_box", "put the cookies inside the square metal box", "cookies", "inside", "metal box"),
    Task("banana_in_basket", "put the banana inside the wicker basket", "banana", "inside", "basket"),
)


def oracle_surface(world, name: str, n: int = 3000) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    obj = world.objects[name]
    pos, quat = world.object_pose(name)
    pts, faces = trimesh.sample.sample_surface_even(obj.asset.mesh, n, seed=0)
    R = Rotation.from_quat(quat).as_matrix()
    pts, nrm = pts @ R.T + pos, obj.asset.mesh.face_normals[faces] @ R.T
    keep = nrm[:, 2] > -0.3
    return pts[keep], nrm[keep]


def _drop_goal(world, movable: str, xy: np.ndarray, lift: float = 0.03) -> np.ndarray | None:
    """Rest the movable at ``xy`` by dropping it from just above the support (in the given world copy)."""
    p, cid = world.p, world.client
    body = world.objects[movable].body
    pos0, quat0 = world.object_pose(movable)
    lo, hi = world.object_aabb(movable)
    half = 0.5 * (hi[2] - lo[2])
    # start just above whatever is under xy: the top of the highest body there
    hit = p.rayTest([xy[0], xy[1], 0.5], [xy[0], xy[1], -0.1], physicsClientId=cid)[0]
    if hit[0] == body:
        return None
    z = float(hit[3][2]) + half + lift if hit[0] >= 0 else half + lift
    p.resetBasePositionAndOrientation(body, [xy[0], xy[1], z + (pos0[2] - 0.5 * (lo[2] + hi[2]))], quat0,
                                      physicsClientId=cid)
    p.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=cid)
    for _ in range(20):  # at most 2 s, stopping once it rests
        for _ in range(24):
            p.stepSimulation(physicsClientId=cid)
        v, w = p.getBaseVelocity(body, physicsClientId=cid)
        if np.linalg.norm(v) < 2e-3 and np.linalg.norm(w) < 2e-2:
            break
    pos, _ = world.object_pose(movable)
    # keep the scanned orientation, as imagine's tabletop grids do: at the x-y where the dropped object came
    # to rest, lower it (unrotated) from above until it touches the support (a supported, collision-free pose)
    others = [o.body for o in world.objects.values() if o.body != body] + [world._table]
    z_top = pos0[2] + 0.15
    G = None
    for z in np.arange(z_top, pos0[2] - 0.05, -0.001):
        p.resetBasePositionAndOrientation(body, [pos[0], pos[1], float(z)], quat0, physicsClientId=cid)
        if any(cp[8] <= 0.001 for b in others
               for cp in p.getClosestPoints(body, b, 0.002, physicsClientId=cid)):
            G = np.eye(4)
            G[:3, 3] = [pos[0] - pos0[0], pos[1] - pos0[1], float(z) + 0.001 - pos0[2]]
            break
    return G


def oracle_goals(scene, task: Task, k: int = 3) -> list[np.ndarray]:
    """Goal transforms (best first) for a task: dropped resting poses in / beside the reference."""
    from dream2real.sim.world import SimWorld

    goals: list[np.ndarray] = []
    with SimWorld(scene, with_robot=False) as w:
        lo, hi = w.object_aabb(task.reference)
        c = 0.5 * (lo + hi)
        if task.relation == "inside":
            spots = [c[:2] + d for d in ([0, 0], [0.01, 0], [-0.01, 0], [0, 0.01], [0, -0.01])]
        else:
            olo, ohi = w.object_aabb(task.movable)
            r = 0.5 * max(hi[0] - lo[0], hi[1] - lo[1]) + 0.5 * max(ohi[0] - olo[0], ohi[1] - olo[1]) + 0.03
            spots = [c[:2] + r * np.array([np.cos(a), np.sin(a)]) for a in np.deg2rad(np.arange(180, 540, 30))]
        ids = {o.body for o in w.objects.values()}
        for xy in spots:
            state = w.p.saveState(physicsClientId=w.client)
            G = _drop_goal(w, task.movable, np.asarray(xy))
            ok = G is not None
            if ok and task.relation == "beside":
                # the goal must not touch anything but the table
                body = w.objects[task.movable].body
                w.p.performCollisionDetection(physicsClientId=w.client)
                ok = not any(cp[2] in ids and cp[8] < -0.001
                             for cp in w.p.getContactPoints(bodyA=body, physicsClientId=w.client))
                region = beside(task.reference)(w, task.movable)
                ok = ok and region.inside
            elif ok:
                ok = inside_receptacle(task.reference)(w, task.movable).inside
            w.p.restoreState(state, physicsClientId=w.client)
            if ok:
                goals.append(G)
            if len(goals) >= k:
                break
    return goals


def run_task(scene, task: Task, cfg: ExecutionConfig) -> dict[str, Any]:
    from dream2real.sim.world import SimWorld

    t0 = time.perf_counter()
    goals = oracle_goals(scene, task)
    if not goals:
        return {"task": task.name, "outcome": "no_goal", "in_region": False}
    with SimWorld(scene) as world:
        pts, nrm = oracle_surface(world, task.movable)
        res = PickPlace(world, cfg).run(pts, nrm, goals)
        region = (inside_receptacle(task.reference) if task.relation == "inside" else beside(task.reference))
        inside = region(world, task.movable).inside if res.object_body == world.objects[task.movable].body else False
    return {"task": task.name, "outcome": res.outcome, "in_region": bool(inside),
            "position_error_m": res.position_error_m, "orientation_error_deg": res.orientation_error_deg,
            "goals_unreachable": res.goals_unreachable, "goal_index": res.goal_index,
            "place_raise_m": res.place_raise_m,
            "planning_ms": [round(p["time_s"] * 1000, 1) for p in res.planning],
            "time_s": round(time.perf_counter() - t0, 1)}


def run_task_imagine(scene, task: Task, cfg: ExecutionConfig, views: int = 8) -> dict[str, Any]:
    """The whole system for one task: scan, perceive, parse, imagine, execute (offline back-ends)."""
    import tempfile
    from pathlib import Path

    from dream2real.execution.run import execute_run
    from dream2real.imagination import ImagineConfig, imagine, write_run
    from dream2real.language import parse_instruction
    from dream2real.language.objects import ObjectInfo
    from dream2real.perception import PerceptionConfig, load_or_build
    from dream2real.sim.scanner import ScanConfig, scan_scene
    from dream2real.sim.world import RenderConfig

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="d2r-bench-") as tmp:
        scan, run = Path(tmp) / "scan", Path(tmp) / "run"
        scan_scene(scene, scan, ScanConfig(views=views, width=320, height=240, render=RenderConfig(shadows=False)))
        model = load_or_build(scan, PerceptionConfig(labels="oracle"))
        objects = [ObjectInfo(o.id, o.name, o.description, tuple(map(float, o.centroid)), tuple(map(float, o.size)))
                   for o in model.objects]
        spec = parse_instruction(task.instruction, objects, parser="rules")
        write_run(imagine(model, spec, ImagineConfig()), run)
        rec = execute_run(scan, run, cfg, gif=False)
    return {"task": task.name, "outcome": rec["outcome"], "in_region": bool(rec["in_success_region"]),
            "position_error_m": rec["position_error_m"], "orientation_error_deg": rec["orientation_error_deg"],
            "goals_unreachable": rec["goals_unreachable"], "goal_index": rec["goal_index"],
            "place_raise_m": rec.get("place_raise_m"),
            "planning_ms": [round(p["time_s"] * 1000, 1) for p in rec["planning"]],
            "time_s": round(time.perf_counter() - t0, 1)}


def main(argv: list[str] | None = None) -> int:
    from dream2real.sim.scene import load_scene
    from dream2real.sim.shuffle import shuffle_scene

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--goals", choices=["oracle", "imagine"], default="oracle")
    ap.add_argument("--tasks", default="", help="comma-separated task names (default: all)")
    ap.add_argument("--out", default=None, help="write the per-run records as JSON here")
    args = ap.parse_args(argv)
    base = load_scene("shopping")
    rows = []
    for rep in range(args.repeats):
        scene = base if rep == 0 else shuffle_scene(base, seed=rep)
        for task in SHOPPING_TASKS:
            if args.tasks and task.name not in args.tasks.split(","):
                continue
            if args.goals == "imagine":
                try:
                    row = run_task_imagine(scene, task, ExecutionConfig())
                except Exception as exc:  # noqa: BLE001 - a failed stage is a failed run, recorded
                    row = {"task": task.name, "outcome": f"error: {type(exc).__name__}: {exc}", "in_region": False}
            else:
                row = run_task(scene, task, ExecutionConfig())
            row["repeat"] = rep
            rows.append(row)
            print(json.dumps(row), flush=True)
    ok = [r for r in rows if r["in_region"]]
    errs = [r["position_error_m"] for r in rows if r.get("position_error_m") is not None]
    plan = [t for r in rows for t in r.get("planning_ms", [])]
    summary = {"runs": len(rows), "in_success_region": len(ok), "success_rate": len(ok) / max(1, len(rows)),
               "mean_position_error_m": float(np.mean(errs)) if errs else None,
               "median_planning_ms": float(np.median(plan)) if plan else None,
               "outcomes": {o: sum(r["outcome"] == o for r in rows) for o in sorted({r["outcome"] for r in rows})}}
    print(json.dumps(summary, indent=2))
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"rows": rows, "summary": summary}, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
