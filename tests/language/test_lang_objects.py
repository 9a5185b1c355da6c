"""objects.json reading and the TaskSpec's JSON form."""

from __future__ import annotations

import json

import pytest

from dream2real.errors import UserError
from dream2real.language import ObjectInfo, Relation, TaskSpec, load_objects, objects_from_data, parse_instruction

OBJS = [
    {"id": 1, "name": "apple", "description": "an apple", "centroid": [0.1, 0.2, 0.03], "size": [0.07, 0.07, 0.07]},
    {"id": 2, "name": "bowl", "description": "a blue and white bowl", "centroid": [0.3, 0.0, 0.04]},
    {"id": 3, "name": "mug", "description": "a white mug"},
]


def test_load_list_and_wrapped_forms(tmp_path):
    p = tmp_path / "objects.json"
    p.write_text(json.dumps(OBJS))
    objs = load_objects(p)
    assert [o.name for o in objs] == ["apple", "bowl", "mug"]
    assert objs[0].centroid == (0.1, 0.2, 0.03) and objs[0].size == (0.07, 0.07, 0.07)
    assert objs[2].centroid is None and objs[2].size is None
    p.write_text(json.dumps({"objects": OBJS, "frame": "world"}))
    assert load_objects(p) == objs
    assert isinstance(objs[0], ObjectInfo)
    with pytest.raises(AttributeError):  # frozen
        objs[0].name = "pear"  # type: ignore[misc]


def test_description_defaults_to_name_and_extra_keys_are_ignored():
    objs = objects_from_data([{"id": "4", "name": " duck ", "mask_ids": [1, 2]}])
    assert objs == [ObjectInfo(4, "duck", "duck")]


@pytest.mark.parametrize("data, needle", [
    ([], "no objects"),
    ({"things": []}, "JSON list"),
    ([{"name": "apple"}], "integer \"id\""),
    ([{"id": True, "name": "apple"}], "integer \"id\""),
    ([{"id": 1}], "\"name\""),
    ([{"id": 1, "name": "a"}, {"id": 1, "name": "b"}], "used twice"),
    ([{"id": 1, "name": "ball"}, {"id": 2, "name": "Ball"}], "unique"),
    ([{"id": 1, "name": "a", "centroid": [1, 2]}], "3"),
    ([{"id": 1, "name": "a", "size": ["x", 1, 2]}], "3 numbers"),
    ([{"id": 1, "name": "a", "description": 5}], "description"),
    (["apple"], "not a JSON object"),
])
def test_bad_object_lists_are_one_line_user_errors(data, needle):
    with pytest.raises(UserError) as e:
        objects_from_data(data, "objects.json")
    assert needle in str(e.value) and "\n" not in str(e.value)


def test_missing_and_corrupt_files(tmp_path):
    with pytest.raises(UserError, match="not found"):
        load_objects(tmp_path / "nope.json")
    bad = tmp_path / "objects.json"
    bad.write_text("{not json")
    with pytest.raises(UserError, match="not valid JSON"):
        load_objects(bad)


def test_taskspec_round_trip():
    objs = objects_from_data(OBJS)
    spec = parse_instruction("put the apple in the bowl", objs)
    d = spec.to_dict()
    assert d["movable"] == "apple" and d["movable_id"] == 1
    assert d["relevant"] == ["bowl"] and d["relevant_ids"] == [2]
    assert d["distractors"] == ["mug"]
    assert d["relation"] == {"type": "inside", "references": ["bowl"], "reference_ids": [2]}
    assert d["goal_caption"] == "an apple inside a blue and white bowl"
    assert d["normalising_caption"] == "an apple and a blue and white bowl"
    assert d["parser"] == "rules" and d["confidence"] == 1.0 and d["warnings"] == []
    back = TaskSpec.from_dict(json.loads(json.dumps(d)))
    assert back == spec


def test_from_dict_without_names_and_bad_input():
    spec = TaskSpec.from_dict({"movable_id": 1, "movable": "apple", "relevant_ids": [2], "relevant": ["bowl"],
                               "goal_caption": "g", "normalising_caption": "n", "relation": None})
    assert spec.names == {1: "apple", 2: "bowl"} and spec.relation is None and spec.distractors == []
    with pytest.raises(UserError, match="TaskSpec"):
        TaskSpec.from_dict({"movable": "apple"})
    with pytest.raises(UserError, match="unknown relation"):
        Relation("sideways", [1])
