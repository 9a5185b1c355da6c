"""Scorers of imagined arrangements, registered by name.

- ``clip``: transformers ``CLIPModel`` (name or local folder, never downloaded). Score =
  sim(image, goal caption) / sim(image, normalising caption); ``use_norm=False`` drops the
  division (D2R-No-Norm), ``vis_prior`` scores the normalising caption alone (D2R-Vis-Prior).
  Several views are averaged.
- ``relations``: offline geometric score of the TaskSpec's relation (:mod:`.relations`).
- ``random``: a seeded hash of the pose index (Physics-Only).
- ``auto``: ``clip`` when its weights load, otherwise ``relations`` with a printed notice.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from dream2real.errors import UserError, WeightsNotFoundError
from dream2real.registry import Registry

CLIP_GPU_DEFAULT = "openai/clip-vit-large-patch14-336"
CLIP_CPU_DEFAULT = "openai/clip-vit-base-patch32"
OPENAI_MEAN = (0.48145466, 0.4578275, 0.40821073)
OPENAI_STD = (0.26862954, 0.26130258, 0.27577711)


@dataclass
class ScoringContext:
    model: Any  # SceneModel
    task: Any  # TaskSpec
    grid: Any  # CandidateGrid
    cfg: Any  # ImagineConfig
    valid: Any = None  # (X, Y, Z, O) physically valid candidates, when known


class Scorer(Protocol):
    name: str
    needs_images: bool
    input_size: int  # preferred render size (0 = any)

    def score(self, ctx: ScoringContext, flat: np.ndarray, images: Any | None) -> np.ndarray: ...


SCORERS: Registry[Scorer] = Registry("scorer")


def resolve_device(device: str) -> str:
    """``auto`` -> cuda when there is one, else cpu; an explicit device must exist here (never silently ignored)."""
    import re

    import torch

    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device == "cpu":
        return device
    m = re.fullmatch(r"cuda(?::(\d+))?", device)
    if m is None:
        raise UserError(f"--device {device!r}: use auto, cpu, cuda or cuda:N")
    count = torch.cuda.device_count() if torch.cuda.is_available() else 0
    if int(m.group(1) or 0) >= count:
        have = f"{count} CUDA device(s)" if count else "no CUDA device"
        raise UserError(f"--device {device}: this machine has {have}; use --device auto or cpu")
    return device


# ---------------------------------------------------------------------------- relations
class RelationsScorer:
    name = "relations"
    needs_images = False
    input_size = 0

    def __init__(self, ctx: ScoringContext) -> None:
        from dream2real.imagination.relations import RelationGeometry, upright_preference

        task = ctx.task
        constraints = list(getattr(task, "constraints", None) or ([task.relation] if task.relation else []))
        places = [c for c in constraints if not c.is_orientation]
        if not constraints:
            raise UserError("the instruction has no spatial relation the offline relations scorer understands "
                            "(inside, on, beside, near, in front of, behind, left/right of, under, between, row, "
                            "triangle, X); rephrase it or use --scorer clip")
        movable = ctx.model.object(task.movable)
        if not places:  # only turned: it stays about where it is
            self.geoms = [RelationGeometry(ctx.model, "stay", [], {}, movable)]
        else:
            self.geoms = [RelationGeometry(ctx.model, c.type, list(c.references), dict(c.params), movable)
                          for c in places]
        for geom in self.geoms:  # fail early on unknown types
            geom.score(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)))
        self.geom = self.geoms[0]
        # orientation cue: the instruction asks for upright / standing, or the row's references stand; a grid
        # of the goal's own rotations (orientations "auto") already achieves the orientation asked
        self.upright = (bool(getattr(task, "upright", False)) or self.geom.references_stand()) \
            and not getattr(ctx.grid, "goal_oriented", False)
        g = ctx.grid
        self.orient = None
        self.offset = None  # per orientation: moved centroid -> whole-object centre (rows)
        if self.geom.type == "row":
            from dream2real.imagination.relations import amodal_offset

            d = amodal_offset(movable.points, self.geom.cameras)
            if np.any(d):
                self.offset = np.einsum("oij,j->oi", g.rotations, d)
        # centre of mass over the support: the background is right below the moved centroid's column
        # (an object hanging over a shelf's edge with its centre in the air scores less)
        from dream2real.imagination.validity import background_union

        self.bg = background_union(ctx.model, ctx.task.movable)
        self.probe = np.linspace(0.0, float(ctx.cfg.validity.support_gap), 6)
        if self.upright and len(g.rotations) > 1:
            self.orient = upright_preference(g.rotations, g.axes, g.ext_lo, g.ext_hi)

    def score(self, ctx: ScoringContext, flat: np.ndarray, images: Any | None = None) -> np.ndarray:
        g = ctx.grid
        return self.score_at(ctx, g.translations(flat), g.unravel(flat)[3])

    def score_at(self, ctx: ScoringContext, t: np.ndarray, o: np.ndarray) -> np.ndarray:
        """Scores of goal centroids ``t`` (N, 3) in the grid's orientations ``o`` (N,): any positions, not only
        the grid's (the best grid pose is refined between grid points with this)."""
        g = ctx.grid
        c = t if self.offset is None else t + self.offset[o]
        lo, hi = t + g.ext_lo[o], t + g.ext_hi[o]
        out = self.geom.score(c, lo, hi)
        for geom in self.geoms[1:]:  # every constraint of the goal holds: the product of their scores
            out = out * geom.score(t, lo, hi)
        if self.orient is not None:
            out = out * self.orient[o]
        if self.bg is not None and len(t):
            low = t[:, 2] + g.ext_lo[o, 2]
            cols = np.array([[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1]], float) * 0.01  # the column +- 1 cm
            pts = np.repeat(np.repeat(t[:, None, None, :], len(cols), 1), len(self.probe), 2)
            pts[..., :2] += cols[None, :, None]
            pts[..., 2] = low[:, None, None] - self.probe[None, None]
            d = self.bg.query(pts.reshape(-1, 3).astype(np.float32)).reshape(len(t), len(cols), -1)
            out = np.where((d < 0.0).any(2).all(1), out, 0.3 * out)
        return out


