"""Grounding everyday nouns without weights: the lexicon against what perception measured."""

from __future__ import annotations

import pytest

from dream2real.errors import UserError
from dream2real.language import parse_instruction
from dream2real.language.grounding import GROUND_STOP, Grounder
from dream2real.language.lexicon import NOUNS, OFF_COLOUR, UNKNOWN_SHAPE, fit, lookup
from dream2real.language.objects import ObjectInfo, objects_from_data
from dream2real.language.text import content_words, tokenize


def _obj(i: int, name: str, shape: str, colours: tuple[str, ...], extent: float, x: float = 0.0,
         desc: str = "") -> ObjectInfo:
    return ObjectInfo(i, name, desc or f"a {name} on the table", (x, 0.3, 0.04), (extent, extent, extent),
                      shape=shape, colours=colours, extent=extent, label_source="basic")


# a shopping-like table as weight-free perception names it
SCENE = [
    _obj(1, "red round object", "round", ("red",), 0.075, 0.0),
    _obj(2, "red cylinder", "cylinder", ("red",), 0.11, 0.1),
    _obj(3, "orange round object", "round", ("orange",), 0.07, 0.2),
    _obj(4, "blue and white bowl", "bowl", ("blue", "white"), 0.16, 0.3),
    _obj(5, "brown open box", "open box", ("brown",), 0.22, 0.4),
    _obj(6, "grey open box", "open box", ("grey",), 0.13, 0.5),
    _obj(7, "yellow long curved object", "curved", ("yellow",), 0.17, 0.6),
    _obj(8, "teal cup with a handle", "mug", ("teal",), 0.1, 0.7),
    _obj(9, "blue and red box", "box", ("blue", "red"), 0.12, 0.8),
    _obj(10, "blue box", "box", ("blue",), 0.065, 0.9),
]


def _ground(phrase: str, scene=SCENE) -> list[int]:
    return Grounder(scene).one(phrase, content_words(tokenize(phrase), GROUND_STOP)).ids


@pytest.mark.parametrize(("phrase", "expected"), [
    ("the apple", 1), ("the red apple", 1), ("the soda can", 2), ("the can", 2), ("the orange", 3),
    ("the bowl", 4), ("the wicker basket", 5), ("the square metal box", 6), ("the banana", 7),
    ("the mug", 8), ("the cup", 8), ("the box of cookies", 9), ("the cookies", 9), ("the toy brick", 10),
    ("the blue and white bowl", 4),
])
def test_everyday_nouns_ground_to_what_was_measured(phrase, expected):
    assert _ground(phrase) == [expected]


def test_the_shopping_instructions_parse_without_simulator_names():
    for text, movable, ref in [("put the apple inside the blue and white bowl", 1, 4),
                               ("put the orange inside the blue and white bowl", 3, 4),
                               ("put the cookies inside the square metal box", 9, 6),
                               ("put the banana inside the wicker basket", 7, 5)]:
        task = parse_instruction(text, SCENE, parser="rules")
        assert task.movable == movable and task.relation.references == [ref], text
        assert any("its shape, colour and size" in w for w in task.warnings)  # says how it read the noun


def test_equally_fitting_objects_are_listed_with_their_descriptions():
    scene = [_obj(1, "red round object 1", "round", ("red",), 0.07, 0.0, "a medium-sized red round object"),
             _obj(2, "red round object 2", "round", ("red",), 0.07, 0.2, "a medium-sized red round object"),
             _obj(3, "blue bowl", "bowl", ("blue",), 0.16, 0.4)]
    with pytest.raises(UserError) as exc:
        _ground("the apple", scene)
    msg = str(exc.value)
    assert "ambiguous" in msg and "red round object 1 (a medium-sized red round object)" in msg
    assert "dream2real name" in msg
    with pytest.raises(UserError, match="no object in the scene matches"):
        _ground("the hammer", scene)


