"""The offline relation scorer's registry: every relation a TaskSpec can carry has a scoring function."""

from __future__ import annotations

import numpy as np
import pytest

from dream2real.errors import UserError
from dream2real.imagination.relations import PATTERN_RELATIONS, RELATIONS, RelationGeometry
from dream2real.language.taskspec import ORIENTATION_TYPES, PATTERN_TYPES, PLACE_TYPES, RELATION_TYPES
from dream2real.language.text import PATTERN_WORDS, RELATION_PHRASES


def _parser_relations() -> set[str]:
    """Relation types the rules parser can put in a TaskSpec ("to" is resolved to inside / on / near)."""
    phrases = {rel for _, rel, _ in RELATION_PHRASES}
    assert "to" in phrases
    return (phrases - {"to"}) | {"inside", "on", "near"} | set(PATTERN_WORDS.values())


def test_every_parser_relation_is_registered():
    emitted = _parser_relations()
    assert emitted <= set(RELATION_TYPES)
    missing = sorted(emitted - set(RELATIONS.names()))
    assert not missing, f"no relation function registered for {missing}"


def test_every_taskspec_relation_is_registered():
    # places and patterns are scored here; orientations by the candidate rotations (imagination.orientation);
    # "stay" is the scorer's own place for a goal that only turns the object
    assert set(RELATIONS.names()) == set(PLACE_TYPES + PATTERN_TYPES) | {"stay"}
    assert not set(ORIENTATION_TYPES) & set(RELATIONS.names())
    assert PATTERN_RELATIONS == set(PATTERN_TYPES)


def test_unknown_relation_is_a_user_error_listing_the_known_ones(scene):
    with pytest.raises(UserError) as exc:
        RELATIONS.get("on_top_of_the_world")
    msg = str(exc.value)
    assert "on_top_of_the_world" in msg and "\n" not in msg
    assert all(name in msg for name in PLACE_TYPES + PATTERN_TYPES)
    geom = RelationGeometry(scene, "inside", [4])
    geom.type = "hovering_over"
    with pytest.raises(UserError, match="choose one of: away_from, behind, beside"):
        geom.score(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)))


def test_registered_functions_score_in_unit_interval(scene):
    rng = np.random.default_rng(0)
    c = np.column_stack([rng.uniform(-0.25, 0.25, (200, 2)), rng.uniform(0.0, 0.1, 200)])
    for name in RELATIONS.names():
        refs = [2, 3, 4] if name in PATTERN_RELATIONS or name in ("between", "centre_of") else [2]
        params = {"direction": "left", "distance": 0.05, "support": -1}
        s = RelationGeometry(scene, name, refs, params, scene.object(1)).score(c, c - 0.03, c + 0.03)
        assert s.shape == (200,) and s.dtype == np.float64 and np.all((s >= 0) & (s <= 1)), name