@SCORERS.register("relations")
def _relations(ctx: ScoringContext) -> Scorer:
    return RelationsScorer(ctx)


# ---------------------------------------------------------------------------- random
class RandomScorer:
    name = "random"
    needs_images = False
    input_size = 0

    def __init__(self, ctx: ScoringContext) -> None:
        self.seed = np.uint64(ctx.cfg.seed & 0xFFFFFFFF)

    def score(self, ctx: ScoringContext, flat: np.ndarray, images: Any | None = None) -> np.ndarray:
        # splitmix64 of (index, seed): the same pose always gets the same score, whatever is scored with it
        with np.errstate(over="ignore"):
            x = np.asarray(flat, np.uint64) * np.uint64(0x9E3779B97F4A7C15) + self.seed * np.uint64(0xBF58476D1CE4E5B9)
            x ^= x >> np.uint64(30)
            x *= np.uint64(0xBF58476D1CE4E5B9)
            x ^= x >> np.uint64(27)
            x *= np.uint64(0x94D049BB133111EB)
            x ^= x >> np.uint64(31)
        return (x >> np.uint64(11)).astype(np.float64) / float(1 << 53)


@SCORERS.register("random")
def _random(ctx: ScoringContext) -> Scorer:
    return RandomScorer(ctx)


# ---------------------------------------------------------------------------- clip
def hf_cache_dir() -> str:
    try:
        from huggingface_hub.constants import HF_HUB_CACHE

        return str(HF_HUB_CACHE)
    except Exception:  # pragma: no cover - very old hub
        return str(Path.home() / ".cache" / "huggingface" / "hub")


def clip_weights_available(name: str) -> bool:
    """Cheap check (no transformers import): a local folder with a config, or a cached snapshot."""
    p = Path(name).expanduser()
    if p.is_dir():
        return (p / "config.json").is_file()
    try:
        from huggingface_hub import try_to_load_from_cache

        return isinstance(try_to_load_from_cache(name, "config.json"), str)
    except Exception:
        return False