def test_fit_weighs_shape_colour_and_size():
    assert fit("apple", "round", ("red",), 0.07) == 1.0
    assert fit("apple", "cylinder", ("red",), 0.07) < 0.6  # an apple is seldom measured as a cylinder
    assert fit("apple", "round", ("blue",), 0.07) == pytest.approx(OFF_COLOUR)
    assert fit("apple", "round", ("red",), 0.3) < 0.5  # far too big
    assert fit("apple", "bowl", ("red",), 0.07) == 0.0
    assert fit("apple", "object", ("red",), 0.07) == pytest.approx(UNKNOWN_SHAPE)  # shape not told: may be
    assert fit("ball", "round", ("purple",), 0.2) == 1.0  # balls come in any colour and many sizes


def test_lookup_prefers_the_longest_noun_said():
    assert lookup(["cereal", "box"]) == ("cereal box", ("cereal", "box"))
    assert lookup(["box"])[0] == "box"
    assert lookup(["cookie"])[0] == "cookie"
    assert lookup(["widget"]) is None
    assert all(0 <= lo < hi for n in NOUNS.values() for lo, hi in [n.extent])


def test_lookup_takes_the_head_noun_the_phrase_ends_in():
    # a colour that is also a noun, or a noun used as a modifier, comes before the head
    assert lookup(["orange", "jar"])[0] == "jar"
    assert lookup(["jar", "orange"])[0] == "orange"
    assert lookup(["apple", "bowl"])[0] == "bowl"


def test_named_objects_do_not_use_the_lexicon():
    # an object with a real name ("tomato", from a labeller or a user) is grounded by its name as before
    named = [ObjectInfo(1, "tomato", "a red tomato", shape="round", colours=("red",), extent=0.07,
                        label_source="oracle"),
             ObjectInfo(2, "red round object", "a red round object", shape="round", colours=("red",), extent=0.07,
                        label_source="basic")]
    assert _ground("the tomato", named) == [1]


def test_objects_json_round_trips_the_measurements():
    rows = [o.to_dict() for o in SCENE]
    back = objects_from_data(rows)
    assert back[3].shape == "bowl" and back[3].colours == ("blue", "white") and back[3].described
    with pytest.raises(UserError, match="colours"):
        objects_from_data([{**rows[0], "colours": "red"}])


def test_a_goal_that_stands_the_object_up_means_the_lying_one():
    scene = [_obj(1, "green necked cylinder 1", "necked", ("green",), 0.25, 0.0),
             _obj(2, "green necked cylinder 2", "necked", ("green",), 0.25, 0.1),
             ObjectInfo(3, "green cylinder", "a medium-sized green cylinder lying on its side on the table",
                        (0.3, 0.3, 0.03), (0.25, 0.07, 0.07), shape="cylinder", colours=("green",), extent=0.25,
                        label_source="basic"),
             _obj(4, "red box", "box", ("red",), 0.2, 0.5)]
    task = parse_instruction("stand the bottle upright in front of the red box", scene, parser="rules")
    assert task.movable == 3 and any("lying" in w for w in task.warnings)
    # without a goal that stands it up, three bottles fit and the user is asked which
    with pytest.raises(UserError, match="ambiguous"):
        parse_instruction("put the bottle in front of the red box", scene, parser="rules")
    # lying, its shape could not be told ("object"): it fits "bottle" far less than the standing ones, but it
    # is the one that can be stood up
    scene[2] = ObjectInfo(3, "green object", "a medium-sized green object lying on its side on the table",
                          (0.3, 0.3, 0.03), (0.25, 0.07, 0.07), shape="object", colours=("green",), extent=0.25,
                          label_source="basic")
    assert parse_instruction("stand the bottle upright in front of the red box", scene, parser="rules").movable == 3


