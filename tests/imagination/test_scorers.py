"""Scorers: relations (graded, camera-relative directions), random, clip with a tiny random model, auto."""

from __future__ import annotations

import json
import string

import numpy as np
import pytest

from dream2real.errors import WeightsNotFoundError
from dream2real.imagination import SCORERS, ImagineConfig, imagine
from dream2real.imagination.config import ClipScorerConfig, RenderConfig
from dream2real.imagination.poses import build_grid
from dream2real.imagination.relations import RelationGeometry
from dream2real.imagination.scorers import ScoringContext
from tests.imagination.conftest import make_task


def _best(scene, relation, refs=(2,), **kw):
    cfg = ImagineConfig(grid=(41, 41, 3), scorer="relations", **kw)
    return imagine(scene, make_task(relation, refs), cfg, show_progress=False)


def test_relation_directions_follow_the_first_camera(scene):
    # the first camera looks straight down with its image's bottom toward -x and its right toward -y
    block = scene.object(2).centroid
    assert _best(scene, "in_front_of").goal_position[0] < block[0] - 0.05
    assert _best(scene, "behind").goal_position[0] > block[0] + 0.05
    assert _best(scene, "left_of").goal_position[1] > block[1] + 0.05
    assert _best(scene, "right_of").goal_position[1] < block[1] - 0.05


def test_inside_and_beside(scene):
    box = scene.object(4)
    p = _best(scene, "inside", (4,)).goal_position
    assert np.all(p[:2] > box.bbox[0][:2]) and np.all(p[:2] < box.bbox[1][:2])
    b = _best(scene, "beside").goal_position
    d = np.linalg.norm(b[:2] - scene.object(2).centroid[:2])
    assert 0.05 < d < 0.12


def test_relation_scores_are_graded(scene):
    geom = RelationGeometry(scene, "near", [2])
    c = np.array([[0.1 - 0.04 - 0.03 - k * 0.02, 0.0, 0.03] for k in range(5)])
    lo, hi = c - 0.03, c + 0.03
    s = geom.score(c, lo, hi)
    assert np.all(np.diff(s) < 0) and s[0] > 0.5 and 0 < s[-1]


def test_pattern_members_leave_out_strays(scene):
    geom = RelationGeometry(scene, "row", [2, 3, 4])
    assert 1 <= len(geom.refs) <= 3


def test_random_scorer_is_deterministic(scene):
    ctx = ScoringContext(scene, make_task(), build_grid(scene, scene.object(1), ImagineConfig(grid=(5, 5, 1))),
                         ImagineConfig(seed=3))
    s = SCORERS.create("random", ctx)
    a, b = s.score(ctx, np.arange(25)), s.score(ctx, np.arange(25)[::-1])[::-1]
    assert np.array_equal(a, b) and np.all((a >= 0) & (a < 1)) and len(set(a)) == 25


@pytest.fixture(scope="module")
def tiny_clip(tmp_path_factory):
    from transformers import CLIPConfig, CLIPModel, CLIPTokenizer

    d = tmp_path_factory.mktemp("tiny-clip")
    chars = list(string.ascii_lowercase) + list("0123456789.,'-")
    vocab = {c: i for i, c in enumerate(chars)}
    vocab.update({c + "</w>": len(chars) + i for i, c in enumerate(chars)})
    vocab["<|startoftext|>"] = len(vocab)
    vocab["<|endoftext|>"] = len(vocab)
    (d / "vocab.json").write_text(json.dumps(vocab))
    (d / "merges.txt").write_text("#version: 0.2\n")
    tok = CLIPTokenizer(str(d / "vocab.json"), str(d / "merges.txt"))
    cfg = CLIPConfig(
        text_config=dict(vocab_size=len(vocab), hidden_size=32, intermediate_size=37, num_hidden_layers=2,
                         num_attention_heads=2, max_position_embeddings=77, bos_token_id=vocab["<|startoftext|>"],
                         eos_token_id=vocab["<|endoftext|>"], pad_token_id=vocab["<|endoftext|>"]),
        vision_config=dict(image_size=32, patch_size=8, hidden_size=32, intermediate_size=37, num_hidden_layers=2,
                           num_attention_heads=2),
        projection_dim=16)
    out = d / "model"
    CLIPModel(cfg).save_pretrained(out)
    tok.save_pretrained(out)
    return out


def test_clip_scorer_with_tiny_model(scene, tiny_clip):
    cfg = ImagineConfig(grid=(15, 15, 1), scorer="clip", clip=ClipScorerConfig(model=str(tiny_clip), batch_size=16),
                        render=RenderConfig(size=48, views=(0, 1)))
    r = imagine(scene, make_task(), cfg, show_progress=False)
    assert r.scorer == "clip" and r.scorer_model == str(tiny_clip)
    assert r.counts["rendered"] == r.counts["scored"] > 0
    assert np.isfinite(r.score)
    r2 = imagine(scene, make_task(), cfg.replace(use_norm=False, vis_prior=True), show_progress=False)
    assert r2.scorer == "clip"


def test_explicit_clip_without_weights_is_a_clear_error(scene, tmp_path):
    cfg = ImagineConfig(grid=(11, 11, 1), scorer="clip", clip=ClipScorerConfig(model=str(tmp_path / "nowhere")))
    with pytest.raises(WeightsNotFoundError) as exc:
        imagine(scene, make_task(), cfg, show_progress=False)
    msg = str(exc.value)
    assert "nowhere" in msg and "--clip-model" in msg and "\n" not in msg


def test_auto_falls_back_to_relations(scene, tmp_path, capsys):
    cfg = ImagineConfig(grid=(11, 11, 1), scorer="auto", clip=ClipScorerConfig(model=str(tmp_path / "nowhere")))
    r = imagine(scene, make_task(), cfg, show_progress=False)
    assert r.scorer == "relations"
    assert "relations scorer instead" in capsys.readouterr().err
