"""The rules parser: forms, captions, patterns, and refusing to guess."""

from __future__ import annotations

import time

import pytest

from dream2real.errors import UserError
from dream2real.language import (
    PARSERS,
    AmbiguityError,
    GroundingError,
    InstructionError,
    objects_from_data,
    parse_instruction,
)
from dream2real.language.text import fix_typos, plural, singular, tokenize

SHOPPING = objects_from_data([
    {"id": 1, "name": "apple", "description": "an apple"},
    {"id": 2, "name": "orange", "description": "an orange"},
    {"id": 3, "name": "banana", "description": "a banana"},
    {"id": 4, "name": "cookies", "description": "a box of cookies"},
    {"id": 5, "name": "bowl", "description": "a blue and white bowl"},
    {"id": 6, "name": "metal box", "description": "a square metal box"},
    {"id": 7, "name": "basket", "description": "a wicker basket"},
    {"id": 8, "name": "mug", "description": "a white mug"},
])
SHELF = objects_from_data([
    {"id": 11, "name": "bottle 1", "description": "a green bottle"},
    {"id": 12, "name": "bottle 2", "description": "a green bottle"},
    {"id": 13, "name": "bottle 3", "description": "a green bottle"},
    {"id": 14, "name": "lying bottle", "description": "a green bottle lying on its side"},
    {"id": 15, "name": "book", "description": "a red book"},
    {"id": 16, "name": "plant", "description": "a potted plant"},
])
POOL = objects_from_data(
    [{"id": 1, "name": "black ball", "description": "a black ball"}]
    + [{"id": i + 2, "name": n, "description": f"a {n.split()[0]} ball"}
       for i, n in enumerate(["red ball", "yellow ball", "blue ball", "red ball 2", "green ball"])]
)


def parse(text, objs=SHOPPING, **kw):
    return parse_instruction(text, objs, **kw)


def test_paper_captions_and_structure():
    spec = parse("put the apple inside the blue and white bowl")
    assert spec.goal_caption == "an apple inside a blue and white bowl"
    assert spec.normalising_caption == "an apple and a blue and white bowl"
    assert spec.movable == 1 and spec.relevant == [5] and spec.relation.type == "inside"
    assert spec.relation.references == [5]
    assert spec.distractors == [2, 3, 4, 6, 7, 8]
    assert spec.names[5] == "bowl" and spec.parser == "rules"


@pytest.mark.parametrize("text, rel, refs", [
    ("put the apple beside the bowl", "beside", [5]),
    ("place the apple next to the bowl", "beside", [5]),
    ("set the apple near the basket", "near", [7]),
    ("move the apple in front of the mug", "in_front_of", [8]),
    ("put the apple behind the mug", "behind", [8]),
    ("put the apple to the left of the mug", "left_of", [8]),
    ("put the apple to the right of the mug", "right_of", [8]),
    ("put the apple under the basket", "under", [7]),
    ("put the apple on top of the metal box", "on", [6]),
    ("put the apple onto the cookies", "on", [4]),
    ("put the apple between the bowl and the basket", "between", [5, 7]),
])
def test_relations(text, rel, refs):
    spec = parse(text)
    assert (spec.movable, spec.relation.type, spec.relation.references, spec.relevant) == (1, rel, refs, refs)


def test_between_caption_and_reference_order():
    spec = parse("put the orange between the mug and the basket")
    assert spec.goal_caption == "an orange between a white mug and a wicker basket"
    assert spec.normalising_caption == "an orange, a white mug and a wicker basket"
    assert spec.relation.references == [8, 7]


@pytest.mark.parametrize("text", [
    "Could you please put the apple in the bowl?",
    "pls put teh aple insdie the bowl!!",
    "into the bowl, put the apple",
    "the apple goes in the bowl",
    "I want the apple in the blue-and-white bowl.",
    "take the apple and put it in the bowl",
    "PUT THE APPLE IN THE BOWL",
    "put the apple in the bowl, not the basket",
])
def test_free_variation(text):
    spec = parse(text)
    assert (spec.movable, spec.relevant, spec.relation.type) == (1, [5], "inside")


def test_typos_are_reported_not_hidden():
    spec = parse("put the bananna insdie the baskt")
    assert (spec.movable, spec.relevant) == (3, [7])
    assert any('"insdie" as "inside"' in w for w in spec.warnings)
    assert any('"bananna"' in w for w in spec.warnings)
    assert spec.confidence < 1.0


def test_weak_match_is_reported_with_lower_confidence():
    spec = parse("put the apple in the ceramic pot bowl")
    assert spec.relevant == [5]
    assert any(w.startswith("weak match") for w in spec.warnings)
    assert spec.confidence < 0.8


def test_close_alternative_is_mentioned():
    spec = parse("put the apple in the box")
    assert spec.relevant == [6]
    assert any("cookies also fits" in w for w in spec.warnings)


