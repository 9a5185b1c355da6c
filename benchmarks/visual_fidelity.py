"""Fidelity of the visual models: renders of held-out arrangements vs the simulator's true render.

For each movable object of a simulated scene, the object is moved to new poses
(random position on the table and yaw, no collision) and the scene is rendered
from scan cameras by the simulator (the truth) and by each visual model:

- ``points``: perception's fused coloured points, imagination's point-splat renderer;
- ``mesh``: perception's TSDF mesh (vertex colours), densely sampled and splatted by the same renderer
  (imagination's ``visual_model="mesh"``);
- ``nerf-baked``: voxel-nerf fields baked into coloured points, same renderer;
- ``nerf``: voxel-nerf fields rendered directly (background cached, objects composited by depth).

The background field excludes every evaluated object; objects that stay put are
composited at their scanned pose. The scene model is built with the privileged
oracle segmenter (evaluation only), so differences come from the visual models.
Prints a Markdown table (PSNR / SSIM over the image, PSNR over the changed region)
and writes JSON with ``--out``.

    python benchmarks/visual_fidelity.py --scene shopping --objects apple,orange,cookies,banana
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from scipy.spatial.transform import Rotation


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def sample_poses(world, name: str, others: list[str], ws, n: int, rng) -> list[tuple[np.ndarray, np.ndarray]]:
    """New (position, quaternion) of one object: random x-y in the workspace and yaw, clear of the others."""
    p = world.p
    pos0, q0 = world.object_pose(name)
    body = world.objects[name].body
    out = []
    for _ in range(2000):
        if len(out) == n:
            break
        xy = rng.uniform([ws[0], ws[1]], [ws[2], ws[3]])
        yaw = rng.uniform(-np.pi, np.pi)
        q = (Rotation.from_euler("z", yaw) * Rotation.from_quat(q0)).as_quat()
        pos = np.array([xy[0], xy[1], pos0[2]])
        world.set_object_pose(name, pos, q)
        p.performCollisionDetection(physicsClientId=world.client)
        clear = all(not p.getClosestPoints(body, world.objects[o].body, 0.01, physicsClientId=world.client)
                    for o in others)
        if clear:
            out.append((pos, q))
    world.set_object_pose(name, pos0, q0)
    return out


def rigid(pos, quat) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(quat).as_matrix()
    T[:3, 3] = pos
    return T


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="shopping")
    ap.add_argument("--scan", type=Path, help="use this simulated scan instead of making one")
    ap.add_argument("--views", type=int, default=24)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--objects", default="apple,orange,cookies,banana")
    ap.add_argument("--poses", type=int, default=4, help="held-out arrangements per object")
    ap.add_argument("--render-views", default="0,9", help="scan views to render from (0 = the scoring view)")
    ap.add_argument("--size", type=int, default=224, help="render size (square centre crop, as the scorer sees)")
    ap.add_argument("--steps", type=int, default=None, help="voxel-nerf steps (default: the config's)")
    ap.add_argument("--resolution", type=int, default=None)
    ap.add_argument("--bg-steps", type=int, default=None)
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0 = torch's default)")
    ap.add_argument("--fields", type=Path, help="folder caching the trained fields (reused when present)")
    ap.add_argument("--bg-splat", type=float, default=None, help="background splat scale (render.py's default)")
    ap.add_argument("--obj-splat", type=float, default=None, help="object splat scale (render.py's default)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)

    import dream2real.imagination.render as render_mod
    from dream2real.imagination.render import PointRenderer, square_intrinsics
    from dream2real.perception.config import PerceptionConfig
    from dream2real.perception.pipeline import build_scene_model
    from dream2real.scan.format import load_scan
    from dream2real.sim.scene import scene_from_ground_truth
    from dream2real.sim.world import SimWorld
    from dream2real.visual.composite import render_arrangement, render_background
    from dream2real.visual.metrics import psnr, ssim
    from dream2real.visual.scene import fit_background_nerf, fit_object_nerf
    from dream2real.visual.voxel_nerf import VoxelNerfConfig, VoxelRadianceField, background_config

    if args.bg_splat is not None:
        render_mod.BACKGROUND_SPLAT_SCALE = args.bg_splat
    if args.obj_splat is not None:
        render_mod.OBJECT_SPLAT_SCALE = args.obj_splat

    tmp = tempfile.TemporaryDirectory(prefix="d2r-fidelity-")
    scan_dir = args.scan
    if scan_dir is None:
        from dream2real.sim.scanner import ScanConfig, scan_scene
        from dream2real.sim.scene import load_scene

        scan_dir = Path(tmp.name) / "scan"
        scan_scene(load_scene(args.scene), scan_dir, ScanConfig(views=args.views, width=args.width,
                                                                height=args.height, camera="free", seed=args.seed))
    scan = load_scan(scan_dir)
    gt = scan.ground_truth()
    t = time.perf_counter()
    sm = build_scene_model(scan, PerceptionConfig(segmenter="oracle", labels="oracle"))
    log(f"scene model: {time.perf_counter() - t:.1f} s, {len(sm.objects)} objects")
    by_name = {o.name: o for o in sm.objects}
    names = [n for n in args.objects.split(",") if n]
    missing = [n for n in names if n not in by_name]
    if missing:
        raise SystemExit(f"objects {missing} not in the scene model (have {sorted(by_name)})")
    V = scan.num_views
    test_views = [i for i in range(V) if i % 6 == 3]
    train_views = [i for i in range(V) if i % 6 != 3]

    # ---------------------------------------------------------------- voxel-nerf fields
    ocfg = VoxelNerfConfig(**{k: v for k, v in (("steps", args.steps), ("resolution", args.resolution))
                              if v is not None})
    fields, field_stats = {}, {}
    from dream2real.visual.scene import background_views, object_views

    def cached(key: str, fit):
        """Train (timing wall and CPU seconds) or load a field from --fields."""
        path = args.fields / f"{key}.npz" if args.fields else None
        if path is not None and path.is_file():
            f = VoxelRadianceField.load(path)
            f.stats = json.loads(path.with_suffix(".json").read_text())
            return f
        c0 = time.process_time()
        f = fit()
        f.stats["cpu_s"] = time.process_time() - c0
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            f.save(path)
            path.with_suffix(".json").write_text(json.dumps(f.stats) + "\n")
        return f

    for n in names:
        o = by_name[n]
        f = cached(f"object_{n}", lambda o=o: fit_object_nerf(sm, scan, o.id, ocfg, view_ids=train_views))
        held = object_views(scan, sm.labels, o.id, test_views)
        fields[n] = f
        field_stats[n] = {**f.stats, "dims": list(f.dims), "heldout_psnr": f.psnr_on(held)}
        log(f"{n}: {f.stats['train_s']:.1f} s ({f.stats['cpu_s']:.1f} CPU s), grid {f.dims}, held-out PSNR "
            f"{field_stats[n]['heldout_psnr']:.2f} dB")
    bcfg = background_config(**({"steps": args.bg_steps} if args.bg_steps else {}))
    ex = [by_name[n].id for n in names]
    bg = cached("background", lambda: fit_background_nerf(scan, sm.labels, ex, bcfg, view_ids=train_views,
                                                          z_range=(-0.02, 0.2)))
    bg_held = background_views(scan, sm.labels, ex, test_views)
    field_stats["background"] = {**bg.stats, "dims": list(bg.dims), "heldout_psnr": bg.psnr_on(bg_held)}
    log(f"background: {bg.stats['train_s']:.1f} s ({bg.stats['cpu_s']:.1f} CPU s), grid {bg.dims}, held-out PSNR "
        f"{field_stats['background']['heldout_psnr']:.2f} dB")

    # baked points: objects from their fields, the support from the background field
    baked = {n: fields[n].bake_points() for n in names}
    bg_pts, bg_cols = bg.bake_points()

    # the nerf-baked model: evaluated objects from their fields, the support and every other object from
    # the background field (which holds them)
    empty = (np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32))
    baked_sets = {o.id: baked.get(o.name, empty) for o in sm.objects}
    baked_sets[0] = (bg_pts, bg_cols)

    # ---------------------------------------------------------------- held-out arrangements
    rng = np.random.default_rng(args.seed)
    rviews = [int(v) for v in args.render_views.split(",")]
    intr = square_intrinsics(scan.intrinsics, args.size)
    rows = []
    spec = scene_from_ground_truth(gt)
    gt_by_name = {o["name"]: o for o in gt["objects"]}
    with SimWorld(spec, with_robot=False) as world:
        ws = spec.workspace
        bg_cache = {v: render_background(bg, intr, scan.poses[v]) for v in rviews}
        for n in names:
            o = by_name[n]
            others = [m for m in world.objects if m != n]
            T0 = rigid(gt_by_name[n]["position"], gt_by_name[n]["quaternion"])
            poses = sample_poses(world, n, others, ws, args.poses, rng)
            before = {v: world.render(intr, scan.poses[v])[2] == world.objects[n].instance_id for v in rviews}
            renderers = {key: PointRenderer(sm, o.id, [x.id for x in sm.objects], size=args.size,
                                            views=tuple(rviews), visual=visual, point_sets=sets)
                         for key, visual, sets in (("points", "points", None), ("mesh", "mesh", None),
                                                   ("nerf-baked", "points", baked_sets))}
            for pos, q in poses:
                motion = rigid(pos, q) @ np.linalg.inv(T0)
                obj_pose = motion.copy()
                obj_pose[:3, 3] = motion[:3, :3] @ o.centroid + motion[:3, 3]
                world.set_object_pose(n, pos, q)
                for vi, v in enumerate(rviews):
                    true_rgb, _, true_mask = world.render(intr, scan.poses[v])
                    # where the object is now or was: the pixels a visual model must get right
                    changed = (true_mask == world.objects[n].instance_id) | before[v]
                    preds = {}
                    t = time.perf_counter()
                    for key, r in renderers.items():
                        preds[key] = r.render(obj_pose[None])[0, vi].permute(1, 2, 0).numpy()
                    t_pts = (time.perf_counter() - t) / 3
                    t = time.perf_counter()
                    layers = [(fields[m], motion if m == n else np.eye(4)) for m in names]
                    layers.sort(key=lambda lm: lm[0] is fields[n])  # static objects first, the moved one last
                    rgb, _ = render_arrangement(bg_cache[v], layers)
                    t_nerf = time.perf_counter() - t
                    preds["nerf"] = (rgb.numpy() * 255).round().astype(np.uint8)
                    for key, img in preds.items():
                        rows.append({"object": n, "view": v, "model": key, "psnr": psnr(img, true_rgb),
                                     "ssim": ssim(img, true_rgb),
                                     "psnr_object": psnr(img, true_rgb, _dilate(changed, 3)),
                                     "render_s": t_nerf if key == "nerf" else t_pts})
                    if args.out and len(rows) <= 4 * len(rviews):
                        _save_strip(args.out.with_suffix(f".{n}.v{v}.png"), true_rgb, preds)
            world.set_object_pose(n, T0[:3, 3], Rotation.from_matrix(T0[:3, :3]).as_quat())

    models = ["points", "mesh", "nerf-baked", "nerf"]
    summary = {}
    print(f"\nscene {gt['scene']}: {len(rows) // len(models)} renders per model ({args.size}x{args.size}, "
          f"views {rviews}), objects {names}\n")
    print("| model | PSNR (dB) | SSIM | object-region PSNR (dB) | render time (ms) |")
    print("|---|---|---|---|---|")
    for m in models:
        r = [x for x in rows if x["model"] == m]
        summary[m] = {k: float(np.mean([x[k] for x in r])) for k in ("psnr", "ssim", "psnr_object", "render_s")}
        s = summary[m]
        print(f"| {m} | {s['psnr']:.2f} | {s['ssim']:.3f} | {s['psnr_object']:.2f} | {1000 * s['render_s']:.0f} |")
    print("\n| field | grid | train (s) | train (CPU s) | steps | held-out PSNR (dB) |")
    print("|---|---|---|---|---|---|")
    for n, st in field_stats.items():
        print(f"| {n} | {'x'.join(map(str, st['dims']))} | {st['train_s']:.1f} | {st['cpu_s']:.1f} | {st['steps']} | "
              f"{st['heldout_psnr']:.2f} |")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"summary": summary, "fields": field_stats, "rows": rows,
                                        "args": {k: str(v) for k, v in vars(args).items()},
                                        "torch_threads": torch.get_num_threads()}, indent=2) + "\n")
    return 0


def _dilate(mask: np.ndarray, px: int) -> np.ndarray:
    t = torch.from_numpy(mask.astype(np.float32))[None, None]
    return (torch.nn.functional.max_pool2d(t, 2 * px + 1, 1, px)[0, 0] > 0.5).numpy()


def _save_strip(path: Path, truth: np.ndarray, preds: dict[str, np.ndarray]) -> None:
    from PIL import Image

    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.concatenate([truth, *preds.values()], 1)).save(path)


if __name__ == "__main__":
    raise SystemExit(main())
