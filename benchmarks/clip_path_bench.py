"""The CLIP path end to end: renders scored per second and instruction-to-goal time (run on demand).

Without real weights it builds a randomly initialised CLIP of the real architecture (ViT-B/32, the CPU
default, or ViT-L/14-336, the paper's GPU model) with a character tokenizer, so the timing is that of the
real network; the scores mean nothing. With ``--clip-model NAME_OR_DIR`` it uses real weights.

    python benchmarks/clip_path_bench.py [--arch vit-b32|vit-l14-336] [--device auto|cpu|cuda] [--grid shopping]
    python benchmarks/clip_path_bench.py --arch vit-l14-336 --device cuda --json clip_gpu.json   # on a GPU

It scans the shopping scene (16 views, 480x360), perceives it once (weight-free back-ends), then times
``imagine`` with the CLIP scorer: the whole call (instruction to goal) and the scorer's own share, and
reports the device's name (``torch.cuda.get_device_name``) with every figure.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("DREAM2REAL_QUIET", "1")

ARCHS = {  # the real sizes (openai/clip-vit-base-patch32, openai/clip-vit-large-patch14-336)
    "vit-b32": dict(vision=dict(hidden_size=768, intermediate_size=3072, num_hidden_layers=12,
                                num_attention_heads=12, image_size=224, patch_size=32),
                    text=dict(hidden_size=512, intermediate_size=2048, num_hidden_layers=12, num_attention_heads=8),
                    projection_dim=512),
    "vit-l14-336": dict(vision=dict(hidden_size=1024, intermediate_size=4096, num_hidden_layers=24,
                                    num_attention_heads=16, image_size=336, patch_size=14),
                        text=dict(hidden_size=768, intermediate_size=3072, num_hidden_layers=12,
                                  num_attention_heads=12), projection_dim=768),
}


def random_clip(arch: str, out: Path) -> Path:
    """A random CLIP of the real architecture ``arch``, saved with a character-level tokenizer."""
    from transformers import CLIPConfig, CLIPModel, CLIPTokenizer

    chars = list("abcdefghijklmnopqrstuvwxyz0123456789.,'-")
    vocab = {c: i for i, c in enumerate(chars)}
    vocab.update({c + "</w>": len(chars) + i for i, c in enumerate(chars)})
    vocab["<|startoftext|>"] = len(vocab)
    vocab["<|endoftext|>"] = len(vocab)
    out.mkdir(parents=True, exist_ok=True)
    (out / "vocab.json").write_text(json.dumps(vocab))
    (out / "merges.txt").write_text("#version: 0.2\n")
    tok = CLIPTokenizer(str(out / "vocab.json"), str(out / "merges.txt"))
    a = ARCHS[arch]
    cfg = CLIPConfig(text_config=dict(vocab_size=len(vocab), max_position_embeddings=77,
                                      bos_token_id=vocab["<|startoftext|>"], eos_token_id=vocab["<|endoftext|>"],
                                      pad_token_id=vocab["<|endoftext|>"], **a["text"]),
                     vision_config=a["vision"], projection_dim=a["projection_dim"])
    CLIPModel(cfg).save_pretrained(out / "model")
    tok.save_pretrained(out / "model")
    return out / "model"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--arch", choices=sorted(ARCHS), default="vit-b32")
    ap.add_argument("--clip-model", default=None, help="real weights instead of a random model")
    ap.add_argument("--device", default="auto")
    ap.add_argument("--grid", default="shopping")
    ap.add_argument("--batch-size", type=int, default=32)
    ap.add_argument("--precision", default="fp32", choices=["fp32", "int8", "fp16", "bf16"])
    ap.add_argument("--image-budget", type=int, default=None,
                    help="most poses the search scores (default: the config's; 0: the offline scorers' rule)")
    ap.add_argument("--work", type=Path, default=None)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)

    import torch

    from dream2real.imagination import imagine
    from dream2real.imagination.config import ClipScorerConfig, ImagineConfig, SearchConfig, parse_grid
    from dream2real.imagination.scorers import resolve_device
    from dream2real.language import parse_instruction
    from dream2real.perception import PerceptionConfig, load_or_build
    from dream2real.pipeline import scene_objects
    from dream2real.sim.scanner import ScanConfig, scan_scene
    from dream2real.sim.scene import load_scene

    work = args.work or Path(tempfile.mkdtemp(prefix="d2r-clip-bench-"))
    device = resolve_device(args.device)
    card = torch.cuda.get_device_name(torch.device(device)) if device.startswith("cuda") else "CPU"
    model_dir = args.clip_model or str(random_clip(args.arch, work / "clip"))
    scan = work / "scan"
    if not (scan / "poses.txt").is_file():
        scan_scene(load_scene("shopping"), scan, ScanConfig(views=16, width=480, height=360, camera="free"))
    model = load_or_build(scan, PerceptionConfig(labels="basic"))
    task = parse_instruction("put the apple inside the blue and white bowl", scene_objects(model))
    shape, orients = parse_grid(args.grid)
    search = {} if args.image_budget is None else {"search": SearchConfig(image_budget=args.image_budget)}
    cfg = ImagineConfig(grid=shape, scorer="clip", **search,
                        clip=ClipScorerConfig(model=model_dir, batch_size=args.batch_size, device=device,
                                              precision=args.precision),
                        **({"orientations": orients} if orients else {}))
    t0 = time.perf_counter()
    result = imagine(model, task, cfg, show_progress=False)
    total = time.perf_counter() - t0
    scored = int(result.counts.get("scored", 0))
    score_s = float(result.timings.get("score", 0.0))
    res = {"device": card, "arch": "real weights" if args.clip_model else f"random {args.arch}",
           "model": model_dir, "grid": args.grid, "renders_scored": scored,
           "renders_per_s": round(scored / score_s, 1) if score_s else None,
           "instruction_to_goal_s": round(total, 1), "timings": {k: round(v, 2) for k, v in result.timings.items()},
           "image_budget": cfg.search.image_budget, "precision": args.precision, "search_levels": result.search_levels,
           "goal_position": [round(float(v), 4) for v in result.goal_position]}
    print(f"{card}: {res['arch']}, {scored} renders scored, {res['renders_per_s']} renders/s, "
          f"instruction to goal {total:.1f} s", flush=True)
    if args.json:
        args.json.write_text(json.dumps(res, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
