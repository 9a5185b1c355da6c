"""The CLIP scorer against a straightforward re-computation of the paper's formula, on a tiny random CLIP of the
real architecture: embeddings normalised, logit scale, goal caption over normalising caption, mean over views.
Fails if the formula, the caption order, an ablation or batching is broken."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from dream2real.imagination import ImagineConfig
from dream2real.imagination.config import ClipScorerConfig
from dream2real.imagination.scorers import OPENAI_MEAN, OPENAI_STD, ClipScorer, ScoringContext
from tests.imagination.test_scorers import tiny_clip  # noqa: F401  (the fixture: a random CLIP saved locally)

torch = pytest.importorskip("torch")
GOAL, NORM = "an apple inside a blue bowl", "an apple and a blue bowl"


def _scorer(model_dir, goal=GOAL, norm=NORM, batch=32, precision="fp32", **kw) -> tuple[ClipScorer, ScoringContext]:
    cfg = ImagineConfig(scorer="clip", clip=ClipScorerConfig(model=str(model_dir), batch_size=batch, device="cpu",
                                                             precision=precision), **kw)
    ctx = ScoringContext(model=None, task=SimpleNamespace(goal_caption=goal, normalising_caption=norm), grid=None,
                         cfg=cfg)
    return ClipScorer(ctx), ctx


def _images(n: int, views: int, size: int = 32, seed: int = 0):
    rng = np.random.default_rng(seed)
    return torch.from_numpy(rng.integers(0, 256, (n, views, 3, size, size), dtype=np.uint8))


def _reference(model_dir, images, goal=GOAL, norm=NORM) -> np.ndarray:
    """(N, V, 2) scaled cosine similarities to (goal, norm), computed directly with transformers."""
    from transformers import AutoTokenizer, CLIPModel

    model = CLIPModel.from_pretrained(str(model_dir)).eval()
    tok = AutoTokenizer.from_pretrained(str(model_dir))
    n, v = images.shape[:2]
    x = images.reshape(n * v, 3, 32, 32).float() / 255.0
    x = (x - torch.tensor(OPENAI_MEAN).view(1, 3, 1, 1)) / torch.tensor(OPENAI_STD).view(1, 3, 1, 1)
    with torch.no_grad():
        img = model.get_image_features(pixel_values=x)
        img = img if isinstance(img, torch.Tensor) else img.pooler_output
        enc = tok([goal, norm], padding=True, return_tensors="pt")
        txt = model.get_text_features(**enc)
        txt = txt if isinstance(txt, torch.Tensor) else txt.pooler_output
    img = img / img.norm(dim=-1, keepdim=True)
    txt = txt / txt.norm(dim=-1, keepdim=True)
    return (model.logit_scale.exp() * img @ txt.T).detach().numpy().reshape(n, v, 2).astype(np.float64)


def _sims(s: ClipScorer, images) -> np.ndarray:
    n, v = images.shape[:2]
    return s.similarities(images.reshape(n * v, *images.shape[2:])).reshape(n, v, 2)


def test_scores_are_the_papers_formula(tiny_clip):  # noqa: F811
    images = _images(8, 2)
    ref = _reference(tiny_clip, images)
    s, ctx = _scorer(tiny_clip)
    sims = _sims(s, images)
    # the embeddings, normalised and scaled, against the direct computation (a ratio of two similarities is
    # ill-conditioned where the normalising one is near zero, so the similarities are compared, then the formula)
    np.testing.assert_allclose(sims, ref, rtol=1e-4, atol=1e-4)
    got = s.score(ctx, np.arange(8), images)
    np.testing.assert_allclose(got, (sims[..., 0] / sims[..., 1]).mean(1), rtol=1e-9)


def test_swapping_the_captions_inverts_each_score(tiny_clip):  # noqa: F811
    images = _images(8, 1)
    a, ctx = _scorer(tiny_clip)
    b, _ = _scorer(tiny_clip, goal=NORM, norm=GOAL)
    np.testing.assert_allclose(_sims(b, images), _sims(a, images)[..., ::-1], rtol=1e-5, atol=1e-5)
    sa, sb = a.score(ctx, np.arange(8), images), b.score(ctx, np.arange(8), images)
    np.testing.assert_allclose(sa * sb, 1.0, rtol=1e-3)  # goal/norm against norm/goal, view by view
    assert not np.allclose(sa, sb)


def test_the_ablations_give_what_they_are_defined_to_give(tiny_clip):  # noqa: F811
    images = _images(6, 3)
    ref = _reference(tiny_clip, images)  # plain similarities: well-conditioned, compared directly
    no_norm, ctx = _scorer(tiny_clip, use_norm=False)
    np.testing.assert_allclose(no_norm.score(ctx, np.arange(6), images), ref[..., 0].mean(1), rtol=1e-4, atol=1e-6)
    prior, ctx = _scorer(tiny_clip, vis_prior=True)  # the visual prior: the normalising caption alone
    np.testing.assert_allclose(prior.score(ctx, np.arange(6), images), ref[..., 1].mean(1), rtol=1e-4, atol=1e-6)


def test_scores_do_not_depend_on_batch_size_or_candidate_order(tiny_clip):  # noqa: F811
    images = _images(10, 2, seed=3)
    base, _ = _scorer(tiny_clip, batch=64)
    want = _sims(base, images)
    for batch in (1, 3, 7):  # the similarities each score is made of (the ratio would amplify rounding)
        s, _ = _scorer(tiny_clip, batch=batch)
        np.testing.assert_allclose(_sims(s, images), want, rtol=1e-4, atol=1e-4)
    perm = np.random.default_rng(0).permutation(10)
    np.testing.assert_allclose(_sims(base, images[perm]), want[perm], rtol=1e-4, atol=1e-4)


def test_models_command_lists_every_backend_and_checks_present_ones(tiny_clip, capsys):  # noqa: F811
    from dream2real.cli import main

    assert main(["models"]) == 0
    out = capsys.readouterr().out
    for name in ("CLIP scorer", "CLIP object labels", "SAM segmentation", "sentence embedder", "language model"):
        assert name in out
    assert "huggingface-cli download facebook/sam-vit-base" in out  # missing here: how to fetch it
    assert main(["models", "--clip-model", str(tiny_clip), "--check"]) == 0
    out = capsys.readouterr().out
    assert "present:  yes" in out and "check:    ok (image and text embeddings" in out


# ----------------------------------------------------------------------------- SigLIP, through the same interface
@pytest.fixture(scope="module")
def tiny_siglip(tiny_clip, tmp_path_factory):  # noqa: F811
    """A random SigLIP of the real architecture (tiny sizes), with the tiny CLIP's character tokenizer."""
    import shutil

    from transformers import AutoTokenizer, SiglipConfig, SiglipModel

    tok = AutoTokenizer.from_pretrained(str(tiny_clip))
    cfg = SiglipConfig(
        text_config=dict(vocab_size=len(tok), hidden_size=32, intermediate_size=37, num_hidden_layers=2,
                         num_attention_heads=2, max_position_embeddings=24, pad_token_id=tok.pad_token_id,
                         bos_token_id=tok.bos_token_id, eos_token_id=tok.eos_token_id),
        vision_config=dict(image_size=32, patch_size=8, hidden_size=32, intermediate_size=37, num_hidden_layers=2,
                           num_attention_heads=2))
    torch.manual_seed(0)
    model = SiglipModel(cfg)
    with torch.no_grad():
        model.logit_scale.fill_(2.0)
        model.logit_bias.fill_(-3.0)  # as trained SigLIPs: most pairs unlikely, so the bias is negative
    out = tmp_path_factory.mktemp("tiny-siglip") / "model"
    model.save_pretrained(out)
    tok.save_pretrained(out)
    shutil.rmtree(out / "unused", ignore_errors=True)
    return out


