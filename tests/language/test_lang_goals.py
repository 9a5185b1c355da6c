"""Goals beyond one relation: orientations, supports, metric offsets, far / centre, referring expressions,
compound goals, and refusals (language.clauses, language.referring, language.goal)."""

from __future__ import annotations

import pytest

from dream2real.frame import ViewFrame
from dream2real.language import AmbiguityError, GroundingError, InstructionError, objects_from_data, parse_instruction
from dream2real.language.taskspec import TABLE, TaskSpec

# robot at -x looking along +x: left is +y, front is -x
VIEW = ViewFrame()
LEVELS = [{"z": 0.02, "covered": True, "bounds": [0.3, -0.3, 0.5, 0.3]},
          {"z": 0.22, "covered": True, "bounds": [0.3, -0.3, 0.5, 0.3]},
          {"z": 0.42, "covered": False, "bounds": [0.3, -0.3, 0.5, 0.3]}]
SCENE = objects_from_data([
    {"id": 1, "name": "white mug", "description": "a white mug", "centroid": [0.0, 0.0, 0.045],
     "size": [0.1, 0.08, 0.09]},
    {"id": 2, "name": "can", "description": "a red can", "centroid": [0.1, 0.25, 0.06], "size": [0.066, 0.066, 0.12]},
    {"id": 3, "name": "can 2", "description": "a red can", "centroid": [0.1, -0.2, 0.06],
     "size": [0.066, 0.066, 0.12]},
    {"id": 4, "name": "can 3", "description": "a red can", "centroid": [-0.1, 0.02, 0.06],
     "size": [0.066, 0.066, 0.12]},
    {"id": 5, "name": "box", "description": "a cardboard box", "centroid": [-0.2, -0.2, 0.05],
     "size": [0.1, 0.1, 0.1]},
    {"id": 6, "name": "shelf", "description": "a wooden shelf", "centroid": [0.4, 0.0, 0.42],
     "size": [0.2, 0.6, 0.01], "levels": LEVELS},
    {"id": 7, "name": "orange", "description": "an orange", "centroid": [-0.2, 0.2, 0.04], "size": [0.08] * 3},
    {"id": 8, "name": "orange 2", "description": "an orange", "centroid": [-0.25, -0.05, 0.03], "size": [0.06] * 3},
    {"id": 9, "name": "apple", "description": "a red apple", "centroid": [0.42, 0.1, 0.26], "size": [0.07] * 3},
])


def parse(text: str) -> TaskSpec:
    return parse_instruction(text, SCENE, view=VIEW)


def goal(spec: TaskSpec) -> list[tuple]:
    return [(c.type, c.references, c.params) for c in spec.constraints]


@pytest.mark.parametrize("text, kind", [
    ("turn the mug upside down", "upside_down"), ("flip the mug", "upside_down"),
    ("lay the mug on its side", "on_side"), ("tip the mug over onto its side", "on_side"),
    ("stand the mug upright", "upright"), ("set the mug the right way up", "upright"),
    ("put the box down flat", "flat"), ("lay the box flat", "flat"),
])
def test_orientation_goals(text, kind):
    spec = parse(text)
    assert spec.constraints[0].type == kind and spec.orientation is not None and spec.orientation.type == kind
    assert spec.movable in (1, 5)


@pytest.mark.parametrize("text, part, direction", [
    ("turn the mug so that its handle points to the left", "handle", "left"),
    ("rotate the mug so its handle faces towards the front", "handle", "front"),
    ("rotate the mug so its opening faces to the right", "opening", "right"),
])
def test_facing(text, part, direction):
    assert goal(parse(text)) == [("facing", [], {"part": part, "direction": direction})]


def test_supports_are_referents():
    assert goal(parse("put the mug on the top shelf")) == [("on_support", [6], {"support": 6, "level": 1})]
    assert goal(parse("place the mug on the bottom shelf")) == [("on_support", [6], {"support": 6, "level": 0})]
    assert goal(parse("put the mug on top of the shelf")) == [("on_support", [6], {"support": 6, "level": 2})]
    assert goal(parse("move the mug onto the lowest level of the shelf"))[0][2] == {"support": 6, "level": 0}
    assert goal(parse("put the apple on the table")) == [("on_support", [], {"support": TABLE})]
    with pytest.raises(InstructionError, match="none is in the middle"):
        parse("put the mug on the middle shelf")  # two shelves (the third level is the unit's top)


def test_metric_offsets_and_displacement():
    assert goal(parse("put the mug 10 cm to the left of the box")) == [
        ("offset", [5], {"direction": "left", "distance": 0.1})]
    assert goal(parse("place the mug 5cm behind the box")) == [
        ("offset", [5], {"direction": "behind", "distance": 0.05})]
    assert goal(parse("move the mug 8 cm towards the front")) == [("displaced", [], {"direction": "front",
                                                                                   "distance": 0.08})]
    assert goal(parse("slide the mug ten centimetres to the right"))[0][2] == {"direction": "right", "distance": 0.1}
    with pytest.raises(InstructionError, match="not a distance"):
        parse("move the mug 500 cm to the left")


