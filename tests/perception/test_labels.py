"""Labelers: clip on a tiny random CLIP the test builds (no downloads), fallbacks and clear errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from dream2real.errors import UserError, WeightsNotFoundError
from dream2real.perception import LABELERS, PerceptionConfig, SceneModel
from dream2real.perception.config import ClipLabelsConfig
from dream2real.perception.geometry import make_view
from dream2real.perception.labels import LabelContext, colour_name, make_labeler
from dream2real.perception.pipeline import CACHE_DIR
from dream2real.scan.format import load_scan


@pytest.fixture(scope="module")
def tiny_clip(tmp_path_factory) -> Path:
    """A randomly initialised CLIP with a character-level tokenizer written here (vocab + merges)."""
    from transformers import CLIPConfig, CLIPModel, CLIPTokenizer

    d = tmp_path_factory.mktemp("tiny-clip")
    chars = list("abcdefghijklmnopqrstuvwxyz.,'-")
    vocab: dict[str, int] = {}
    for c in chars + [c + "</w>" for c in chars] + ["<|startoftext|>", "<|endoftext|>"]:
        vocab[c] = len(vocab)
    (d / "vocab.json").write_text(json.dumps(vocab))
    (d / "merges.txt").write_text("#version: 0.2\n")
    tok = CLIPTokenizer(str(d / "vocab.json"), str(d / "merges.txt"))
    eos = vocab["<|endoftext|>"]
    cfg = CLIPConfig(
        text_config=dict(vocab_size=len(vocab), hidden_size=32, intermediate_size=64, num_hidden_layers=1,
                         num_attention_heads=2, max_position_embeddings=77, bos_token_id=vocab["<|startoftext|>"],
                         eos_token_id=eos, pad_token_id=eos),
        vision_config=dict(hidden_size=32, intermediate_size=64, num_hidden_layers=1, num_attention_heads=2,
                           image_size=32, patch_size=8),
        projection_dim=16)
    CLIPModel(cfg).save_pretrained(d)
    tok.save_pretrained(d)
    return d


def _ctx(scan_root: Path, model: SceneModel, first_only: bool = False) -> tuple[list, LabelContext]:
    scan = load_scan(scan_root)
    used = [0] if first_only else model.config["used_views"]
    views = [make_view(i, scan.rgb(i), scan.depth(i), scan.poses[i], scan.intrinsics) for i in used]
    objs = SceneModel.load(scan_root / CACHE_DIR).objects
    return objs, LabelContext(scan, views, [model.labels[i].astype(int) for i in used], PerceptionConfig())


@pytest.mark.parametrize("label_views", ["all", "first"])
def test_clip_labels_from_the_vocabulary(tiny_clip, shop_scan, shop_model, label_views):
    vocab = ["apple", "bowl", "banana", "toy duck", "box"]
    clip = ClipLabelsConfig(model=str(tiny_clip), vocabulary=vocab, views=label_views, colours=["red", "blue", "white"],
                            materials=["metal", "wicker"])
    cfg = PerceptionConfig(labels="clip", clip=clip)
    objs, ctx = _ctx(shop_scan, shop_model, first_only=label_views == "first")
    ctx.cfg = cfg
    LABELERS.create("clip", cfg).label(objs, ctx)
    for o in objs:
        assert o.label_source == "clip"
        assert o.name.rstrip(" 0123456789") in vocab
        assert o.description.startswith(("a ", "an ")) and o.extra["clip"]["name"] in o.description
        assert 0 <= o.label_confidence <= 1
        if label_views == "first":
            assert o.extra["clip"]["views"] == 1
    assert len({o.name for o in objs}) == len(objs)  # names are unique


def test_clip_labels_choose_what_a_direct_computation_chooses(tiny_clip, shop_scan, shop_model):
    """Per object: the crops the labeller scores, embedded directly with transformers; the name is the vocabulary
    entry with the highest mean (over views) log-probability, the documented aggregation."""
    import numpy as np
    import torch
    import torch.nn.functional as F
    from transformers import AutoTokenizer, CLIPModel

    from dream2real.perception.labels import ClipModel, _crop_views

    vocab = ["apple", "bowl", "banana", "toy duck", "box", "mug"]
    clip = ClipLabelsConfig(model=str(tiny_clip), vocabulary=vocab, colours=["red", "blue"], materials=["metal"])
    cfg = PerceptionConfig(labels="clip", clip=clip)
    objs, ctx = _ctx(shop_scan, shop_model)
    ctx.cfg = cfg
    LABELERS.create("clip", cfg).label(objs, ctx)
    model = CLIPModel.from_pretrained(str(tiny_clip)).eval()
    tok = AutoTokenizer.from_pretrained(str(tiny_clip))
    size = model.config.vision_config.image_size
    with torch.no_grad():
        enc = tok([f"a photo of {'an' if v[0] in 'aeiou' else 'a'} {v}." for v in vocab], padding=True,
                  return_tensors="pt")
        t = model.get_text_features(**enc)
        t = F.normalize(t if isinstance(t, torch.Tensor) else t.pooler_output, dim=-1)
        checked = 0
        for o in objs:
            crops = _crop_views(o, ctx, False, clip.max_views)
            if not crops:
                continue
            x = torch.cat([F.interpolate(torch.from_numpy(np.ascontiguousarray(c)).permute(2, 0, 1)[None].float()
                                         / 255, size=(size, size), mode="bilinear", align_corners=False,
                                         antialias=True) for c in crops])
            x = (x - torch.from_numpy(ClipModel.MEAN)[:, None, None]) / torch.from_numpy(ClipModel.STD)[:, None, None]
            f = model.get_image_features(pixel_values=x)
            f = F.normalize(f if isinstance(f, torch.Tensor) else f.pooler_output, dim=-1)
            logp = (model.logit_scale.exp() * f @ t.T).log_softmax(-1).mean(0)
            assert o.extra["clip"]["name"] == vocab[int(logp.argmax())], o.id
            assert o.extra["clip"]["views"] == len(crops)
            checked += 1
    assert checked >= 5


def test_missing_clip_weights_name_the_model_and_the_fix(tmp_path):
    missing = tmp_path / "no-such-clip"
    with pytest.raises(WeightsNotFoundError) as exc:
        LABELERS.create("clip", PerceptionConfig(clip=ClipLabelsConfig(model=str(missing))))
    msg = str(exc.value)
    assert str(missing) in msg and "--clip-model" in msg and "huggingface-cli download" in msg


def test_auto_falls_back_to_basic_names_with_a_notice(shop_scan, capsys, tmp_path):
    scan = load_scan(shop_scan)
    cfg = PerceptionConfig(labels="auto", clip=ClipLabelsConfig(model=str(tmp_path / "none")))
    labeler, name = make_labeler(cfg, scan)
    assert name == "basic"
    assert "notice" in capsys.readouterr().err


def test_basic_names_are_colour_words():
    import numpy as np

    assert colour_name(np.tile([[0.85, 0.1, 0.1]], (10, 1))) == "red"
    assert colour_name(np.tile([[0.1, 0.2, 0.85]], (10, 1))) == "blue"
    assert colour_name(np.tile([[0.95, 0.95, 0.95]], (10, 1))) == "white"


def test_oracle_refuses_real_scans(tmp_path):
    from tests.perception.conftest import synthetic_frame, write_one_frame

    rgb, depth, intr = synthetic_frame(boxes=[(60, 50, 90, 80, 0.05)])
    scan = load_scan(write_one_frame(tmp_path / "s", rgb, depth, intr))
    with pytest.raises(UserError, match="simulated scan"):
        LABELERS.create("oracle", PerceptionConfig(), scan)


def test_llm_labeler_without_an_endpoint_is_a_clear_error(monkeypatch):
    monkeypatch.delenv("DREAM2REAL_LLM_BASE_URL", raising=False)
    with pytest.raises(UserError):
        LABELERS.create("llm", PerceptionConfig())


def test_oracle_names_a_cut_off_piece_as_a_fragment(shop_scan, shop_model):
    """Two perceived objects on one ground-truth object: the larger keeps the name, the other is its fragment
    (so the name stays unambiguous for the parser)."""
    import dataclasses

    import numpy as np

    scan = load_scan(shop_scan)
    used = shop_model.config["used_views"]
    views = [make_view(i, scan.rgb(i), scan.depth(i), scan.poses[i], scan.intrinsics) for i in used]
    labels = [shop_model.labels[i].copy() for i in used]
    oracle = LABELERS.create("oracle", PerceptionConfig(), scan)
    named = [dataclasses.replace(o) for o in shop_model.objects]
    oracle.label(named, LabelContext(scan, views, labels, PerceptionConfig()))
    apple = next(o for o in named if o.name == "apple")
    piece = dataclasses.replace(apple, id=max(o.id for o in named) + 1)
    for lab in labels:  # the top fifth of the apple's pixels in every view become the piece
        vs, us = np.nonzero(lab == apple.id)
        if len(vs):
            cut = vs < np.percentile(vs, 20)
            lab[vs[cut], us[cut]] = piece.id
    objects = [dataclasses.replace(o) for o in named] + [piece]
    oracle.label(objects, LabelContext(scan, views, labels, PerceptionConfig()))
    names = {o.id: o.name for o in objects}
    assert names[apple.id] == "apple" and names[piece.id] == "apple fragment"
    assert sorted(n for n in names.values() if n != "apple fragment") == sorted(o.name for o in named)
