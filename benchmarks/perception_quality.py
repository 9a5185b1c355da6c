"""Perception quality and speed on simulated scans (run on demand, not a unit test).

For each scene it scans (free camera, default 30 views at 640x480), builds the
SceneModel with the weight-free back-ends (geometric segmentation, basic labels:
no ground truth is used to build it), then compares against the simulator's
ground truth (evaluation code may read masks/ and scene.json):

- recovery: every ground-truth object (support cloths and furniture excluded) is
  matched one-to-one (Hungarian, on summed mask IoU over views) to a perceived object;
- mask IoU per (object, view) pair where the object is at least 30% visible
  (visible pixels / pixels of its full silhouette, occluders and image border included);
- surface distance: mean distance from the fused mesh's vertices to the true mesh
  (regenerated with dream2real.sim.assets.generate, placed at scene.json's pose), and
  the reverse (true surface -> fused) over the true surface that some view saw;
- whole objects: true objects split over several perceived ones, perceived objects merging several (or
  joining one to a piece of furniture);
- everyday names: each true object with a name unique in its scene, looked for by that name ("the box of
  cookies") among the objects as weight-free perception names them (measured shape, colour, size, through
  the lexicon): found, ambiguous, wrong, not found; and the shape classes measured per true kind;
- time to build the SceneModel.

    python benchmarks/perception_quality.py [--scenes shopping pool shelf] [--views 30] [--width 640 --height 480]
    python benchmarks/perception_quality.py --scans BENCH/scans/open-00* --work /tmp/pq --json pq.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("DREAM2REAL_QUIET", "1")


def silhouettes(gt_obj: dict, mesh_pts: np.ndarray, intr, poses: np.ndarray, pad: int) -> list[int]:
    """Pixel count of the object's full silhouette per view (on a canvas padded beyond the image)."""
    from scipy import ndimage

    from dream2real.scan.camera import project

    out = []
    for T in poses:
        uv, z = project(mesh_pts, intr, T)
        ok = z > 0
        u = np.round(uv[ok, 0]).astype(int) + pad
        v = np.round(uv[ok, 1]).astype(int) + pad
        W, H = intr.width + 2 * pad, intr.height + 2 * pad
        ins = (u >= 0) & (u < W) & (v >= 0) & (v < H)
        img = np.zeros((H, W), bool)
        img[v[ins], u[ins]] = True
        img = ndimage.binary_closing(img, iterations=2)
        img = ndimage.binary_fill_holes(img)
        out.append(int(img.sum()))
    return out


def true_mesh(o: dict):
    from scipy.spatial.transform import Rotation

    from dream2real.sim.assets import generate

    a = generate(o["shape"])
    R = Rotation.from_quat(o["quaternion"]).as_matrix()
    m = a.mesh.copy()
    m.vertices = m.vertices @ R.T + np.asarray(o["position"])
    return m


def naming(model, objs: list[dict], match: dict[int, int]) -> tuple[dict, dict]:
    """Can an instruction find each object by its everyday name? Each true object whose name is unique in the
    scene once numbers are dropped ("tomato 2" is a twin) is looked for with that name ("the box of cookies")
    among the perceived objects as weight-free perception names them; also, per true kind, the shape classes
    perception measured for it."""
    import re
    from collections import Counter, defaultdict

    from dream2real.errors import UserError
    from dream2real.language.grounding import GROUND_STOP, Grounder
    from dream2real.language.text import content_words, tokenize
    from dream2real.pipeline import scene_objects

    g = Grounder(scene_objects(model))
    base = Counter(re.sub(r" \d+$", "", o["name"]) for o in objs)
    out: Counter = Counter()
    shapes: dict[str, Counter] = defaultdict(Counter)
    for i, o in enumerate(objs):
        kind = o.get("shape", {}).get("type", o["name"])
        po = model.objects[match[i]] if i in match else None
        if po is not None and po.extra.get("describe"):
            shapes[kind][po.extra["describe"]["shape"]] += 1
        if base[re.sub(r" \d+$", "", o["name"])] > 1:
            out["twins"] += 1
            continue
        try:
            got = g.one(o["name"], content_words(tokenize(o["name"]), GROUND_STOP)).ids
            out["correct" if po is not None and got == [po.id] else "wrong"] += 1
        except UserError as exc:
            out["ambiguous" if "ambiguous" in str(exc) else "not_found"] += 1
    return dict(out), {k: dict(v) for k, v in shapes.items()}