def test_a_colour_singles_out_one_of_everything_the_noun_may_name():
    # the white bear fits "teddy bear" best (measured irregular), the pink and the grey ones were measured
    # round: "the teddy bear that is pink" is still the pink one
    scene = [_obj(1, "white object", "object", ("white",), 0.11, 0.0),
             _obj(2, "pink round object", "round", ("pink",), 0.115, 0.15),
             _obj(3, "grey round object", "round", ("grey",), 0.12, 0.3),
             _obj(4, "red round object", "round", ("red",), 0.065, 0.45)]
    task = parse_instruction("move the teddy bear that is pink to the front of the teddy bear that is grey", scene,
                             parser="rules")
    assert task.movable == 2 and task.relation.references == [3]
    # a cup that is red before a red jar, which "cup" fits less well; a cup with only some red against a red jar
    # is not decided
    scene = [_obj(1, "red cup", "cup", ("red",), 0.09, 0.0),
             _obj(2, "red cylinder", "cylinder", ("red",), 0.1, 0.15),
             _obj(3, "blue cup", "cup", ("blue",), 0.09, 0.3)]
    assert parse_instruction("turn the cup that is red upside down", scene, parser="rules").movable == 1
    scene[0] = _obj(1, "white and red cup", "cup", ("white", "red"), 0.09, 0.0)
    with pytest.raises(UserError, match="could each be meant"):
        parse_instruction("turn the cup that is red upside down", scene, parser="rules")


def test_between_names_the_part_it_cannot_ground():
    scene = [_obj(1, "blue box 1", "box", ("blue",), 0.2, 0.0), _obj(2, "blue box 2", "box", ("blue",), 0.2, 0.2),
             _obj(3, "white cup", "cup", ("white",), 0.09, 0.4),
             _obj(4, "grey long object", "long", ("grey",), 0.2, 0.6)]
    with pytest.raises(UserError, match='"book" is ambiguous'):
        parse_instruction("put the knife between the book and the cup", scene, parser="rules")


def _dims_obj(i: int, name: str, shape: str, colours: tuple[str, ...], dims: tuple[float, float, float],
              x: float = 0.0) -> ObjectInfo:
    return ObjectInfo(i, name, f"a {name} on the table", (x, 0.3, 0.04), dims, shape=shape, colours=colours,
                      extent=dims[0], label_source="basic", dims=dims)


def test_proportions_tell_apart_what_shape_and_colour_cannot():
    # two blue boxes of one length: the thin one is the book, the deep one the tissue box
    boxes = [_dims_obj(1, "blue box 1", "box", ("blue",), (0.19, 0.14, 0.045)),
             _dims_obj(2, "blue box 2", "box", ("blue",), (0.2, 0.11, 0.095), 0.3)]
    assert _ground("the book", boxes) == [1]
    assert _ground("the tissue box", boxes) == [2]
    # a long red thing of a few millimetres with a wide end is the spoon, a narrow one the knife, a round
    # handle 3 cm thick the screwdriver
    long = [_dims_obj(1, "red long object 1", "long", ("red",), (0.175, 0.035, 0.008)),
            _dims_obj(2, "red long object 2", "long", ("red",), (0.225, 0.021, 0.012), 0.2),
            _dims_obj(3, "red long object 3", "long", ("red",), (0.21, 0.032, 0.03), 0.4)]
    assert [_ground(p, long) for p in ("the spoon", "the knife", "the screwdriver")] == [[1], [2], [3]]
    # a pear is longer than wide, an apple is not; a lemon is smaller than a rubber duck
    fruit = [_dims_obj(1, "yellow round object 1", "round", ("yellow",), (0.094, 0.064, 0.06)),
             _dims_obj(2, "yellow round object 2", "round", ("yellow",), (0.085, 0.08, 0.078), 0.2)]
    assert _ground("the pear", fruit) == [1] and _ground("the apple", fruit) == [2]
    duck = [_dims_obj(1, "yellow round object 1", "round", ("yellow",), (0.074, 0.06, 0.059)),
            _dims_obj(2, "yellow round object 2", "round", ("yellow",), (0.094, 0.084, 0.081), 0.2)]
    assert _ground("the lemon", duck) == [1]


