"""The config tree: dotted paths, YAML round trips, type checks and the options generated from it."""

from __future__ import annotations

import argparse

import pytest

from dream2real.config import Dream2RealConfig
from dream2real.errors import UserError
from dream2real.utils import config as tree


def test_round_trip_through_yaml(tmp_path):
    cfg = tree.apply(Dream2RealConfig(), {"imagination.clip.batch_size": 7, "imagination.render.views": "0,2",
                                          "perception.labels": "basic", "language.llm.use_cache": "no"})
    path = tmp_path / "c.yaml"
    path.write_text(tree.dump_yaml(cfg))
    back = tree.load_yaml(Dream2RealConfig, path)
    assert back == cfg
    assert back.imagination.render.views == (0, 2) and back.language.llm.use_cache is False


@pytest.mark.parametrize("path, value, needle", [
    ("imagination.clip.batch", 3, "unknown config key"),
    ("imagination.clip", 3, "is a section"),
    ("imagination.grid", [1, 2], "three sizes"),
    ("imagination.seed", 1.5, "integer"),
    ("imagination.search.smoothing", "maybe", "true or false"),
    ("perception.voxel_size", 0.5, "voxel size"),
])
def test_bad_values_are_user_errors(path, value, needle):
    with pytest.raises(UserError, match=needle):
        tree.set_path(Dream2RealConfig(), path, value)


def test_flags_come_from_the_tree_once():
    parser = argparse.ArgumentParser()
    tree.add_options(parser, Dream2RealConfig, ("imagination",))
    args = parser.parse_args(["--batch-size", "5", "--no-smooth", "--dense", "--set", "imagination.top_k=3"])
    cfg, chosen = tree.from_args(Dream2RealConfig, args)
    assert cfg.imagination.clip.batch_size == 5
    assert cfg.imagination.search.smoothing is False and cfg.imagination.search.coarse_to_fine is False
    assert cfg.imagination.top_k == 3
    assert chosen == {"imagination.clip.batch_size", "imagination.search.smoothing",
                      "imagination.search.coarse_to_fine", "imagination.top_k"}
    flags = [leaf.flag for leaf in tree.leaves(Dream2RealConfig) if leaf.flag]
    assert len(flags) == len(set(flags))  # one flag, one leaf


def test_a_retired_key_in_an_older_file_is_ignored_with_a_warning(tmp_path):
    # a run folder written before execution.regrasp_budget_s became a count (regrasp_budget) is still read
    path = tmp_path / "old.yaml"
    text = tree.dump_yaml(Dream2RealConfig()).replace("  regrasp_budget: 3000\n", "  regrasp_budget_s: 60.0\n")
    assert "regrasp_budget_s" in text
    path.write_text(text)
    with pytest.warns(UserWarning, match="regrasp_budget_s is no longer used"):
        back = tree.load_yaml(Dream2RealConfig, path)
    assert back.execution.regrasp_budget == 3000
    path.write_text(text.replace("regrasp_budget_s", "regrasp_budget_x"))
    with pytest.raises(UserError, match="unknown key"):
        tree.load_yaml(Dream2RealConfig, path)