@pytest.mark.parametrize("text, err, needle", [
    ("put the pear in the bowl", GroundingError, 'no object in the scene matches "pear"'),
    ("put the apple in the fridge", GroundingError, '"fridge"'),
    ("put the fruit in the bowl", AmbiguityError, "apple, orange, banana"),
    ("put the apple and the orange in the bowl", InstructionError, "one object"),
    ("put the apple in the bowl and the orange in the basket", InstructionError, "one object"),
    ("put the apple", InstructionError, "no goal"),
    ("do not put the apple in the bowl", InstructionError, "not to do"),
    ("put the apple in the apple", InstructionError, "both"),
    ("put the apple next to", InstructionError, "no reference"),
    ("please", InstructionError, "names nothing"),
])
def test_failures_list_the_scene(text, err, needle):
    with pytest.raises(err) as e:
        parse(text)
    msg = str(e.value)
    assert needle in msg and "\n" not in msg
    assert msg.endswith("objects: apple, orange, banana, cookies, bowl, metal box, basket, mug")


def test_not_found_is_not_reported_as_ambiguous():
    with pytest.raises(GroundingError) as e:
        parse("put the pear in the bowl")
    assert not isinstance(e.value, AmbiguityError)


def test_errors_are_user_errors():
    assert issubclass(GroundingError, UserError) and issubclass(AmbiguityError, GroundingError)
    with pytest.raises(UserError, match="empty"):
        parse("   ")
    with pytest.raises(UserError, match="no objects"):
        parse_instruction("put the apple in the bowl", [])


def test_shelf_fallen_bottle():
    spec = parse("put the bottle lying on its side in front of the book", SHELF)
    assert (spec.movable, spec.relevant, spec.relation.type) == (14, [15], "in_front_of")
    # the movable's current state is not part of the goal
    assert spec.goal_caption == "a green bottle in front of a red book"
    spec = parse("put the bottle near the plant", SHELF)  # four bottles fit: the fallen one, said so
    assert spec.movable == 14 and any("out of place" in w for w in spec.warnings)


def test_row_from_out_of_place_cue():
    for text in ("make the bottles into a row", "line up the bottles", "put the lying bottle in a row with the others"):
        spec = parse(text, SHELF)
        assert spec.movable == 14 and spec.relevant == [11, 12, 13], text
        assert spec.relation.type == "row" and spec.relation.references == [11, 12, 13]
        assert spec.distractors == [15, 16]
    assert spec.goal_caption == "four green bottles in a neat row"
    assert spec.normalising_caption == "four green bottles"


def test_row_without_a_cue_refuses_to_guess():
    objs = objects_from_data([{"id": i, "name": f"can {i}", "description": "a soda can"} for i in (1, 2, 3)])
    with pytest.raises(AmbiguityError, match="out of place"):
        parse("line up the cans", objs)
    spec = parse("put can 2 in a row with the other cans", objs)
    assert (spec.movable, spec.relevant) == (2, [1, 3])


@pytest.mark.parametrize("text, kind", [
    ("complete the triangle with the black ball", "triangle"),
    ("use the black ball to finish the triangle", "triangle"),
    ("put the black ball so the balls form an X", "x_shape"),
    ("complete the X-shape using the blak ball", "x_shape"),
])
def test_patterns_take_the_like_objects(text, kind):
    spec = parse(text, POOL)
    assert spec.movable == 1 and spec.relevant == [2, 3, 4, 5, 6] and spec.relation.type == kind
    assert spec.relation.references == [2, 3, 4, 5, 6]
    assert spec.normalising_caption == "six balls"


def test_shared_colours_need_a_number():
    with pytest.raises(AmbiguityError, match="red ball, red ball 2"):
        parse("put the red ball next to the black ball", POOL)
    assert parse("put red ball 2 next to the black ball", POOL).movable == 5


def test_generic_grounding_not_scene_names():
    # nothing is special about the benchmark's names: any object set grounds by its words
    objs = objects_from_data([
        {"id": 7, "name": "obj_a", "description": "a tall glass vase"},
        {"id": 9, "name": "obj_b", "description": "a small brass key"},
        {"id": 3, "name": "obj_c", "description": "a leather wallet"},
    ])
    spec = parse("put the key inside the vase", objs)
    assert (spec.movable, spec.relevant) == (9, [7])
    assert spec.goal_caption == "a small brass key inside a tall glass vase"
    spec = parse("put the wallet next to the brass thing", objs)
    assert (spec.movable, spec.relevant) == (3, [9])


def test_long_descriptions_fall_back_to_names_in_captions():
    objs = objects_from_data([
        {"id": 1, "name": "apple", "description": "The main object is a red apple, often shown close-up on a "
                                                   "white background."},
        {"id": 2, "name": "bowl", "description": "a blue and white bowl"},
    ])
    spec = parse("put the red apple in the bowl", objs)
    assert spec.movable == 1 and spec.goal_caption == "an apple inside a blue and white bowl"