def _missing(name: str) -> WeightsNotFoundError:
    return WeightsNotFoundError(
        f"CLIP weights {name!r} not found (looked in the folder {Path(name).expanduser()} and the Hugging Face "
        f"cache {hf_cache_dir()}; downloads are disabled); on a connected machine run "
        f"`huggingface-cli download {name}` and copy the cache, or pass --clip-model /path/to/saved/model")


# image-text model families the scorer takes, with their default pixel statistics (a model folder's
# preprocessor_config.json overrides them)
FAMILIES = {"clip": (OPENAI_MEAN, OPENAI_STD), "siglip": ((0.5, 0.5, 0.5), (0.5, 0.5, 0.5)),
            "siglip2": ((0.5, 0.5, 0.5), (0.5, 0.5, 0.5))}


def _preprocessor_config(name: str) -> Path | None:
    """The model's preprocessor_config.json: in its folder, or in the hub cache (never downloaded)."""
    p = Path(name).expanduser() / "preprocessor_config.json"
    if p.is_file():
        return p
    try:
        from huggingface_hub import try_to_load_from_cache

        got = try_to_load_from_cache(name, "preprocessor_config.json")
        return Path(got) if isinstance(got, str) else None
    except Exception:
        return None


class ClipScorer:
    name = "clip"
    needs_images = True

    def __init__(self, ctx: ScoringContext) -> None:
        os.environ.setdefault("HF_HUB_OFFLINE", "1")
        os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
        cfg = ctx.cfg
        # a cheap look for weights before importing torch (about 1.5 s): "auto" then falls back at no cost
        if not any(clip_weights_available(n) for n in ([cfg.clip.model] if cfg.clip.model
                                                       else [CLIP_CPU_DEFAULT, CLIP_GPU_DEFAULT])):
            raise _missing(cfg.clip.model or CLIP_CPU_DEFAULT)
        self.device = resolve_device(cfg.clip.device)
        name = cfg.clip.model or (CLIP_GPU_DEFAULT if self.device.startswith("cuda") else CLIP_CPU_DEFAULT)
        self.model_name = name
        if not clip_weights_available(name):
            raise _missing(name)
        import torch
        try:
            from transformers import AutoModel, AutoTokenizer

            self.model = AutoModel.from_pretrained(name, local_files_only=True).to(self.device).eval()
            self.tokenizer = AutoTokenizer.from_pretrained(name, local_files_only=True)
        except (OSError, ValueError) as exc:
            raise _missing(name) from exc
        self.precision = cfg.clip.precision
        self.model = _reduced(self.model, self.precision, self.device)
        # CLIP (softmax-trained) or SigLIP (sigmoid-trained): the same interface, different logits (see score)
        self.family = str(getattr(self.model.config, "model_type", "clip"))
        if self.family not in FAMILIES:
            raise UserError(f"{name!r} is a {self.family!r} model; the image-text scorer takes "
                            f"{' or '.join(FAMILIES)} models")
        mean, std = FAMILIES[self.family]
        pp = _preprocessor_config(name)
        if pp is not None:
            import json

            d = json.loads(pp.read_text())
            mean, std = tuple(d.get("image_mean", mean)), tuple(d.get("image_std", std))
        self.dtype = {"fp16": torch.float16, "bf16": torch.bfloat16}.get(self.precision)  # inputs' dtype
        self.mean = torch.tensor(mean, device=self.device).view(1, 3, 1, 1)
        self.std = torch.tensor(std, device=self.device).view(1, 3, 1, 1)
        self.input_size = int(self.model.config.vision_config.image_size)
        self.batch = cfg.clip.batch_size
        self.use_norm, self.vis_prior = cfg.use_norm, cfg.vis_prior
        caps = [ctx.task.goal_caption, ctx.task.normalising_caption]
        # SigLIP was trained on texts padded to its full length; CLIP on texts padded to the longest in the batch
        pad = dict(padding="max_length", max_length=int(self.model.config.text_config.max_position_embeddings)) \
            if self.family != "clip" else dict(padding=True)
        with torch.no_grad():
            tok = self.tokenizer(caps, truncation=True, return_tensors="pt", **pad).to(self.device)
            tf = self.model.get_text_features(**tok)
            tf = tf if isinstance(tf, torch.Tensor) else tf.pooler_output
            self.text = torch.nn.functional.normalize(tf.float(), dim=-1)
        self.scale = float(self.model.logit_scale.detach().exp())
        bias = getattr(self.model, "logit_bias", None)
        self.bias = float(bias.detach().reshape(-1)[0]) if bias is not None and self.family != "clip" else 0.0

    def preprocess(self, images):
        """uint8/float (N, 3, H, W) tensors -> normalised model input (resize on the tensor, no PIL)."""
        import torch

        x = images.to(self.device, non_blocking=True).float()
        if images.dtype == torch.uint8:
            x = x / 255.0
        if x.shape[-1] != self.input_size or x.shape[-2] != self.input_size:
            x = torch.nn.functional.interpolate(x, size=(self.input_size, self.input_size), mode="bicubic",
                                                align_corners=False, antialias=True).clamp(0, 1)
        x = (x - self.mean) / self.std
        return x.to(self.dtype) if self.dtype is not None else x

    def similarities(self, images):
        """(N, 2) logits for (goal, normalising) captions: scaled cosine similarities (+ SigLIP's bias)."""
        import torch

        out = []
        with torch.no_grad():
            for s in range(0, len(images), self.batch):
                f = self.model.get_image_features(pixel_values=self.preprocess(images[s:s + self.batch]))
                f = f if isinstance(f, torch.Tensor) else f.pooler_output
                out.append(self.scale * torch.nn.functional.normalize(f.float(), dim=-1) @ self.text.T + self.bias)
        return torch.cat(out).cpu().numpy().astype(np.float64)

    def score(self, ctx: ScoringContext, flat: np.ndarray, images: Any | None) -> np.ndarray:
        if images is None:
            raise ValueError("clip scorer needs rendered images")
        B, V = images.shape[:2]
        sims = self.similarities(images.reshape(B * V, *images.shape[2:])).reshape(B, V, 2)
        goal, norm = sims[..., 0], sims[..., 1]
        if self.vis_prior:
            s = norm
        elif self.use_norm and self.family == "clip":
            s = goal / np.where(np.abs(norm) < 1e-6, 1e-6, norm)  # the paper's ratio of CLIP similarities
        elif self.use_norm:
            # SigLIP scores each caption on its own, through a sigmoid: the ratio of the two probabilities is
            # about exp(goal - norm) where both are small, so the normalised score is the logits' difference
            # (defined whatever their signs, which CLIP's ratio of similarities is not)
            s = goal - norm
        else:
            s = goal
        return s.mean(1)


