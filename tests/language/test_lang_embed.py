"""The optional sentence-embedding grounding, on a tiny random model built here (no semantics asserted)."""

from __future__ import annotations

import pytest

from dream2real.errors import WeightsNotFoundError
from dream2real.language import objects_from_data, parse_instruction

OBJS = objects_from_data([
    {"id": 1, "name": "apple", "description": "an apple"},
    {"id": 2, "name": "bowl", "description": "a blue and white bowl"},
    {"id": 3, "name": "mug", "description": "a white mug"},
])


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory):
    transformers = pytest.importorskip("transformers")
    d = tmp_path_factory.mktemp("tiny-embedder")
    words = ["[PAD]", "[UNK]", "[CLS]", "[SEP]", "[MASK]"] + "an a the apple bowl blue white mug cup pear".split()
    (d / "vocab.txt").write_text("\n".join(words) + "\n")
    tok = transformers.BertTokenizer(str(d / "vocab.txt"))
    cfg = transformers.BertConfig(vocab_size=len(words), hidden_size=16, num_hidden_layers=1, num_attention_heads=2,
                                  intermediate_size=32, max_position_embeddings=32)
    transformers.BertModel(cfg).save_pretrained(str(d))
    tok.save_pretrained(str(d))
    return d


@pytest.mark.slow  # importing transformers and torch takes seconds
def test_embedder_loads_and_grounding_still_prefers_exact_words(tiny_model, monkeypatch):
    from dream2real.language.embed import TextEmbedder

    e = TextEmbedder(tiny_model)
    v = e.embed(["apple", "cup"])
    assert v.shape == (2, 16)
    assert abs(float((v * v).sum(1)[0]) - 1.0) < 1e-4
    assert 0.0 <= e.word_similarity("cup", "mug") <= e.max_score
    assert e.word_similarity("cup", "mug", floor=1.0) == 0.0
    spec = parse_instruction("put the apple in the bowl", OBJS, embedder=str(tiny_model))
    assert (spec.movable, spec.relevant) == (1, [2])
    monkeypatch.setenv("DREAM2REAL_TEXT_EMBEDDER", str(tiny_model))
    assert parse_instruction("put the apple in the mug", OBJS).relevant == [3]


def test_missing_embedder_names_where_it_looked(tmp_path, monkeypatch):
    with pytest.raises(WeightsNotFoundError, match="DREAM2REAL_TEXT_EMBEDDER") as e:
        parse_instruction("put the apple in the bowl", OBJS, embedder=str(tmp_path / "none"))
    assert str(tmp_path / "none") in str(e.value)
    (tmp_path / "empty").mkdir()
    with pytest.raises(WeightsNotFoundError, match="cannot load"):
        parse_instruction("put the apple in the bowl", OBJS, embedder=str(tmp_path / "empty"))


def test_language_import_is_light():
    import subprocess
    import sys

    code = ("import sys, dream2real.language, dream2real.language.rules, dream2real.language.llm; "
            "print('transformers' in sys.modules or 'torch' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout.strip() == "False"
