"""Object identity and description back-ends: ``clip``, ``llm``, ``oracle`` (privileged) and ``basic``.

``basic`` needs no weights: it names objects by colour and size ("red object 1")
and is what ``labels="auto"`` falls back to when CLIP weights are not available.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

from dream2real.errors import ScanError, UserError, WeightsNotFoundError
from dream2real.perception.colour import colour_words
from dream2real.perception.config import PerceptionConfig
from dream2real.perception.describe import Description, size_word
from dream2real.perception.geometry import View
from dream2real.perception.model import ObjectModel
from dream2real.registry import Registry
from dream2real.scan.format import Scan


@dataclass
class LabelContext:
    scan: Scan
    views: list[View]
    labels: list[np.ndarray]  # per used view, (H, W) object ids
    cfg: PerceptionConfig
    descriptions: dict[int, Description] = field(default_factory=dict)  # per object id (perception/describe.py)


class Labeler(Protocol):
    def label(self, objects: list[ObjectModel], ctx: LabelContext) -> None: ...


LABELERS: Registry[Labeler] = Registry("labeler")

def colour_name(rgb: np.ndarray) -> str:
    """A plain colour word for (N, 3) colours in [0, 1]: the most common named colour of the pixels."""
    if len(rgb) == 0:
        return "grey"
    vals, counts = np.unique(colour_words(rgb), return_counts=True)
    return str(vals[np.argmax(counts)])


def _unique_names(names: list[str]) -> list[str]:
    """Suffix repeated names with 1, 2, ... so every object has its own name."""
    out, seen = [], {}
    totals = {n: names.count(n) for n in names}
    for n in names:
        if totals[n] > 1:
            seen[n] = seen.get(n, 0) + 1
            out.append(f"{n} {seen[n]}")
        else:
            out.append(n)
    return out


@LABELERS.register("basic")
class BasicLabeler:
    """Weight-free names from what perception measured (perception/describe.py): "red round object",
    "blue and white bowl 2", described as "a small red round object on the table". Nouns a user says
    ("the apple") are grounded against these measurements by the language stage's lexicon."""

    def __init__(self, cfg: PerceptionConfig, scan: Scan | None = None) -> None:
        self.cfg = cfg

    def label(self, objects: list[ObjectModel], ctx: LabelContext) -> None:
        for o in objects:
            d = ctx.descriptions.get(o.id)
            if d is not None:
                o.name, o.description = d.name, d.sentence()
            else:  # nothing measurable (too few points): its colour alone
                col, extent = colour_name(o.colors), float(np.max(o.size)) if len(o.size) else 0.0
                o.name, o.description = f"{col} object", f"a {size_word(extent)} {col} object"
            o.label_source, o.label_confidence = "basic", 0.0
        names = _unique_names([o.name for o in objects])
        for o, n in zip(objects, names, strict=True):
            o.name = n