def _reduced(model, precision: str, device: str):
    """``model`` at the chosen precision: int8 dynamic quantisation of the linear layers (CPU kernels only), or
    half-precision weights (GPU)."""
    import torch

    if precision == "fp32":
        return model
    if precision == "int8":
        if device != "cpu":
            raise UserError("--clip-precision int8 runs on the CPU only; use fp16 or bf16 on a GPU")
        import warnings

        with warnings.catch_warnings():  # torch's own int8 kernels are marked for a later move to torchao
            warnings.simplefilter("ignore")
            return torch.ao.quantization.quantize_dynamic(model, {torch.nn.Linear}, dtype=torch.qint8)
    if device == "cpu":
        raise UserError(f"--clip-precision {precision} is for a GPU (this CPU has no fast half-precision "
                        "kernels); use int8 or fp32 on the CPU")
    return model.to(torch.float16 if precision == "fp16" else torch.bfloat16)


@SCORERS.register("clip")
def _clip(ctx: ScoringContext) -> Scorer:
    return ClipScorer(ctx)


@SCORERS.register("auto")
def _auto(ctx: ScoringContext) -> Scorer:
    try:
        return ClipScorer(ctx)
    except WeightsNotFoundError as exc:
        print(f"dream2real imagine: notice: {str(exc).split(';')[0]}; using the offline relations scorer instead",
              file=sys.stderr)
        return RelationsScorer(ctx)