def evaluate(scan_dir: Path, model) -> dict:
    import trimesh
    from scipy.optimize import linear_sum_assignment

    from dream2real.perception.fusion import mesh_distance
    from dream2real.scan.format import load_scan

    scan = load_scan(scan_dir)
    gt = scan.ground_truth()
    objs = [o for o in gt["objects"] if not ({"support", "furniture"} & set(o.get("tags", [])))]
    views = model.config["used_views"]
    gmasks = {v: scan.mask(v) for v in views}
    P = [o.id for o in model.objects]
    G = [int(o["id"]) for o in objs]
    inter = np.zeros((len(G), len(P), len(views)))
    gsz = np.zeros((len(G), len(views)))
    psz = np.zeros((len(P), len(views)))
    for k, v in enumerate(views):
        gm, pm = gmasks[v].astype(np.int64), model.labels[v].astype(np.int64)
        for i, g in enumerate(G):
            gsz[i, k] = (gm == g).sum()
        for j, p in enumerate(P):
            psz[j, k] = (pm == p).sum()
        pair = np.bincount((gm * 256 + pm).ravel(), minlength=256 * 256).reshape(256, 256)
        for i, g in enumerate(G):
            inter[i, :, k] = pair[g, P] if P else 0
    # whole objects: a true object split over several perceived ones (each holding >= 20% of its pixels and
    # lying mostly on it), and perceived objects that merge several true ones (>= 50% of each)
    I, gs, ps = inter.sum(2), gsz.sum(1), psz.sum(1)
    pieces = (I >= 0.2 * gs[:, None]) & (I >= 0.5 * ps[None, :]) if P else np.zeros((len(G), 0), bool)
    split = [objs[i]["name"] for i in range(len(G)) if pieces[i].sum() >= 2]
    merged = [[objs[i]["name"] for i in np.flatnonzero(I[:, j] >= 0.5 * gs)] for j in range(len(P))
              if (I[:, j] >= 0.5 * gs).sum() >= 2]
    # a true object whose pixels mostly went to a perceived object that is mostly furniture (a book joined to
    # the cabinet it stands in): furniture is not in G, so the count above cannot see it
    furn = [int(o["id"]) for o in gt["objects"] if "furniture" in set(o.get("tags", []))]
    if P and furn:
        fpix = np.zeros(len(P))
        for v in views:
            gm, pm = gmasks[v].astype(np.int64), model.labels[v].astype(np.int64)
            fpix += np.bincount(pm[np.isin(gm, furn)], minlength=256)[P]
        counted = {n for group in merged for n in group}
        for i in range(len(G)):
            j = int(I[i].argmax())
            if I[i, j] >= 0.5 * gs[i] and fpix[j] > I[i, j] and objs[i]["name"] not in counted:
                merged.append([objs[i]["name"], "furniture"])
    union = gsz[:, None, :] + psz[None, :, :] - inter
    iou = np.where(union > 0, inter / np.maximum(union, 1), 0)
    match: dict[int, int] = {}
    if P:
        r, c = linear_sum_assignment(-iou.sum(2))
        match = {int(i): int(j) for i, j in zip(r, c, strict=True) if iou[i, j].max() > 0.3}
    pairs, per_obj = [], {}
    surf = {}
    for i, o in enumerate(objs):
        m = true_mesh(o)
        pts, _ = trimesh.sample.sample_surface(m, 20000, seed=0)
        sil = silhouettes(o, np.asarray(pts), scan.intrinsics, scan.poses[views], pad=400)
        vis = gsz[i] / np.maximum(np.asarray(sil, float), 1)
        sel = vis >= 0.3
        ious = iou[i, match[i]][sel] if i in match else np.zeros(sel.sum())
        pairs += ious.tolist()
        per_obj[o["name"]] = {"matched": i in match, "mean_iou": round(float(ious.mean()) if len(ious) else 0, 3),
                              "pairs": int(sel.sum())}
        if i in match:
            po = model.objects[match[i]]
            if len(po.mesh_triangles):
                acc = mesh_distance(np.asarray(m.vertices, np.float32), np.asarray(m.faces, np.int32),
                                    po.mesh_vertices)
                comp = mesh_distance(po.mesh_vertices, po.mesh_triangles, np.asarray(pts, np.float32))
                # completeness only over true surface some camera saw (the underside never is)
                seen = comp < 0.02
                surf[o["name"]] = (float(acc.mean()), float(comp[seen].mean()) if seen.any() else float("nan"))
    names, shapes = naming(model, objs, match)
    pairs = np.asarray(pairs)
    accs = [a for a, _ in surf.values()]
    comps = [c for _, c in surf.values() if np.isfinite(c)]
    return {
        "gt_objects": len(objs), "perceived": len(P), "recovered": len(match),
        "missed": [o["name"] for i, o in enumerate(objs) if i not in match], "split": split, "merged": merged,
        "extra_objects": len(P) - len(match),
        "iou_pairs": int(len(pairs)), "iou_ge_0.8": round(float((pairs >= 0.8).mean()) if len(pairs) else 0, 3),
        "iou_mean": round(float(pairs.mean()) if len(pairs) else 0, 3),
        "surface_acc_mm": round(1000 * float(np.mean(accs)) if accs else float("nan"), 2),
        "surface_acc_max_mm": round(1000 * float(np.max(accs)) if accs else float("nan"), 2),
        "surface_comp_mm": round(1000 * float(np.mean(comps)) if comps else float("nan"), 2),
        "naming": names, "shapes_by_kind": shapes,
        "per_object": per_obj,
        "surface_per_object_mm": {k: [round(1000 * a, 2), round(1000 * c, 2)] for k, (a, c) in surf.items()},
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", nargs="+", default=["shopping", "pool", "shelf"])
    ap.add_argument("--scans", nargs="+", type=Path, default=None,
                    help="existing simulated scans instead (e.g. an open-suite bench folder's scans/*): copied into "
                         "--work without their scene models, then perceived there")
    ap.add_argument("--views", type=int, default=30)
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--voxel-size", type=float, default=0.004)
    ap.add_argument("--work", type=Path, default=None, help="keep scans here (default: a temporary folder)")
    ap.add_argument("--json", type=Path, default=None, help="also write the results here")
    args = ap.parse_args(argv)

    from dream2real.perception import PerceptionConfig, load_or_build
    from dream2real.sim.scanner import ScanConfig, scan_scene
    from dream2real.sim.scene import load_scene

    work = args.work or Path(tempfile.mkdtemp(prefix="d2r-perception-bench-"))
    work.mkdir(parents=True, exist_ok=True)
    results = {}
    jobs = [(p.name, p) for p in args.scans] if args.scans else [(n, None) for n in args.scenes]
    for name, src in jobs:
        if src is not None:
            import shutil

            scan_dir = work / name
            if not (scan_dir / "poses.txt").is_file():
                shutil.copytree(src, scan_dir, ignore=shutil.ignore_patterns("scene_model", "scene_models"),
                                dirs_exist_ok=True)
        else:
            scan_dir = work / f"{name}_{args.views}v_{args.width}"
        if not (scan_dir / "poses.txt").is_file():
            scan_scene(load_scene(name), scan_dir, ScanConfig(views=args.views, width=args.width, height=args.height,
                                                              camera="free"), overwrite=True)
        cfg = PerceptionConfig(segmenter="geometric", labels="basic", voxel_size=args.voxel_size)
        t, c = time.perf_counter(), time.process_time()
        model = load_or_build(scan_dir, cfg, rebuild=True)
        build_s = time.perf_counter() - t
        cpu_s = time.process_time() - c  # all threads; on a shared machine wall time overstates the cost
        res = evaluate(scan_dir, model)
        res["perceive_s"] = round(build_s, 1)
        res["perceive_cpu_s"] = round(cpu_s, 1)
        res["load_average"] = round(os.getloadavg()[0], 1)
        res["timings"] = {k: round(v, 2) for k, v in model.timings.items()}
        results[name] = res
        print(f"{name:9s} objects {res['recovered']}/{res['gt_objects']} recovered (+{res['extra_objects']} extra, "
              f"{len(res['split'])} split, {len(res['merged'])} merged)  "
              f"IoU>=0.8 in {100 * res['iou_ge_0.8']:.1f}% of {res['iou_pairs']} pairs (mean {res['iou_mean']:.3f})  "
              f"surface {res['surface_acc_mm']:.2f} mm mean (worst object {res['surface_acc_max_mm']:.2f}), "
              f"completeness {res['surface_comp_mm']:.2f} mm  perceive {build_s:.1f} s wall, {cpu_s:.1f} s CPU "
              f"(load average {res['load_average']})", flush=True)
    if len(results) > 1:
        tot = {k: sum(r[k] for r in results.values()) for k in ("gt_objects", "recovered", "extra_objects")}
        n_split = sum(len(r["split"]) for r in results.values())
        n_merged = sum(len(r["merged"]) for r in results.values())
        print(f"all {len(results)} scans: {tot['recovered']}/{tot['gt_objects']} objects found "
              f"({100 * tot['recovered'] / max(1, tot['gt_objects']):.1f}%), {n_split} split "
              f"({100 * n_split / max(1, tot['gt_objects']):.1f}%), {n_merged} merged perceived objects, "
              f"{tot['extra_objects']} extra perceived objects (furniture pieces included)", flush=True)
        nm: dict[str, int] = {}
        for r in results.values():
            for k, v in r["naming"].items():
                nm[k] = nm.get(k, 0) + v
        asked = sum(v for k, v in nm.items() if k != "twins")
        print(f"everyday names (weight-free): {nm.get('correct', 0)}/{asked} objects found by their name "
              f"({100 * nm.get('correct', 0) / max(1, asked):.1f}%); {nm.get('ambiguous', 0)} ambiguous, "
              f"{nm.get('wrong', 0)} wrong, {nm.get('not_found', 0)} not found; {nm.get('twins', 0)} twins not asked",
              flush=True)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")
    else:
        json.dump(results, sys.stdout, indent=1)
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
