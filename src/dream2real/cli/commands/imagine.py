"""``dream2real imagine``: scan + instruction -> goal pose, heatmap, renders and report."""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

NAME = "imagine"
HELP = "imagine rearrangements of a scanned scene and pick the best goal pose for an instruction"
ORDER = 50
DESCRIPTION = (HELP + ". Writes result.json (goal position/quaternion/transform of the movable object's frame: "
               "origin at its scanned centroid, world axes), heatmap.png, best.png, topk.png and report.html.")


def _floats(text: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in text.replace(",", " ").split())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas, got {text!r}") from None
    if len(vals) not in (4, 6):
        raise argparse.ArgumentTypeError("expected xmin,ymin,xmax,ymax (optionally ,zmin,zmax)")
    return vals


def _views(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(v) for v in text.replace(",", " ").split())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected view indices like 0 or 0,3,7, got {text!r}") from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scan", type=Path, help="scan folder (its scene model is built on first use and cached)")
    parser.add_argument("instruction", help='what to do, e.g. "put the apple inside the bowl"')
    parser.add_argument("--out", required=True, type=Path, help="output run folder")
    parser.add_argument("--scorer", default="auto", help="auto (default) | clip | relations | random")
    parser.add_argument("--grid", default="default",
                        help="preset shopping | pool | shelf | default, or NXxNYxNZ (e.g. 60x60x5)")
    from dream2real.imagination.config import ORIENTATIONS

    parser.add_argument("--orientations", choices=list(ORIENTATIONS), default=None,
                        help="none | yaw4 | yaw8 (turns about the vertical) | axis24 (the 24 rotations about the "
                        "object's principal axes, 6-DoF); default from --grid")
    parser.add_argument("--workspace", type=_floats, default=None, metavar="XMIN,YMIN,XMAX,YMAX[,ZMIN,ZMAX]",
                        help="candidate region (default: the support surfaces around the objects)")
    parser.add_argument("--clip-model", default=None,
                        help="CLIP name or local folder (default ViT-L/14-336 on a GPU, ViT-B/32 on a CPU)")
    parser.add_argument("--views", type=_views, default=(0,), help="scan camera indices to render (default 0)")
    parser.add_argument("--render-size", type=int, default=0, help="render size (default: the scorer's input)")
    parser.add_argument("--batch-size", type=int, default=32)
    parser.add_argument("--device", default="auto")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--top-k", type=int, default=8)
    parser.add_argument("--dense", action="store_true", help="score every valid pose (no coarse-to-fine)")
    parser.add_argument("--no-smooth", action="store_true", help="D2R-No-Smooth ablation")
    parser.add_argument("--show-distractors", action="store_true", help="D2R-Distract ablation")
    parser.add_argument("--no-norm", action="store_true", help="D2R-No-Norm ablation")
    parser.add_argument("--vis-prior", action="store_true", help="D2R-Vis-Prior ablation")
    parser.add_argument("--one-view", action="store_true", help="D2R-One-View ablation (first view's points)")
    from dream2real.imagination.config import VISUAL_MODELS, ImagineConfig

    parser.add_argument("--visual-model", choices=list(VISUAL_MODELS), default=None,
                        help=f"what candidates are rendered from (default {ImagineConfig.visual_model}): mesh | points "
                        "| one_view | nerf (voxel-nerf fields: trained on first use, about a minute per object, "
                        "cached in the scan); --one-view overrides it")
    parser.add_argument("--parser", choices=["rules", "llm"], default="rules", help="instruction parser")
    parser.add_argument("--segmenter", default=None, help="perception segmenter back-end (when building)")
    parser.add_argument("--labels", default=None, help="perception labelling back-end (when building)")
    parser.add_argument("--rebuild", action="store_true", help="rebuild the cached scene model")
    parser.add_argument("--overwrite", action="store_true", help="replace a non-empty output folder")


def _perception_config(args: argparse.Namespace, PerceptionConfig):
    """Fill only the fields the perception stage's config has (it is built by another package)."""
    import inspect

    wanted = {"segmenter": args.segmenter, "labels": args.labels}
    try:
        names = {f.name for f in dataclasses.fields(PerceptionConfig)}
    except TypeError:
        names = set(inspect.signature(PerceptionConfig).parameters)
    return PerceptionConfig(**{k: v for k, v in wanted.items() if v is not None and k in names})


def run(args: argparse.Namespace) -> int:
    from dream2real.errors import UserError
    from dream2real.utils.io import check_output_dir

    check_output_dir(args.out, args.overwrite)
    t0 = time.perf_counter()
    from dream2real.imagination import ImagineConfig, imagine, parse_grid, write_run

    shape, ori = parse_grid(args.grid)
    cfg = ImagineConfig(grid=shape, orientations=args.orientations or ori or "none", workspace=args.workspace,
                        scorer=args.scorer, smoothing=not args.no_smooth, coarse_to_fine=not args.dense,
                        render_size=args.render_size, views=args.views, show_distractors=args.show_distractors,
                        use_norm=not args.no_norm, vis_prior=args.vis_prior,
                        visual_model="one_view" if args.one_view else args.visual_model or ImagineConfig.visual_model,
                        seed=args.seed,
                        clip_model=args.clip_model, device=args.device, batch_size=args.batch_size, top_k=args.top_k)
    try:
        from dream2real.perception import PerceptionConfig, load_or_build
    except ImportError:
        raise UserError("the perception stage is not available in this installation; "
                        "cannot build a scene model") from None
    model = load_or_build(args.scan, _perception_config(args, PerceptionConfig), rebuild=args.rebuild)
    t_model = time.perf_counter() - t0
    from dream2real.language import ObjectInfo, parse_instruction

    t1 = time.perf_counter()
    objects = [ObjectInfo(int(s["id"]), s["name"], s.get("description") or s["name"],
                          tuple(s["centroid"]) if s.get("centroid") is not None else None,
                          tuple(s["size"]) if s.get("size") is not None else None) for s in model.summaries()]
    task = parse_instruction(args.instruction, objects, parser=args.parser)
    t_parse = time.perf_counter() - t1
    result = imagine(model, task, cfg)
    result.timings = {"scene_model": t_model, "parse": t_parse, **result.timings}
    result.timings["total"] = sum(v for k, v in result.timings.items() if k != "total")
    write_run(result, args.out, overwrite=args.overwrite)
    p, q = result.goal_position, result.goal_quaternion
    print(f"{result.movable_name} -> position [{p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}] quaternion "
          f"[{q[0]:.3f}, {q[1]:.3f}, {q[2]:.3f}, {q[3]:.3f}] (score {result.score:.4f}, scorer {result.scorer}; "
          f"{result.counts['valid']} valid of {result.counts['sampled']}, {result.counts['scored']} scored) "
          f"in {result.timings['total']:.1f} s; wrote {args.out}")
    return 0
