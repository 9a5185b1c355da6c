"""``dream2real models``: every learned back-end, the weights it needs, where it looks, and whether they are here."""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import dataclass
from pathlib import Path

NAME = "models"
HELP = "list the learned back-ends (CLIP, SAM, text embedder, LLM), their weights and whether they are present"
DESCRIPTION = (HELP + ". Nothing is downloaded: for weights that are missing it prints the command that fetches "
               "them on a machine with internet access. --check loads each present model and runs one tiny "
               "forward pass.")
ORDER = 90


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--check", action="store_true", help="load each present model and run a tiny forward pass")
    parser.add_argument("--clip-model", default=None, metavar="NAME_OR_DIR",
                        help="CLIP weights for the scorer and labeller (default: the configured ones)")
    parser.add_argument("--sam-model", default=None, metavar="NAME_OR_DIR", help="SAM weights (default configured)")
    parser.add_argument("--embedder", default=None, metavar="DIR",
                        help="sentence-embedding model folder (default $DREAM2REAL_TEXT_EMBEDDER)")


@dataclass
class Backend:
    name: str  # what it is
    used_by: str  # the option that selects it
    weights: str  # hub id or folder
    config: str  # where the weights are set
    kind: str = "hf"  # hf: a transformers model; folder: a local folder only; endpoint: a served model


def backends(args: argparse.Namespace) -> list[Backend]:
    from dream2real.imagination.scorers import CLIP_CPU_DEFAULT, CLIP_GPU_DEFAULT
    from dream2real.language.embed import ENV_VAR
    from dream2real.perception.config import DEFAULT_CLIP_MODEL, DEFAULT_SAM_MODEL

    clip = args.clip_model
    embedder = args.embedder or os.environ.get(ENV_VAR) or ""
    return [
        Backend("CLIP scorer (the paper's; default on a CPU)", "--scorer clip (auto when present)",
                clip or CLIP_CPU_DEFAULT, "imagination.clip.model / --clip-model"),
        Backend("CLIP scorer (default on a GPU)", "--scorer clip --device cuda", clip or CLIP_GPU_DEFAULT,
                "imagination.clip.model / --clip-model"),
        Backend("CLIP object labels", "--labels clip (auto when present)", clip or DEFAULT_CLIP_MODEL,
                "perception.clip.model / --label-clip-model"),
        Backend("SAM segmentation", "--segmenter sam", args.sam_model or DEFAULT_SAM_MODEL,
                "perception.sam.model / --sam-model"),
        Backend("sentence embedder (grounding by meaning)", "--embedder DIR", embedder,
                f"language.rules.embedder / ${ENV_VAR}", kind="folder"),
        Backend("language model (llm parser and labels)", "--parser llm, --labels llm",
                os.environ.get("DREAM2REAL_LLM_BASE_URL", ""), "$DREAM2REAL_LLM_BASE_URL, $DREAM2REAL_LLM_MODEL",
                kind="endpoint"),
    ]


def present(b: Backend) -> bool:
    from dream2real.imagination.scorers import clip_weights_available

    if b.kind == "endpoint":
        return bool(b.weights)
    if b.kind == "folder":
        return bool(b.weights) and (Path(b.weights).expanduser() / "config.json").is_file()
    return clip_weights_available(b.weights)  # a folder with config.json, or a cached hub snapshot


def where(b: Backend) -> str:
    from dream2real.imagination.scorers import hf_cache_dir

    if b.kind == "endpoint":
        return "an OpenAI-compatible server"
    if b.kind == "folder":
        return str(Path(b.weights).expanduser()) if b.weights else "(no folder given)"
    p = Path(b.weights).expanduser()
    return str(p) if p.is_dir() else f"the folder {p}, or the Hugging Face cache {hf_cache_dir()}"


def fetch(b: Backend) -> str:
    if b.kind == "endpoint":
        return "serve a model (e.g. vLLM or llama.cpp) and set DREAM2REAL_LLM_BASE_URL"
    if b.kind == "folder":
        return ("huggingface-cli download sentence-transformers/all-MiniLM-L6-v2 --local-dir DIR, "
                "then pass --embedder DIR")
    return (f"huggingface-cli download {b.weights}   (then copy the cache to this machine, or add "
            f"--local-dir DIR and pass the folder)")


def check(b: Backend) -> str:
    """Load the model and run one tiny forward pass; "ok (...)" or what failed."""
    import numpy as np

    try:
        if b.kind == "endpoint":
            from dream2real.language.config import LLMConfig

            LLMConfig.make().check()
            return "endpoint configured (not called)"
        if b.kind == "folder":
            from dream2real.language.embed import TextEmbedder

            v = TextEmbedder(b.weights).embed(["cup"])
            return f"ok (embedding of size {v.shape[-1]})"
        if b.name.startswith("SAM"):
            from PIL import Image

            from dream2real.perception.config import PerceptionConfig, SamConfig
            from dream2real.perception.segment import SEGMENTERS

            seg = SEGMENTERS.create("sam", PerceptionConfig(segmenter="sam", sam=SamConfig(model=b.weights)))
            # transformers' automatic mask generation post-processes with torchvision's box NMS
            res = seg._load()(Image.fromarray(np.zeros((48, 64, 3), np.uint8)), points_per_batch=16)
            return f"ok ({len(res['masks'])} masks on a blank image)"
        from dream2real.perception.labels import ClipModel

        m = ClipModel(b.weights)
        img = m.image_features([np.zeros((m.size, m.size, 3), np.uint8)])
        txt = m.text_features(["a photo of a cup."])
        return f"ok (image and text embeddings of size {img.shape[-1]}, similarity {float(img @ txt.T):+.3f})"
    except Exception as exc:  # a broken model folder: say what happened, keep checking the others
        return f"FAILED: {type(exc).__name__}: {' '.join(str(exc).split())[:200]}"


def run(args: argparse.Namespace) -> int:
    failed = 0
    for b in backends(args):
        here = present(b)
        print(f"{b.name}\n  used by:  {b.used_by}\n  weights:  {b.weights or '(none configured)'}  [{b.config}]\n"
              f"  looks in: {where(b)}\n  present:  {'yes' if here else 'no'}")
        if not here:
            print(f"  to fetch: {fetch(b)}")
        elif args.check:
            result = check(b)
            failed += result.startswith("FAILED")
            print(f"  check:    {result}")
        print()
    sys.stdout.flush()
    return 1 if failed else 0