def test_to_relation_is_inferred_and_flagged():
    spec = parse("move the apple to the basket")
    assert spec.relation.type == "inside" and any('"to the basket"' in w for w in spec.warnings)


def test_registry_and_options():
    assert PARSERS.names() == ["llm", "rules"]
    with pytest.raises(UserError, match="unknown instruction parser"):
        parse("put the apple in the bowl", parser="magic")
    with pytest.raises(UserError, match="unknown rules-parser option"):
        parse("put the apple in the bowl", colour_blind=True)
    strict = parse("put the apple in the ceramic pot bowl", weak_score=0.5)
    assert not any(w.startswith("weak match") for w in strict.warnings)


def test_text_helpers():
    assert tokenize("Put the apple in-front of the bowl, please!") == \
        ["put", "the", "apple", "in", "front", "of", "the", "bowl", ",", "please"]
    assert [singular(w) for w in ("cookies", "boxes", "shelves", "balls", "glass", "bus")] == \
        ["cookie", "box", "shelf", "ball", "glass", "bus"]
    assert [plural(w) for w in ("bottle", "box", "shelf", "berry")] == ["bottles", "boxes", "shelves", "berries"]
    # object-like words close to no function word are left for grounding
    assert fix_typos(["put", "the", "pear", "insdie", "bwol"], {"bowl", "apple"}) == \
        (["put", "the", "pear", "inside", "bwol"], [("insdie", "inside")])


def test_fast():
    t0 = time.perf_counter()
    for _ in range(50):
        parse("could you please put the aple insdie the blue and white bowl")
    assert (time.perf_counter() - t0) / 50 < 0.05


def test_pattern_references_leave_out_loose_look_alikes():
    # the simulator's pool-X layout: eight balls in an X, seven loose striped balls around it
    x = [(-0.014, -0.084), (0.028, -0.042), (0.07, 0.0), (0.112, 0.042), (-0.014, 0.084), (0.028, 0.042),
         (0.112, -0.042), (0.154, -0.084)]
    loose = [(-0.12, 0.17), (-0.1, -0.18), (0.2, 0.19), (0.21, -0.19), (-0.05, 0.2), (-0.06, -0.2), (-0.15, -0.08)]
    data = [{"id": 1, "name": "black ball", "description": "a black ball", "centroid": [-0.13, 0.05, 0.03]}]
    data += [{"id": 10 + i, "name": f"{c} ball", "description": f"a {c} ball", "centroid": [px, py, 0.03]}
             for i, (c, (px, py)) in enumerate(zip(["yellow", "blue", "red", "purple", "orange", "maroon", "white",
                                                    "pink"], x, strict=True))]
    data += [{"id": 30 + i, "name": f"{c} striped ball", "description": f"a {c} and white striped ball",
              "centroid": [px, py, 0.03]}
             for i, (c, (px, py)) in enumerate(zip(["yellow", "blue", "red", "purple", "orange", "maroon", "white"],
                                                   loose, strict=True))]
    objs = objects_from_data(data)
    spec = parse("complete the X with the black ball", objs)
    assert spec.relevant == [*range(10, 18), *range(30, 37)]  # every other ball is shown to the VLM
    assert spec.relation.references == list(range(10, 18))  # only the X's balls define the pattern
    assert spec.goal_caption == "nine balls arranged in an X shape"
    assert any("lie apart from the X" in w for w in spec.warnings)
    # without centroids there is nothing to go on: every like object is a reference
    bare = objects_from_data([{k: v for k, v in d.items() if k != "centroid"} for d in data])
    assert parse("complete the X with the black ball", bare).relation.references == spec.relevant


def test_pattern_split_by_its_gap_stays_whole():
    from dream2real.language.objects import ObjectInfo
    from dream2real.language.patterns import pattern_members

    row = [ObjectInfo(i, f"can {i}", "a can", (0.07 * x, 0.0, 0.05)) for i, x in enumerate([0, 1, 3, 4, 9])]
    assert pattern_members(row) == [0, 1, 2, 3]  # the two halves join; the far one does not


def test_the_exactly_named_object_wins_a_tie_and_the_rival_is_reported():
    objs = objects_from_data([
        {"id": 1, "name": "red ball", "description": "a red ball"},
        {"id": 2, "name": "red striped ball", "description": "a red and white striped ball"},
        {"id": 3, "name": "black ball", "description": "a black ball"},
    ])
    spec = parse("put the red ball next to the black ball", objs)
    assert spec.movable == 1 and any("red striped ball also fits" in w for w in spec.warnings)
    assert parse("put the striped ball next to the black ball", objs).movable == 2