def test_proportions_do_not_decide_what_they_cannot_tell():
    # a can and a jar of the same size: nothing measured tells them apart, so the user is asked
    cyl = [_dims_obj(1, "red cylinder", "cylinder", ("red",), (0.11, 0.065, 0.06)),
           _dims_obj(2, "purple cylinder", "cylinder", ("purple",), (0.118, 0.077, 0.071), 0.2)]
    with pytest.raises(UserError, match='"the can" is ambiguous'):
        _ground("the can", cyl)
    # the size factor never drops below its floor: a badly measured object still fits, weakly
    assert fit("book", "box", ("blue",), (0.3, 0.3, 0.3)) == pytest.approx(0.9 * 0.3)
    assert fit("book", "box", ("blue",), (0.2, 0.15, 0.03)) == pytest.approx(0.9)
    # one extent (an older objects.json): only the largest is judged
    assert fit("book", "box", ("blue",), 0.2) == pytest.approx(0.9)


def test_a_neutral_colour_said_is_half_met_by_its_measured_neighbour():
    # a white box in shadow is measured grey: "the white tissue box" is the grey one, saying so
    boxes = [_dims_obj(1, "yellow box", "box", ("yellow",), (0.2, 0.086, 0.085)),
             _dims_obj(2, "blue box", "box", ("blue",), (0.17, 0.13, 0.09), 0.2),
             _dims_obj(3, "grey box", "box", ("grey",), (0.2, 0.094, 0.087), 0.4)]
    g = Grounder(boxes)
    words = content_words(tokenize("the white tissue box"), GROUND_STOP)
    assert g.one("the white tissue box", words).ids == [3]
    assert any("measured on grey box" in w for w in g.one("the white tissue box", words).warnings)
    # a colour that is no neighbour is not met at all
    with pytest.raises(UserError, match="ambiguous"):
        _ground("the green tissue box", boxes)
    # a named object's colour is its name's, not a measurement: "white" does not half match "grey cup"
    named = [ObjectInfo(1, "grey cup", "a grey cup", colours=("grey",), shape="cup", label_source="oracle"),
             ObjectInfo(2, "blue cup", "a blue cup", colours=("blue",), shape="cup", label_source="oracle")]
    ranked = Grounder(named).rank(content_words(tokenize("the white cup"), GROUND_STOP))
    assert ranked[0].score == pytest.approx(ranked[1].score)


def test_a_dark_colour_said_is_half_met_by_an_object_measured_black():
    # a navy mug under dim light reads black: "the blue mug" is it, not a can with some blue on its label
    scene = [_dims_obj(1, "black cup with a handle", "mug", ("black",), (0.1, 0.084, 0.083)),
             _dims_obj(2, "grey and blue object", "object", ("grey", "blue"), (0.11, 0.09, 0.07), 0.2)]
    g = Grounder(scene)
    got = g.one("the blue mug", content_words(tokenize("the blue mug"), GROUND_STOP))
    assert got.ids == [1] and any("measured on black cup" in w for w in got.warnings)
    # a blue object measured blue still beats a black one for "the blue ..."
    two = [_dims_obj(1, "black cup with a handle", "mug", ("black",), (0.1, 0.084, 0.083)),
           _dims_obj(2, "blue cup with a handle", "mug", ("blue",), (0.1, 0.085, 0.083), 0.2)]
    assert _ground("the blue mug", two) == [2]
    # a light colour has no dark form that reads black
    ranked = Grounder(scene).rank(content_words(tokenize("the yellow mug"), GROUND_STOP))
    assert all("measured on" not in w for m in ranked for w in m.notes)


