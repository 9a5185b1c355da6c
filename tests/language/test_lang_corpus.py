"""The measured figure: rules-parser accuracy on the instruction corpus (>= 95% required)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "language_accuracy.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("language_accuracy", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_corpus_is_large_and_varied(bench):
    scenes, cases = bench.load_corpus()
    assert len(cases) >= 150
    assert {"bench_shopping", "bench_pool", "bench_pool_x", "bench_shelf"} <= set(scenes)
    assert len(scenes) >= 8
    assert sum(1 for c in cases if c.get("error")) >= 15
    assert sum(1 for c in cases if c.get("heldout")) >= 40
    for c in cases:
        if not c.get("error"):
            names = {o.name for o in scenes[c["scene"]]}
            assert c["movable"] in names, c
            assert bench.expected_relevant(c, scenes[c["scene"]]) <= names, c


def test_rules_accuracy_at_least_95_percent(bench):
    r = bench.evaluate("rules")
    assert r["accuracy"] >= 0.95, "\n".join(r["failures"])
    assert r["relation_accuracy"] >= 0.95, "\n".join(r["failures"])
    assert r["error_accuracy"] >= 0.9, "\n".join(r["failures"])