def test_far_and_centre():
    assert goal(parse("put the mug far from the box")) == [("away_from", [5], {})]
    spec = parse("put the mug in the middle of the other objects")
    assert spec.constraints[0].type == "centre_of" and 1 not in spec.constraints[0].references
    assert 6 not in spec.constraints[0].references and 9 not in spec.constraints[0].references  # not on the table
    assert goal(parse("put the mug at the centre of the box, the apple and the leftmost can"))[0][:2] == (
        "centre_of", [5, 9, 2])


@pytest.mark.parametrize("text, movable", [
    ("put the leftmost can next to the box", 2), ("put the can furthest to the right next to the box", 3),
    ("put the can on the far left next to the box", 2), ("put the second can from the left next to the box", 4),
    ("put the can in the middle next to the box", 4), ("put the middle can next to the box", 4),
    ("put the can closest to the mug next to the box", 4), ("put the can nearest the box in front of the mug", 4),
    ("put the bigger orange next to the box", 7), ("put the small orange next to the box", 8),
    ("put the frontmost can next to the box", 4),
    # a distance after the noun is no part of its name
    ("put the bigger orange 8 cm to the right of the box", 7), ("put the small orange 5 cm behind the box", 8),
    ("put the can 2 10 cm to the left of the box", 3),
])
def test_referring_expressions(text, movable):
    assert parse(text).movable == movable


def test_referring_reference_and_place():
    spec = parse("put the mug in front of the rightmost can")
    assert spec.constraints[0].references == [3]
    # "the apple on the shelf" names where the apple is; the goal is the table
    assert parse("put the apple that is on the shelf on the table").movable == 9
    with pytest.raises(AmbiguityError):
        parse("put the can next to the box")  # three cans, nothing to choose with


def test_compound_goals_keep_every_part():
    spec = parse("put the mug on the top shelf next to the apple")
    assert {c.type for c in spec.constraints} == {"beside", "on_support"}
    spec = parse("put the mug upside down to the left of the box")
    assert [c.type for c in spec.constraints] == ["left_of", "upside_down"]
    spec = parse("stand the mug upright on the table")
    assert {c.type for c in spec.constraints} == {"upright", "on_support"} and spec.upright
    spec = parse("lay the mug on its side behind the box")
    assert [c.type for c in spec.constraints] == ["behind", "on_side"]
    back = TaskSpec.from_dict(spec.to_dict())
    assert [(c.type, c.references, c.params) for c in back.constraints] == goal(spec)


def test_a_state_that_says_which_object_is_not_a_goal():
    spec = parse_instruction("put the bottle lying on its side in front of the box", objects_from_data([
        {"id": 1, "name": "bottle", "description": "a green bottle lying on its side"},
        {"id": 2, "name": "box", "description": "a box"}]))
    assert [c.type for c in spec.constraints] == ["in_front_of"]


def test_a_word_inside_another_word_is_no_match():
    with pytest.raises(GroundingError, match='"pineapple"'):
        parse("put the pineapple in the box")


def test_a_part_not_understood_is_named():
    with pytest.raises(InstructionError, match='did not understand "spin twice"'):
        parse("turn the mug upside down and spin it twice")
    assert parse("could you turn the mug upside down, please").constraints[0].type == "upside_down"


def test_a_piece_of_the_shelf_stands_for_the_whole_unit():
    """The object named "shelf" is a piece that sees two of the unit's levels; its furniture levels have all:
    "the middle shelf" and "the highest shelf" index those (``unit``), as the imagination reads them."""
    unit = [{"z": z, "covered": z < 0.6, "bounds": [0.3, -0.3, 0.5, 0.3]} for z in (0.02, 0.22, 0.42, 0.62)]
    scene = objects_from_data([
        {"id": 1, "name": "white mug", "description": "a white mug", "centroid": [0.0, 0.0, 0.045],
         "size": [0.1, 0.08, 0.09]},
        {"id": 6, "name": "shelf", "description": "a wooden shelf", "centroid": [0.4, 0.0, 0.22],
         "size": [0.03, 0.1, 0.01], "levels": unit[:1] + [{**unit[1], "covered": False}], "furniture_levels": unit},
    ])
    assert scene[1].furniture_levels and len(scene[1].levels) == 2

    def go(text):
        return goal(parse_instruction(text, scene, view=VIEW))

    assert go("put the mug on the middle shelf") == [("on_support", [6], {"support": 6, "level": 1, "unit": True})]
    assert go("put the mug on the highest shelf") == [("on_support", [6], {"support": 6, "level": 2, "unit": True})]
    assert go("put the mug on top of the shelf") == [("on_support", [6], {"support": 6, "level": 3, "unit": True})]