def test_objects_json_keeps_the_principal_extents():
    row = _dims_obj(1, "blue box", "box", ("blue",), (0.19, 0.14, 0.045)).to_dict()
    assert objects_from_data([row])[0].dims == (0.19, 0.14, 0.045)
    with pytest.raises(UserError, match="dims"):
        objects_from_data([{**row, "dims": [0.1, "x", 0.2]}])


def test_a_plural_noun_takes_every_object_that_is_one():
    # four lemons measured a little differently (one rounder than the rest) and a rubber duck
    lemons = [_dims_obj(i, f"yellow round object {i}", "round", ("yellow",), d, 0.1 * i)
              for i, d in enumerate([(0.074, 0.058, 0.057), (0.07, 0.068, 0.061), (0.07, 0.061, 0.06),
                                     (0.072, 0.057, 0.056)], start=1)]
    duck = _dims_obj(5, "yellow round object 5", "round", ("yellow",), (0.094, 0.084, 0.081), 0.5)
    g = Grounder([*lemons, duck])
    assert g.group("the lemons", content_words(tokenize("the lemons"), GROUND_STOP)).ids == [1, 2, 3, 4]


def test_a_round_cross_section_is_as_wide_both_ways():
    # a cylinder seen from one side is measured thinner one way than the other: its diameter is the larger
    assert fit("jar", "cylinder", ("yellow",), (0.105, 0.07, 0.035)) == pytest.approx(1.0)
    assert fit("jar", "box", ("yellow",), (0.105, 0.07, 0.035)) < 0.2  # a box that thin is no jar
    # ... but a "cylinder" four times wider than thick (a book measured so) is not round, and keeps its thickness
    assert fit("jar", "cylinder", ("yellow",), (0.197, 0.146, 0.04)) < 0.75


def test_a_colour_said_fits_best_the_object_all_in_it():
    bottles = [_dims_obj(1, "brown and green necked cylinder", "necked", ("brown", "green"), (0.158, 0.062, 0.06)),
               _dims_obj(2, "brown necked cylinder", "necked", ("brown",), (0.146, 0.067, 0.056), 0.2),
               _dims_obj(3, "brown and blue necked cylinder", "necked", ("brown", "blue"), (0.174, 0.062, 0.062), 0.4)]
    g = Grounder(bottles)
    got = g.one("the brown bottle", content_words(tokenize("the brown bottle"), GROUND_STOP))
    assert got.ids == [2] and any("also fits" in w for w in got.warnings)  # chosen, the others named as rivals
    # every colour measured said: a full match
    assert _ground("the brown and blue bottle", bottles) == [3]
    # a said neutral accounts for its measured neighbour: "the grey fork" is the fork measured white, not the
    # one measured white and red
    forks = [_dims_obj(1, "white and red long object", "long", ("white", "red"), (0.195, 0.024, 0.003)),
             _dims_obj(2, "white long object", "long", ("white",), (0.197, 0.023, 0.003), 0.2)]
    assert _ground("the grey fork", forks) == [2]


def test_two_nouns_name_two_objects_even_where_one_fits_both():
    # the lying bottle, measured only as an "object", fits "plant" better than the plant measured round; but
    # "the bottle" and "the plant" are two things, so the plant is grounded among the others
    scene = [_dims_obj(1, "green and white object", "object", ("green", "white"), (0.151, 0.062, 0.06)),
             _dims_obj(2, "brown and green round object", "round", ("brown", "green"), (0.135, 0.104, 0.086), 0.3),
             _dims_obj(3, "red object", "object", ("red",), (0.184, 0.149, 0.062), 0.5)]
    scene[0] = ObjectInfo(1, scene[0].name, "a medium-sized green and white object lying on its side on the table",
                          scene[0].centroid, scene[0].size, shape="object", colours=("green", "white"),
                          extent=0.151, label_source="basic", dims=(0.151, 0.062, 0.06))
    task = parse_instruction("stand the bottle upright near the plant", scene, parser="rules")
    assert task.movable == 1 and task.relation.references == [2]
    assert any("that is the bottle to move" in w for w in task.warnings)
    # one phrase naming one object twice is still refused
    with pytest.raises(UserError, match="both the object to move and where it should go"):
        parse_instruction("put the green and white object near the green and white object", scene, parser="rules")