@LABELERS.register("oracle")
class OracleLabeler:
    """Names and descriptions from a simulated scan's scene.json, matched by first-view mask overlap.
    PRIVILEGED: ground truth; simulated scans only."""

    def __init__(self, cfg: PerceptionConfig, scan: Scan | None = None) -> None:
        self.cfg = cfg
        if scan is not None:
            self._check(scan)

    @staticmethod
    def _check(scan: Scan) -> None:
        if not scan.has_ground_truth or not scan.has_masks:
            raise ScanError("oracle labels need a simulated scan with scene.json and masks/; "
                            "use --labels clip (or basic) for real scans")

    def label(self, objects: list[ObjectModel], ctx: LabelContext) -> None:
        scan = ctx.scan
        self._check(scan)
        gt = {int(o["id"]): o for o in scan.ground_truth().get("objects", [])}
        votes: dict[int, dict[int, int]] = {o.id: {} for o in objects}
        for view, lab in zip(ctx.views, ctx.labels, strict=True):
            gm = scan.mask(view.index).astype(np.int64)
            sel = (lab > 0) & (gm > 0) & (gm != 255)
            pairs, counts = np.unique(lab[sel].astype(np.int64) * 256 + gm[sel], return_counts=True)
            for p, c in zip(pairs, counts, strict=True):
                oid, gid = int(p // 256), int(p % 256)
                if oid in votes:
                    votes[oid][gid] = votes[oid].get(gid, 0) + int(c)
        for o in objects:
            v = votes.get(o.id, {})
            if v and max(v, key=v.get) in gt:
                g = gt[max(v, key=v.get)]
                o.name, o.description = g["name"], g.get("description", g["name"])
                o.label_confidence = v[max(v, key=v.get)] / max(1, sum(v.values()))
                o.extra["gt_id"] = int(g["id"])
            else:
                o.name, o.description, o.label_confidence = f"unknown object {o.id}", "an unknown object", 0.0
            o.label_source = "oracle"
        # two perceived objects on one ground-truth object: the one covering more of it is the object, the others
        # are pieces of it the segmentation cut off (named so; "the lying bottle" is not made ambiguous by them)
        best: dict[int, ObjectModel] = {}
        for o in objects:
            g = o.extra.get("gt_id")
            if g is not None and (g not in best or votes[o.id][g] > votes[best[g].id][g]):
                best[g] = o
        for o in objects:
            g = o.extra.get("gt_id")
            if g is not None and best[g] is not o:
                o.name, o.description = f"{o.name} fragment", f"a fragment of {o.description}"
                o.extra["fragment_of_gt_id"] = g
        names = _unique_names([o.name for o in objects])
        for o, n in zip(objects, names, strict=True):
            o.name = n


def _crop_views(o: ObjectModel, ctx: LabelContext, first_only: bool, max_views: int) -> list[np.ndarray]:
    """Square crops (RGB, outside the mask dimmed) from the views where the object is well visible."""
    cands = []
    for k, lab in enumerate(ctx.labels):
        if first_only and k > 0:
            break
        m = lab == o.id
        a = int(m.sum())
        if a < 16:
            continue
        vs, us = np.nonzero(m)
        h, w = m.shape
        touches = us.min() == 0 or vs.min() == 0 or us.max() == w - 1 or vs.max() == h - 1
        cands.append((a, touches, k, (vs.min(), vs.max(), us.min(), us.max())))
    if not cands:
        return []
    best = max(c[0] for c in cands)
    # well visible: at least half its largest visible area and not cut by the image border
    good = [c for c in cands if c[0] >= 0.5 * best and not c[1]] or [max(cands)]
    if len(good) > max_views:
        good = [good[i] for i in np.linspace(0, len(good) - 1, max_views).round().astype(int)]
    crops = []
    for _, _, k, (v0, v1, u0, u1) in good:
        rgb = ctx.views[k].rgb.astype(np.float32)
        m = ctx.labels[k] == o.id
        rgb = np.where(m[..., None], rgb, 0.35 * rgb + 0.65 * 127)  # keep context, but dim it
        cy, cx, s = (v0 + v1) / 2, (u0 + u1) / 2, max(v1 - v0, u1 - u0) * 1.25 + 8
        y0, x0 = int(round(cy - s / 2)), int(round(cx - s / 2))
        y1, x1 = y0 + int(s), x0 + int(s)
        h, w = m.shape
        pad = np.full((y1 - y0, x1 - x0, 3), 127.0, np.float32)
        sy0, sx0, sy1, sx1 = max(0, y0), max(0, x0), min(h, y1), min(w, x1)
        pad[sy0 - y0:sy1 - y0, sx0 - x0:sx1 - x0] = rgb[sy0:sy1, sx0:sx1]
        crops.append(pad.astype(np.uint8))
    return crops


class ClipModel:
    """A CLIP model loaded lazily from a local folder or the hub cache (never downloaded)."""

    MEAN = np.array([0.48145466, 0.4578275, 0.40821073], np.float32)
    STD = np.array([0.26862954, 0.26130258, 0.27577711], np.float32)

    def __init__(self, name: str, device: str = "cpu") -> None:
        from dream2real.imagination.scorers import clip_weights_available

        self.name, self.device = name, device
        local = Path(name).expanduser()
        # a cheap look first (a folder with a config, or a cached snapshot): without weights, "auto" falls back to
        # basic names without paying for importing torch and transformers (about 3 s on a 2-core CPU)
        if not clip_weights_available(name):
            raise self._missing()
        try:
            import torch  # noqa: F401
            from transformers import AutoModel, AutoTokenizer
        except ImportError as exc:
            raise WeightsNotFoundError("the clip labeler needs transformers: pip install 'dream2real[clip]'") from exc
        src = str(local) if local.is_dir() else name
        try:
            self.model = AutoModel.from_pretrained(src, local_files_only=True).eval().to(device)
            self.tok = AutoTokenizer.from_pretrained(src, local_files_only=True)
        except (OSError, ValueError) as exc:
            raise self._missing(f" ({type(exc).__name__})") from None
        self.size = int(self.model.config.vision_config.image_size)
        # CLIP or SigLIP (same interface; a softmax over the vocabulary ranks either's logits, SigLIP's bias is
        # the same for every entry); SigLIP wants its texts padded to full length and pixels in [-1, 1]
        self.family = str(getattr(self.model.config, "model_type", "clip"))
        if self.family not in ("clip", "siglip", "siglip2"):
            raise WeightsNotFoundError(f"{name!r} is a {self.family!r} model; labels take a CLIP or SigLIP model")
        if self.family != "clip":
            self.MEAN = self.STD = np.array([0.5, 0.5, 0.5], np.float32)


    def _missing(self, why: str = "") -> WeightsNotFoundError:
        local = Path(self.name).expanduser()
        where = str(local) if local.is_dir() else f"{local} (not a folder) and the Hugging Face hub cache"
        return WeightsNotFoundError(
            f"CLIP model {self.name!r} not found (looked in {where}); download it once with "
            f"`huggingface-cli download {self.name}` on a machine with internet, or pass a local folder with "
            f"--clip-model PATH, or use --labels basic{why}")
    def image_features(self, crops: list[np.ndarray]):
        import torch
        import torch.nn.functional as F

        x = torch.cat([F.interpolate(torch.from_numpy(np.ascontiguousarray(c)).permute(2, 0, 1)[None].float() / 255,
                                     size=(self.size, self.size), mode="bilinear", align_corners=False,
                                     antialias=True) for c in crops])
        x = (x - torch.from_numpy(self.MEAN)[:, None, None]) / torch.from_numpy(self.STD)[:, None, None]
        with torch.no_grad():
            out = self.model.get_image_features(pixel_values=x.to(self.device))
        out = getattr(out, "pooler_output", out)
        return F.normalize(out, dim=-1)

    def text_features(self, prompts: list[str]):
        import torch
        import torch.nn.functional as F

        pad = dict(padding="max_length", max_length=int(self.model.config.text_config.max_position_embeddings)) \
            if self.family != "clip" else dict(padding=True)
        enc = self.tok(prompts, truncation=True, return_tensors="pt", **pad)
        with torch.no_grad():
            out = self.model.get_text_features(input_ids=enc["input_ids"].to(self.device),
                                               attention_mask=enc["attention_mask"].to(self.device))
        out = getattr(out, "pooler_output", out)
        return F.normalize(out, dim=-1)

    @property
    def logit_scale(self) -> float:
        return float(self.model.logit_scale.exp().item())


def _article(word: str) -> str:
    return "an" if word[:1].lower() in "aeiou" else "a"


@LABELERS.register("clip")
class ClipLabeler:
    """Zero-shot names and colour/material attributes from CLIP, aggregated over the views that show the
    object well (mean log-probability). ``label_views="first"`` (or ``one_view``) scores the first view only."""

    def __init__(self, cfg: PerceptionConfig, scan: Scan | None = None) -> None:
        self.cfg = cfg
        self.clip = ClipModel(cfg.clip.model, cfg.device)  # loads now so "auto" can fall back early

    def per_view(self, objects: list[ObjectModel], ctx: LabelContext) -> dict[int, list[dict]]:
        """Per object, per crop: best name, colour and material (used by the llm labeler too)."""
        cfg = self.cfg
        first = cfg.one_view or cfg.clip.views == "first"
        clip = self.clip
        vocab = list(cfg.clip.vocabulary)
        tn = clip.text_features([f"a photo of {_article(v)} {v}." for v in vocab])
        results: dict[int, list[dict]] = {}
        for o in objects:
            crops = _crop_views(o, ctx, first, cfg.clip.max_views)
            if not crops:
                results[o.id] = []
                continue
            f = clip.image_features(crops)
            lp = (clip.logit_scale * f @ tn.T).log_softmax(-1).numpy()  # (views, names)
            agg = lp.mean(0)
            j = int(np.argmax(agg))
            name = vocab[j]
            cols = list(cfg.clip.colours)
            pairs = [f"{a} and {b}" for i, a in enumerate(cols) for b in cols[i + 1:]]
            cprompts = cols + pairs
            tc = clip.text_features([f"a photo of {_article(c)} {c} {name}." for c in cprompts])
            lc = (clip.logit_scale * f @ tc.T).log_softmax(-1).numpy()
            mats = list(cfg.clip.materials)
            tm = clip.text_features([f"a photo of {_article(name)} {name}."]
                                    + [f"a photo of {_article(m)} {m} {name}." for m in mats])
            lm = (clip.logit_scale * f @ tm.T).log_softmax(-1).numpy()
            results[o.id] = [
                {"name": vocab[int(np.argmax(lp[i]))], "colour": cprompts[int(np.argmax(lc[i]))],
                 "material": ([""] + mats)[int(np.argmax(lm[i]))]} for i in range(len(crops))]
            o.extra["clip"] = {"name": name, "name_prob": float(np.exp(agg[j])), "views": len(crops),
                               "colour": cprompts[int(np.argmax(lc.mean(0)))],
                               "material": ([""] + mats)[int(np.argmax(lm.mean(0)))]}
        return results

    def label(self, objects: list[ObjectModel], ctx: LabelContext) -> None:
        self.per_view(objects, ctx)
        for o in objects:
            info = o.extra.get("clip")
            if not info:
                BasicLabeler(self.cfg).label([o], ctx)
                continue
            words = [info["colour"], info["material"], info["name"]]
            phrase = " ".join(w for w in words if w)
            o.name, o.description = info["name"], f"{_article(phrase)} {phrase}"
            o.label_confidence, o.label_source = info["name_prob"], "clip"
        names = _unique_names([o.name for o in objects])
        for o, n in zip(objects, names, strict=True):
            o.name = n


@LABELERS.register("llm")
class LlmLabeler:
    """Per-view CLIP captions merged into one description by a language model (OpenAI-compatible client)."""

    def __init__(self, cfg: PerceptionConfig, scan: Scan | None = None) -> None:
        import importlib

        try:
            self.llm = importlib.import_module("dream2real.language.llm")
        except ImportError:
            raise UserError("the llm labeler needs the language-model client dream2real.language.llm, which is not "
                            "part of this installation yet; use --labels clip, basic or oracle") from None
        if not callable(getattr(self.llm, "complete", None)):
            raise UserError("dream2real.language.llm has no complete(prompt) function; use --labels clip or basic")
        self.cfg = cfg
        self._kw = {"model": cfg.llm.model} if cfg.llm.model else {}
        make = getattr(getattr(self.llm, "LLMConfig", None), "make", None)
        if make is not None:  # fail now, before the slow work, if no endpoint is configured
            make(**self._kw).check()
        self.clip = ClipLabeler(cfg)

    def _complete(self, prompt: str) -> str:
        return str(self.llm.complete(prompt, system="You name and describe objects seen by a robot's camera.",
                                     **self._kw))

    def label(self, objects: list[ObjectModel], ctx: LabelContext) -> None:
        per = self.clip.per_view(objects, ctx)
        for o in objects:
            caps = [" ".join(w for w in (c["colour"], c["material"], c["name"]) if w) for c in per.get(o.id, [])]
            if not caps:
                BasicLabeler(self.cfg).label([o], ctx)
                continue
            prompt = ("Several views of one object on a table were captioned as: " + "; ".join(caps)
                      + ". Reply with a short noun phrase naming the object, then a tab, then a one-line "
                        "description such as 'a blue and white bowl'.")
            reply = self._complete(prompt).strip().splitlines()[0] if caps else ""
            name, _, desc = reply.partition("\t")
            o.name = name.strip().lower() or o.extra["clip"]["name"]
            o.description = desc.strip() or f"{_article(caps[0])} {caps[0]}"
            o.label_source, o.label_confidence = "llm", o.extra["clip"]["name_prob"]
        names = _unique_names([o.name for o in objects])
        for o, n in zip(objects, names, strict=True):
            o.name = n


def make_labeler(cfg: PerceptionConfig, scan: Scan) -> tuple[Labeler, str]:
    """The labeler ``cfg.labels`` names; ``auto`` is clip when its weights load, else basic (with a notice)."""
    if cfg.labels == "auto":
        try:
            return LABELERS.create("clip", cfg, scan), "clip"
        except WeightsNotFoundError as exc:
            print(f"notice: CLIP weights unavailable, naming objects by their measured shape and colour instead "
                  f"({str(exc).split(';')[0]}); pass --labels clip with --clip-model PATH for learned names",
                  file=sys.stderr)
            return LABELERS.create("basic", cfg, scan), "basic"
    return LABELERS.create(cfg.labels, cfg, scan), cfg.labels