def _described(i, name, shape, centroid, size, base, levels=(), unit=()):
    return {"id": i, "name": name, "description": f"a {name}", "centroid": centroid, "size": size, "base": base,
            "shape": shape, "colours": [name.split()[0]], "extent": max(size),
            "label_source": "basic", "levels": list(levels), **({"furniture_levels": list(unit)} if unit else {})}


def test_pieces_of_one_unfurnished_shelf_are_one_unit():
    """Weight-free names: two pieces of a shelf perception kept as objects each see the same boards, and a box
    on the third board sees them and its own top. "The middle shelf" is the unit's middle level whichever
    piece stands for it; "the bottom level of the cabinet" names it too, though nothing is named cabinet."""
    boards = [{"z": z, "covered": z < 0.6, "bounds": [0.3, -0.3, 0.5, 0.3]} for z in (0.02, 0.22, 0.42, 0.62)]
    scene = objects_from_data([
        _described(1, "white cup", "cup", [0.0, 0.0, 0.045], [0.08, 0.08, 0.09], 0.0),
        _described(4, "brown object 1", "object", [0.45, 0.25, 0.3], [0.02, 0.03, 0.6], 0.0, boards[:3], boards),
        _described(5, "brown object 2", "object", [0.45, -0.25, 0.3], [0.02, 0.03, 0.6], 0.0, boards[:3], boards),
        _described(7, "red box", "box", [0.4, 0.0, 0.46], [0.1, 0.1, 0.05], 0.42,
                   boards[:3] + [{"z": 0.47, "covered": False, "bounds": [0.35, -0.05, 0.45, 0.05]}]),
    ])

    def go(text):
        return goal(parse_instruction(text, scene, view=VIEW))

    assert go("put the cup on the middle shelf") == [("on_support", [4], {"support": 4, "level": 1, "unit": True})]
    assert go("put the cup on the bottom level of the cabinet") == [
        ("on_support", [4], {"support": 4, "level": 0, "unit": True})]
    # pieces that see different boards are not known to be one unit: say whose
    apart = objects_from_data([
        _described(1, "white cup", "cup", [0.0, 0.0, 0.045], [0.08, 0.08, 0.09], 0.0),
        _described(4, "brown object 1", "object", [0.45, 0.25, 0.3], [0.02, 0.03, 0.6], 0.0, boards[:3], boards),
        _described(5, "brown object 2", "object", [-0.45, 0.25, 0.3], [0.02, 0.03, 0.6], 0.0,
                   [{**b, "bounds": [-0.5, -0.3, -0.3, 0.3]} for b in boards[:3]]),
    ])
    with pytest.raises(GroundingError, match="several objects have levels"):
        parse_instruction("put the cup on the middle shelf", apart, view=VIEW)
    # a furniture word names the furniture only when perception could not have named it: a named scene keeps
    # its refusal
    named = objects_from_data([
        {"id": 1, "name": "cup", "description": "a cup", "centroid": [0.0, 0.0, 0.045], "size": [0.08, 0.08, 0.09]},
        {"id": 4, "name": "bookcase", "description": "a bookcase", "centroid": [0.45, 0.25, 0.3],
         "size": [0.2, 0.6, 0.6], "base": 0.0, "levels": boards[:3]}])
    with pytest.raises(GroundingError, match='matches "cabinet"'):
        parse_instruction("put the cup on the bottom level of the cabinet", named, view=VIEW)


def test_the_one_on_the_shelf_among_objects_named_by_their_looks():
    """Nothing is named "shelf" when perception names objects by their looks: "the cup that is on the shelf"
    is the cup standing on a raised board of the scene's furniture, not the one on the table."""
    boards = [{"z": z, "covered": z < 0.4, "bounds": [0.3, -0.3, 0.5, 0.3]} for z in (0.02, 0.22, 0.42)]
    scene = objects_from_data([
        _described(1, "blue cup 1", "cup", [0.4, 0.0, 0.265], [0.08, 0.08, 0.09], 0.22, boards[:2]),
        _described(2, "blue cup 2", "cup", [0.0, 0.1, 0.045], [0.08, 0.08, 0.09], 0.0),
        _described(4, "brown object", "object", [0.45, 0.25, 0.3], [0.02, 0.03, 0.6], 0.0, boards, boards),
    ])
    spec = parse_instruction("put the cup that is on the shelf to the left of the brown object", scene, view=VIEW)
    assert spec.movable == 1
    with pytest.raises(AmbiguityError):  # "on the shelf" is then the goal, and "the cup" fits both
        parse_instruction("put the cup on the shelf", scene, view=VIEW)