def test_a_lying_object_said_is_not_a_standing_one():
    # three standing bottles fit "bottle" better than the lying one measured only as an object, but "the
    # lying bottle" is the lying one
    scene = [_dims_obj(i, f"green necked cylinder {i}", "necked", ("green",), (0.153, 0.057, 0.05), 0.1 * i)
             for i in (1, 2, 3)]
    scene.append(ObjectInfo(4, "green and white object", "a medium-sized green and white object lying on its side",
                            (0.5, 0.3, 0.03), (0.16, 0.075, 0.06), shape="object", colours=("green", "white"),
                            extent=0.16, label_source="basic", dims=(0.16, 0.075, 0.06)))
    assert _ground("the lying bottle", scene) == [4]
    with pytest.raises(UserError, match="ambiguous"):
        _ground("the standing bottle", scene)  # three stand: which one


def test_a_screwdriver_may_be_measured_necked():
    # lying, its handle is a round body and its shaft a narrower end
    tools = [_dims_obj(1, "blue necked cylinder", "necked", ("blue",), (0.233, 0.027, 0.025)),
             _dims_obj(2, "blue cylinder", "cylinder", ("blue",), (0.121, 0.07, 0.069), 0.3)]
    assert _ground("the blue screwdriver", tools) == [1]


_SQUAT_AND_TALL_CUP = (("blue cup 1", "cup", ("blue",), (0.105, 0.08, 0.07)),
                       ("blue cup 2", "cup", ("blue",), (0.148, 0.076, 0.074)))


@pytest.mark.parametrize(("phrase", "first", "second", "expected"), [
    # a metal box is deep; a tray as wide is a few centimetres
    ("the metal box", ("white open box 1", "open box", ("white",), (0.41, 0.3, 0.036)),
     ("white open box 2", "open box", ("white",), (0.19, 0.19, 0.067)), [2]),
    # a book's page is not square: a square box of the same thickness is not the book
    ("the book", ("red box 1", "box", ("red",), (0.188, 0.188, 0.067)),
     ("red box 2", "box", ("red",), (0.213, 0.147, 0.047)), [2]),
    # a drinking glass is taller than wide, a cup about as tall as wide
    ("the glass", *_SQUAT_AND_TALL_CUP, [2]),
    ("the cup", *_SQUAT_AND_TALL_CUP, [1]),
    # an apple is at least about 6.5 cm across; a smaller red round thing is not one
    ("the apple", ("red round object 1", "round", ("red",), (0.079, 0.06, 0.058)),
     ("red round object 2", "round", ("red",), (0.088, 0.085, 0.082)), [2]),
    # a sitting teddy bear is a round, bumpy mass; a toy car, twice as long as wide, is not one
    ("the teddy bear", ("blue object", "object", ("blue",), (0.106, 0.05, 0.042)),
     ("brown round object", "round", ("brown",), (0.108, 0.071, 0.058)), [2]),
])
def test_everyday_proportions_tell_apart_what_shape_and_colour_cannot(phrase, first, second, expected):
    assert _ground(phrase, [_dims_obj(1, *first), _dims_obj(2, *second, 0.3)]) == expected


def test_a_toy_robot_is_an_object_the_robot_addressed_is_not():
    assert content_words(tokenize("put the toy robot here")) == ["toy", "robot"]
    assert "robot" not in content_words(tokenize("robot, put the apple in the bowl"))
    robots = [_dims_obj(1, "yellow and blue object", "object", ("yellow", "blue"), (0.119, 0.073, 0.051)),
              _dims_obj(2, "red round object", "round", ("red",), (0.08, 0.078, 0.075), 0.3)]
    assert _ground("the toy robot", robots) == [1]