def _siglip_reference(model_dir, images, goal=GOAL, norm=NORM) -> np.ndarray:
    """(N, V, 2) SigLIP logits: scale x cosine + bias, texts padded to the model's full length, pixels (x-0.5)/0.5."""
    from transformers import AutoTokenizer, SiglipModel

    model = SiglipModel.from_pretrained(str(model_dir)).eval()
    tok = AutoTokenizer.from_pretrained(str(model_dir))
    n, v = images.shape[:2]
    x = (images.reshape(n * v, 3, 32, 32).float() / 255.0 - 0.5) / 0.5
    with torch.no_grad():
        img = model.get_image_features(pixel_values=x)
        img = img if isinstance(img, torch.Tensor) else img.pooler_output
        enc = tok([goal, norm], padding="max_length", max_length=24, return_tensors="pt")
        txt = model.get_text_features(**enc)
        txt = txt if isinstance(txt, torch.Tensor) else txt.pooler_output
        img = img / img.norm(dim=-1, keepdim=True)
        txt = txt / txt.norm(dim=-1, keepdim=True)
        logits = model.logit_scale.exp() * img @ txt.T + model.logit_bias
    return logits.numpy().reshape(n, v, 2).astype(np.float64)


def test_siglip_scores_are_the_logit_difference_and_pass_the_same_checks(tiny_siglip):
    images = _images(8, 2, seed=5)
    ref = _siglip_reference(tiny_siglip, images)
    s, ctx = _scorer(tiny_siglip)
    assert s.family == "siglip" and s.bias == pytest.approx(-3.0)
    got = s.score(ctx, np.arange(8), images)
    np.testing.assert_allclose(got, (ref[..., 0] - ref[..., 1]).mean(1), rtol=1e-4, atol=1e-5)
    swapped, _ = _scorer(tiny_siglip, goal=NORM, norm=GOAL)  # swapping the captions negates every score
    np.testing.assert_allclose(swapped.score(ctx, np.arange(8), images), -got, rtol=1e-4, atol=1e-5)
    no_norm, c = _scorer(tiny_siglip, use_norm=False)
    np.testing.assert_allclose(no_norm.score(c, np.arange(8), images), ref[..., 0].mean(1), rtol=1e-4, atol=1e-5)
    prior, c = _scorer(tiny_siglip, vis_prior=True)
    np.testing.assert_allclose(prior.score(c, np.arange(8), images), ref[..., 1].mean(1), rtol=1e-4, atol=1e-5)
    small, c = _scorer(tiny_siglip, batch=3)
    np.testing.assert_allclose(small.score(c, np.arange(8), images), got, rtol=1e-4, atol=1e-5)


def test_int8_keeps_the_ranking_of_the_scores(tiny_clip):  # noqa: F811
    """Reduced precision is offered only where the scores' order holds: int8 linear layers rank the same renders
    as fp32 does (Spearman correlation), and the precision is refused where it has no kernels."""
    from scipy.stats import spearmanr

    from dream2real.errors import UserError

    images = _images(48, 1, seed=3)
    full, _ = _scorer(tiny_clip)
    int8, _ = _scorer(tiny_clip, precision="int8")
    a, b = _sims(full, images)[..., 0].ravel(), _sims(int8, images)[..., 0].ravel()
    assert not np.allclose(a, b, atol=1e-7)  # it did quantise
    assert spearmanr(a, b).statistic > 0.95
    with pytest.raises(UserError, match="GPU"):
        _scorer(tiny_clip, precision="fp16")
