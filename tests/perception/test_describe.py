"""Weight-free descriptions: shape classes, colour words under the scene's light, sizes and places."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from dream2real.perception.colour import colour_words, object_colours, white_balance, white_level
from dream2real.perception.describe import SHAPE_WORDS, Description, _min_rect, classify

# the shopping scene's objects, by their simulator names (evaluation only: matched by position), and what their
# fused geometry and colours must show
EXPECTED = {
    "apple": ({"round"}, "red"), "orange": ({"round"}, "orange"), "can": ({"cylinder"}, "red"),
    "bowl": ({"bowl"}, "blue"), "basket": ({"open box"}, "brown"), "metal box": ({"open box"}, "grey"),
    "banana": ({"curved", "long"}, "yellow"), "mug": ({"mug", "cup"}, "teal"), "cookies": ({"box"}, None),
}


def _by_truth(scan_root, model) -> dict[str, object]:
    gt = json.loads((scan_root / "scene.json").read_text())["objects"]
    out = {}
    for o in model.objects:
        g = min(gt, key=lambda g: float(np.linalg.norm(np.asarray(g["position"][:2]) - o.centroid[:2])))
        out[g["name"]] = o
    return out


def test_shopping_objects_are_described_by_shape_and_colour(shop_scan, shop_model):
    objs = _by_truth(shop_scan, shop_model)
    for name, (shapes, colour) in EXPECTED.items():
        d = Description.from_dict(objs[name].extra["describe"])
        assert d.shape in shapes, f"{name}: measured {d.shape} ({d.features})"
        if colour is not None:
            assert d.colours[0] == colour or colour in d.colours, f"{name}: colours {d.colours}"
        assert d.place == "on the table", f"{name}: {d.place!r}"
    # the bowl is blue and white, and says so; names are what was measured, and unique
    assert objs["bowl"].name == "blue and white bowl"
    names = [o.name for o in shop_model.objects]
    assert len(set(names)) == len(names)
    assert all(o.label_source == "basic" and o.description.startswith(("a ", "an ")) for o in shop_model.objects)


def test_objects_json_carries_what_was_measured(shop_scan, shop_model):
    rows = json.loads((shop_scan / "scene_model" / "objects.json").read_text())
    assert all(r["shape"] in SHAPE_WORDS and r["colours"] and r["extent"] > 0 for r in rows)


def test_colour_words_name_hues_and_neutrals():
    cols = np.array([[0.85, 0.1, 0.1], [0.4, 0.05, 0.05], [0.1, 0.2, 0.85], [0.5, 0.32, 0.16], [0.95, 0.5, 0.08],
                     [0.5, 0.25, 0.04], [0.62, 0.62, 0.61], [0.4, 0.4, 0.41], [0.05, 0.05, 0.05]])
    words = colour_words(cols, white=0.6).tolist()
    # a red in shadow stays red, a dark orange of full saturation stays orange, a dull dark one is brown
    assert words == ["red", "red", "blue", "brown", "orange", "orange", "white", "grey", "black"]


def test_pink_is_a_pale_red_and_brown_a_dull_dark_red_too():
    cols = np.array([[0.95, 0.55, 0.70], [0.97, 0.55, 0.62], [0.6, 0.35, 0.42],  # pinks, one in shadow
                     [0.53, 0.28, 0.21], [0.45, 0.2, 0.18],  # reddish browns (dull and dark)
                     [0.8, 0.1, 0.1], [0.45, 0.06, 0.06], [0.85, 0.35, 0.3], [1.0, 0.6, 0.58], [0.5, 0.2, 0.65],
                     [0.55, 0.18, 0.62]])  # a saturated purple a warm light turned a little toward red
    words = colour_words(cols, white=0.75).tolist()
    # a saturated red stays red in shadow, a light dull red is no brown, the highlight on a red is red, a purple
    # is no pink
    assert words == ["pink", "pink", "pink", "brown", "brown", "red", "red", "red", "red", "purple", "purple"]


def test_white_balance_undoes_a_coloured_light():
    rng = np.random.default_rng(0)
    white = np.tile([0.9, 0.9, 0.9], (300, 1)) + rng.normal(0, 0.01, (300, 3))
    grey = np.tile([0.45, 0.45, 0.45], (300, 1))
    red = np.tile([0.8, 0.1, 0.1], (300, 1))
    light = np.array([1.15, 1.0, 0.82])  # a warm lamp
    seen = np.clip(np.concatenate([white, grey, red]) * light, 0, 1)
    assert colour_words(seen[:300], 0.75)[0] != "white"  # uncorrected, the white card looks coloured
    gains = white_balance(seen)
    fixed = np.clip(seen * gains, 0, 1)
    wl = white_level(seen, gains)
    words = colour_words(fixed, wl)
    assert set(words[:300]) == {"white"} and set(words[300:600]) == {"grey"} and set(words[600:]) == {"red"}
    # nothing neutral in the scene: the colours are left as they are
    assert np.allclose(white_balance(np.tile([0.8, 0.1, 0.1], (500, 1))), 1.0)


def test_a_white_object_partly_in_shade_is_white_and_a_lit_grey_one_grey():
    rng = np.random.default_rng(1)

    def obj(lit: float, shaded: float, n_lit: int, n_shaded: int) -> SimpleNamespace:
        cols = np.concatenate([np.full((n_lit, 3), lit), np.full((n_shaded, 3), shaded)])
        return SimpleNamespace(colors=np.clip(cols + rng.normal(0, 0.01, cols.shape), 0, 1))

    gains, white = np.ones(3), 0.72
    # a white box: its top in the light, its sides turned away read as mid greys
    assert object_colours(obj(0.92, 0.6, 60, 140), gains, white) == ["white"]
    # a grey box lit the same way stays grey, and so does a white one no face of which is lit
    assert object_colours(obj(0.6, 0.4, 60, 140), gains, white) == ["grey"]
    assert object_colours(obj(0.62, 0.55, 60, 140), gains, white) == ["grey"]
    # a red object with a white highlight keeps its red
    red = SimpleNamespace(colors=np.concatenate([np.tile([0.8, 0.1, 0.1], (150, 1)), np.full((50, 3), 0.95)]))
    assert object_colours(red, gains, white)[0] == "red"


def _f(**kw) -> dict[str, float]:
    base = {"e1": 0.1, "e2": 0.09, "e3": 0.08, "height": 0.08, "hollow": 0.0, "hollow_depth": 0.0,
            "round_axis": 0.0, "standing": 1.0, "handle": 0.0, "sloped": 0.1, "outline": 0.2, "curvature": 0.0,
            "footprint_fill": 0.95, "prism_fill": 0.95}
    return {**base, **kw}


@pytest.mark.parametrize(("features", "shape"), [
    (_f(), "box"),
    (_f(round_axis=1.0, outline=0.02, footprint_fill=0.78, prism_fill=0.95), "cylinder"),
    (_f(round_axis=1.0, outline=0.02, footprint_fill=0.78, prism_fill=0.66, height=0.09, e1=0.09, sloped=0.5),
     "round"),
    (_f(round_axis=1.0, outline=0.05, footprint_fill=0.8, prism_fill=0.79, height=0.1, e1=0.11, sloped=0.08),
     "cylinder"),
    (_f(round_axis=1.0, e1=0.25, e2=0.07, e3=0.07, height=0.25, neck=0.5, axis_length=0.25), "necked"),
    (_f(hollow=0.7, hollow_depth=0.9, outline=0.02, footprint_fill=0.78, e1=0.16, e2=0.16, height=0.06), "bowl"),
    (_f(hollow=0.7, hollow_depth=0.9, outline=0.02, footprint_fill=0.78, e2=0.08, height=0.1), "cup"),
    (_f(hollow=0.7, hollow_depth=0.9, outline=0.05, handle=1.0, e2=0.08, height=0.1, footprint_fill=0.6), "mug"),
    (_f(hollow=0.7, hollow_depth=0.9, e1=0.25, e2=0.15, height=0.08), "open box"),
    # one view of a bowl: its foot's outline carved out of round by what it hid, its rim's still a circle
    (_f(hollow=0.4, hollow_depth=0.8, outline=0.09, rim_outline=0.04, footprint_fill=0.79, e1=0.17, e2=0.14,
        height=0.08), "bowl"),
    # wide and low with a handle (a basket's), its footprint filling its rectangle: square corners, no bowl
    (_f(hollow=0.7, hollow_depth=0.9, outline=0.1, handle=1.0, e1=0.29, e2=0.17, height=0.08,
        footprint_fill=0.94), "open box"),
    (_f(hollow=0.7, hollow_depth=0.9, outline=0.1, handle=1.0, e1=0.19, e2=0.18, height=0.06,
        footprint_fill=0.8), "bowl"),
    (_f(e1=0.2, e2=0.15, e3=0.02, height=0.02), "flat"),
    (_f(e1=0.2, e2=0.19, e3=0.02, height=0.02, outline=0.02, footprint_fill=0.78), "disc"),
    (_f(e1=0.2, e2=0.04, e3=0.03), "long"),
    (_f(e1=0.2, e2=0.04, e3=0.03, curvature=0.15), "curved"),
    (_f(footprint_fill=0.6, prism_fill=0.5, outline=0.12), "object"),
    # a lemon lying on its side: an elliptic outline, bulging, as thick and as tall as wide
    (_f(e1=0.08, e2=0.059, e3=0.058, height=0.05, outline=0.09, footprint_fill=0.73, prism_fill=0.7, sloped=0.6),
     "round"),
    # ... but not a toy car (twice as long as wide, filling its rectangle) nor a duck (much thinner than wide)
    (_f(e1=0.097, e2=0.047, e3=0.044, height=0.04, outline=0.19, footprint_fill=0.81, prism_fill=0.7, sloped=0.41),
     "object"),
    (_f(e1=0.094, e2=0.086, e3=0.06, height=0.077, outline=0.12, footprint_fill=0.7, prism_fill=0.7, sloped=0.5),
     "object"),
    # a book standing on its edge that the axis analysis found round: its section is no circle
    (_f(round_axis=1.0, e1=0.197, e2=0.146, e3=0.04, height=0.197, axis_length=0.197, neck=0.94, outline=0.27,
        footprint_fill=0.83, prism_fill=0.9), "box"),
    # a squat can (its axis its smallest extent): the two diameters are the other two
    (_f(round_axis=1.0, e1=0.085, e2=0.084, e3=0.04, height=0.04, axis_length=0.04, outline=0.02,
        footprint_fill=0.78, prism_fill=0.95), "cylinder"),
    # a near-square box whose outline's circle fit is loose: it fills its prism and shows no round axis
    (_f(e1=0.19, e2=0.17, e3=0.09, height=0.084, outline=0.047, footprint_fill=0.84, prism_fill=1.0), "box"),
    # one view of a box's two sides, cut by the image border: a loose footprint, its normals smoothed over the
    # edge into a round axis, but its sides are planes at right angles
    (_f(round_axis=1.0, e1=0.24, e2=0.19, e3=0.09, height=0.22, axis_length=0.22, neck=0.78, outline=0.23,
        footprint_fill=0.76, prism_fill=0.83, facets=0.73), "box"),
    (_f(round_axis=1.0, e1=0.24, e2=0.19, e3=0.09, height=0.22, axis_length=0.22, neck=0.78, outline=0.23,
        footprint_fill=0.76, prism_fill=0.83, facets=0.3), "cylinder"),
    # a lying jar: its sideways normals face the two ways across its axis, as a box's sides do; still a cylinder
    (_f(round_axis=1.0, lying=1.0, standing=0.0, e1=0.111, e2=0.082, e3=0.073, height=0.071, axis_length=0.111,
        neck=1.08, outline=0.11, footprint_fill=0.87, prism_fill=0.81, sloped=0.39, facets=0.8), "cylinder"),
    # a pool ball sunk into the cloth (a spherical cap 0.7 of it tall, filling more of its prism than a ball),
    # the solid hidden where it touches a neighbour lengthening its first extent: its surface faces every way
    (_f(round_axis=1.0, e1=0.049, e2=0.041, e3=0.028, height=0.028, axis_length=0.028, outline=0.05,
        footprint_fill=0.78, prism_fill=0.82, sloped=0.55), "round"),
    # ... and one whose solid's outline the unseen solid where it touches a neighbour made unround: the seen
    # surface's outline is a circle
    (_f(round_axis=1.0, e1=0.051, e2=0.041, e3=0.030, height=0.027, axis_length=0.027, outline=0.096,
        seen_outline=0.03, footprint_fill=0.77, prism_fill=0.82, sloped=0.57), "round"),
    # ... but a squat can's surface faces up or sideways
    (_f(round_axis=1.0, e1=0.049, e2=0.041, e3=0.028, height=0.028, axis_length=0.028, outline=0.05,
        footprint_fill=0.78, prism_fill=0.82, sloped=0.15), "cylinder"),
    ({}, "object"),
])
def test_shape_classes_from_measurements(features, shape):
    assert classify(features) == shape


def test_facets_tell_a_box_s_sides_from_a_cylinder_s():
    from dream2real.perception.describe import _facets

    rng = np.random.default_rng(0)
    # one view (from -x) of a box turned 30 degrees: two sides, the one facing the camera more densely seen
    t = np.deg2rad(30)
    sides = np.array([[-np.cos(t), -np.sin(t), 0.0], [np.sin(t), -np.cos(t), 0.0]])
    box = np.repeat(sides, [300, 150], axis=0) + rng.normal(0, 0.08, (450, 3))
    top = np.tile([0.0, 0.0, 1.0], (200, 1))
    assert _facets(np.concatenate([box, top])) > 0.8
    # one view of a cylinder: azimuths over the half facing the camera, as many as its pixels (cosine weight)
    a = rng.uniform(-np.pi / 2, np.pi / 2, 4000)
    a = np.pi + a[rng.uniform(0, 1, 4000) < np.cos(a)]
    cyl = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], 1) + rng.normal(0, 0.08, (len(a), 3))
    assert _facets(cyl) < 0.2
    # too few sideways normals tell nothing
    assert _facets(top) == 0.0 and _facets(box[:50]) == 0.0


def test_a_rim_encloses_its_inside_with_a_stretch_of_it_missing():
    from dream2real.perception.describe import _enclosed

    # a ring of radius 10 cells with a 50 degree stretch missing (hidden behind something in front)
    ii, jj = np.indices((31, 31)) - 15
    r, a = np.hypot(ii, jj), np.degrees(np.arctan2(ii, jj))
    ring = (np.abs(r - 10) < 1.0) & ~((a > 20) & (a < 70))
    inside = _enclosed(ring)
    assert inside[15, 15] and inside[12:19, 12:19].all()
    assert not inside[0, 0] and not inside[15, 30]
    # an L: the inner corner is met on about a quarter of the directions only
    ell = np.zeros((20, 20), bool)
    ell[2:18, 2] = ell[17, 2:18] = True
    assert not _enclosed(ell)[3:17, 3:18].any()
    assert not _enclosed(np.zeros((5, 5), bool)).any()


def test_smallest_rectangle_of_a_turned_rectangle():
    # a 14 x 12 cm rectangle turned by 40 degrees: its axis-aligned box would be far larger
    t = np.deg2rad(40)
    R = np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])
    g = np.stack(np.meshgrid(np.linspace(-0.07, 0.07, 30), np.linspace(-0.06, 0.06, 26)), -1).reshape(-1, 2)
    assert _min_rect(g @ R.T) == pytest.approx(0.14 * 0.12, abs=1e-6)


def test_description_round_trips_and_reads_well():
    d = Description("mug", ["teal"], [0.1, 0.08, 0.08], 0.09, "on the table", {"hollow": 0.6})
    assert d.name == "teal cup with a handle"
    assert d.sentence() == "a medium-sized teal cup with a handle on the table"
    again = Description.from_dict(json.loads(json.dumps(d.to_dict())))
    assert again.name == d.name and again.place == d.place and again.shape == "mug"
    assert Description("round", ["orange"], [0.07], 0.07).sentence() == "a medium-sized orange round object"
