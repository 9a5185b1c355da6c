"""The spatial predicates (benchmark.predicates) and new pattern templates on hand-built ground truth.

No simulator: each ground-truth object is made from a shape spec and a pose, with its size from
the generated mesh and its AABB from the placed true vertices, as ``scene.json`` would record them.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dream2real.benchmark.frame import DIRECTIONS
from dream2real.benchmark.success import (
    PARAMS,
    REGIONS,
    TaskError,
    container_interior,
    evaluate,
    lattice_gaps,
    pattern_template,
    placed_vertices,
    support_levels,
)
from dream2real.sim import catalogue
from dream2real.sim.assets import generate

UP = np.array([0.0, 0.0, 0.0, 1.0])
BLOCK = {"type": "block", "extents": [0.06, 0.06, 0.04]}  # footprint 6 x 6 cm
CAN = {"type": "can", "radius": 0.03, "height": 0.11}
MUG = {"type": "mug", "radius": 0.04, "height": 0.09}
BOOK = {"type": "book", "extents": [0.03, 0.13, 0.18]}
BOWL = {"type": "bowl", "radius": 0.09, "height": 0.06}
COOKIES = {"type": "cookie_box", "extents": [0.14, 0.1, 0.05]}
APPLE = {"type": "apple", "radius": 0.035}
SHELF = {"type": "shelf", "depth": 0.2, "width": 0.6, "height": 0.4, "levels": [0, 0.2], "board": 0.02}


def quat(axis: str = "z", deg: float = 0.0) -> np.ndarray:
    return Rotation.from_euler(axis, deg, degrees=True).as_quat()


def rest(shape: dict, xy, q=UP, surface: float = 0.0) -> np.ndarray:
    """The position (bbox centre) that puts ``shape``, turned by ``q``, with its lowest point at ``surface``."""
    v = placed_vertices(shape, np.zeros(3), np.asarray(q, float))
    return np.array([xy[0], xy[1], surface - v[:, 2].min()], float)


def entry(name: str, shape: dict, position, q=UP, tags=(), oid: int = 1) -> dict:
    v = placed_vertices(shape, np.asarray(position, float), np.asarray(q, float))
    return {"id": oid, "name": name, "description": f"a {shape['type']}", "position": [float(x) for x in position],
            "quaternion": [float(x) for x in q], "size": generate(shape).mesh.extents.tolist(),
            "aabb_min": v.min(0).tolist(), "aabb_max": v.max(0).tolist(), "shape": shape, "fixed": False,
            "group": None, "tags": list(tags)}


def scene(*objs: dict) -> dict:
    return {"objects": [dict(o, id=i + 2) for i, o in enumerate(objs)], "table_height": 0.0}


def judge(success: dict, gt: dict, movable: str, pos, q=UP):
    out = evaluate(success, gt, movable, np.asarray(pos, float), np.asarray(q, float))
    json.dumps(out.to_dict())  # the detail must be JSON-able
    return out


def ok(success: dict, gt: dict, movable: str, pos, q=UP) -> bool:
    return judge(success, gt, movable, pos, q).success


# ---------------------------------------------------------------------------- frame and registry
def test_frame_convention() -> None:
    assert DIRECTIONS == {"left": (0, 1), "right": (0, -1), "front": (-1, 0), "behind": (1, 0)}
    gt = scene(entry("ref", CAN, rest(CAN, [0, 0])), entry("m", CAN, rest(CAN, [0, 0.5])))
    at_plus_y = rest(CAN, [0.0, 0.12])
    assert ok({"type": "left_of", "reference": "ref"}, gt, "m", at_plus_y)
    assert not ok({"type": "right_of", "reference": "ref"}, gt, "m", at_plus_y)
    toward_robot = rest(CAN, [-0.12, 0.0])  # the robot stands at -x
    assert ok({"type": "in_front_of", "reference": "ref"}, gt, "m", toward_robot)
    assert not ok({"type": "behind", "reference": "ref"}, gt, "m", toward_robot)


NEW = ["left_of", "right_of", "in_front_of", "behind", "on_top_of", "between", "centre_of", "near", "next_to",
       "away_from", "offset", "displaced", "on_support", "upright", "upside_down", "on_side", "flat", "facing", "all",
       "extend_line"]


@pytest.mark.parametrize("name", NEW)
def test_registered_with_params_and_docstring(name: str) -> None:
    assert name in REGIONS and "type" in PARAMS[name]
    assert REGIONS.get(name).__doc__ and name in REGIONS.get(name).__doc__


# ---------------------------------------------------------------------------- directional relations
@pytest.mark.parametrize("name,word", [("left_of", "left"), ("right_of", "right"), ("in_front_of", "front"),
                                       ("behind", "behind")])
def test_directional(name: str, word: str) -> None:
    d = np.asarray(DIRECTIONS[word], float)
    side = np.array([-d[1], d[0]])
    gt = scene(entry("ref", BLOCK, rest(BLOCK, [0, 0])), entry("m", BLOCK, rest(BLOCK, [0.4, 0.4])))
    s = {"type": name, "reference": "ref"}
    at = lambda off, lat=0.0, z=0.0: rest(BLOCK, off * d + lat * side, surface=z)  # noqa: E731
    assert ok(s, gt, "m", at(0.10))  # 4 cm gap, straight out
    assert ok(s, gt, "m", at(0.06 + 0.149))  # gap 14.9 cm <= max_gap 15 cm
    assert not ok(s, gt, "m", at(0.06 + 0.151))  # gap 15.1 cm
    assert not ok(s, gt, "m", at(-0.10))  # the opposite side
    assert not ok(s, gt, "m", at(0.10, z=0.05))  # floating 5 cm above the table
    assert ok(s, gt, "m", at(0.10, z=0.01))  # within the support tolerance
    assert not ok(s, gt, "m", at(0.04))  # footprints overlap by 2 cm
    assert ok(s, gt, "m", at(0.0601))  # just clear of the reference
    assert ok(s, gt, "m", at(0.10, 0.10 * np.tan(np.radians(44))))  # 44 degrees off
    assert not ok(s, gt, "m", at(0.10, 0.10 * np.tan(np.radians(46))))  # 46 degrees off
    out = judge(s, gt, "m", at(0.04))
    assert out.detail["overlapping"] and out.detail["overlap_area"] == pytest.approx(0.02 * 0.06, rel=1e-3)
    with pytest.raises(TaskError):
        judge({"type": name, "reference": "ref", "max_gap": "far"}, gt, "m", at(0.1))
    with pytest.raises(TaskError):
        judge({"type": name}, gt, "m", at(0.1))


def test_directional_on_raised_surface() -> None:
    # both on a cookie box: the moved object must rest on the reference's surface (the box top), not the table
    gt = scene(entry("box", COOKIES, rest(COOKIES, [0, 0])), entry("ref", CAN, rest(CAN, [0, -0.03], surface=0.05)),
               entry("m", CAN, rest(CAN, [0.3, 0])))
    s = {"type": "left_of", "reference": "ref"}
    assert ok(s, gt, "m", rest(CAN, [0, 0.04], surface=0.05))
    assert not ok(s, gt, "m", rest(CAN, [0, 0.04], surface=0.0))


# ---------------------------------------------------------------------------- on top of
def test_on_top_of() -> None:
    gt = scene(entry("box", COOKIES, rest(COOKIES, [0, 0])), entry("m", BLOCK, rest(BLOCK, [0.3, 0])))
    s = {"type": "on_top_of", "reference": "box"}
    assert ok(s, gt, "m", rest(BLOCK, [0.02, 0.01], surface=0.05))
    assert ok(s, gt, "m", rest(BLOCK, [0.069, 0.0], surface=0.05))  # centre just inside the footprint
    assert not ok(s, gt, "m", rest(BLOCK, [0.071, 0.0], surface=0.05))  # centre just outside
    assert not ok(s, gt, "m", rest(BLOCK, [0.02, 0.01], surface=0.10))  # floating 5 cm above the top
    assert not ok(s, gt, "m", rest(BLOCK, [0.2, 0.0]))  # on the table beside it
    assert not ok(s, gt, "m", rest(BLOCK, [0.0, 0.0], surface=0.0))  # at the table's height (no interior)
    out = judge(s, gt, "m", rest(BLOCK, [0.02, 0.01], surface=0.05))
    assert out.detail["top_z"] == pytest.approx(0.05) and out.detail["on_top"]


def test_on_top_of_interior_floor() -> None:
    gt = scene(entry("bowl", BOWL, rest(BOWL, [0, 0])), entry("m", APPLE, rest(APPLE, [0.3, 0])))
    s = {"type": "on_top_of", "reference": "bowl"}
    assert ok(s, gt, "m", rest(APPLE, [0.0, 0.0], surface=0.006))  # on the bowl's floor
    assert ok(s, gt, "m", rest(APPLE, [0.0, 0.0], surface=0.06))  # on its top (rim height)
    assert not ok(s, gt, "m", rest(APPLE, [0.0, 0.0], surface=0.025))  # floating: 1.9 cm up, 3.5 cm below the rim
    assert not ok(s, gt, "m", rest(APPLE, [0.0, 0.2]))  # on the table


# ---------------------------------------------------------------------------- between / centre of
def test_between() -> None:
    gt = scene(entry("a", CAN, rest(CAN, [0, -0.3])), entry("b", CAN, rest(CAN, [0, 0.3])),
               entry("m", CAN, rest(CAN, [0.4, 0])))
    s = {"type": "between", "references": ["a", "b"]}
    assert ok(s, gt, "m", rest(CAN, [0.0, 0.0]))
    assert ok(s, gt, "m", rest(CAN, [0.049, -0.18 + 0.006]))  # t = 0.21, 4.9 cm off the segment
    assert not ok(s, gt, "m", rest(CAN, [0.0, -0.18 - 0.006]))  # t = 0.19
    assert not ok(s, gt, "m", rest(CAN, [0.0, 0.18 + 0.006]))  # t = 0.81
    assert not ok(s, gt, "m", rest(CAN, [0.051, 0.0]))  # 5.1 cm off the segment
    assert not ok(s, gt, "m", rest(CAN, [0.0, 0.0], surface=0.05))  # floating
    loose = {**s, "t_max": 1.0}
    assert not ok(loose, gt, "m", rest(CAN, [0.0, 0.27]))  # t = 0.95 allowed, but it overlaps b
    assert ok(loose, gt, "m", rest(CAN, [0.0, 0.235]))
    with pytest.raises(TaskError):
        judge({"type": "between", "references": ["a"]}, gt, "m", rest(CAN, [0, 0]))
    with pytest.raises(TaskError):
        judge({**s, "t_min": 0.9, "t_max": 0.1}, gt, "m", rest(CAN, [0, 0]))


def test_centre_of() -> None:
    angles = np.radians([90, 210, 330])
    refs = [entry(f"r{i}", CAN, rest(CAN, 0.15 * np.array([np.cos(a), np.sin(a)]))) for i, a in enumerate(angles)]
    gt = scene(*refs, entry("m", CAN, rest(CAN, [0.5, 0])))
    s = {"type": "centre_of", "references": ["r0", "r1", "r2"]}
    assert ok(s, gt, "m", rest(CAN, [0.0, 0.0]))
    assert ok(s, gt, "m", rest(CAN, [0.049, 0.0]))  # allowed: max(0.05, 0.25 * 0.15)
    assert not ok(s, gt, "m", rest(CAN, [0.051, 0.0]))
    assert not ok(s, gt, "m", rest(CAN, [0.0, 0.0], surface=0.05))  # floating
    wide = [entry(f"r{i}", CAN, rest(CAN, 0.4 * np.array([np.cos(a), np.sin(a)]))) for i, a in enumerate(angles)]
    gt_wide = scene(*wide, entry("m", CAN, rest(CAN, [0.9, 0])))
    assert ok(s, gt_wide, "m", rest(CAN, [0.095, 0.0]))  # allowed 0.25 * 0.4 = 0.1
    assert not ok(s, gt_wide, "m", rest(CAN, [0.105, 0.0]))
    # a small ring: the centre would overlap the references
    small = [entry(f"r{i}", CAN, rest(CAN, 0.04 * np.array([np.cos(a), np.sin(a)]))) for i, a in enumerate(angles)]
    assert not ok(s, scene(*small, entry("m", CAN, rest(CAN, [0.9, 0]))), "m", rest(CAN, [0.0, 0.0]))
    with pytest.raises(TaskError):
        judge({"type": "centre_of", "references": ["r0", "r1"]}, gt, "m", rest(CAN, [0, 0]))


# ---------------------------------------------------------------------------- near / next to / away from
def test_near_and_next_to() -> None:
    gt = scene(entry("ref", BLOCK, rest(BLOCK, [0, 0])), entry("m", BLOCK, rest(BLOCK, [0.5, 0])))
    near, nxt = {"type": "near", "reference": "ref"}, {"type": "next_to", "reference": "ref"}
    gap9 = rest(BLOCK, [0.06 + 0.09, 0.0])
    assert ok(near, gt, "m", gap9) and not ok(nxt, gt, "m", gap9)
    gap7 = rest(BLOCK, [0.0, -(0.06 + 0.07)])
    assert ok(near, gt, "m", gap7) and ok(nxt, gt, "m", gap7)
    assert not ok(near, gt, "m", rest(BLOCK, [0.06 + 0.11, 0.0]))  # 11 cm away
    assert not ok(near, gt, "m", rest(BLOCK, [0.03, 0.0]))  # overlapping
    assert not ok(near, gt, "m", rest(BLOCK, [0.0, 0.0], surface=0.06))  # stacked on it
    assert not ok(nxt, gt, "m", rest(BLOCK, [0.1, 0.0], surface=0.05))  # floating
    assert ok({**nxt, "max_distance": 0.1}, gt, "m", gap9)


def test_away_from() -> None:
    gt = scene(entry("ref", BLOCK, rest(BLOCK, [0, 0])), entry("m", CAN, rest(CAN, [0.1, 0])))
    s = {"type": "away_from", "reference": "ref"}
    assert ok(s, gt, "m", rest(CAN, [0.03 + 0.26, 0.0]))
    assert ok(s, gt, "m", rest(CAN, [0.0, -(0.03 + 0.251)]))
    assert not ok(s, gt, "m", rest(CAN, [0.03 + 0.24, 0.0]))  # 24 cm from its footprint
    assert not ok(s, gt, "m", rest(CAN, [0.03 + 0.3, 0.0], surface=0.05))  # floating
    assert ok({**s, "min_distance": 0.1}, gt, "m", rest(CAN, [0.03 + 0.11, 0.0]))


# ---------------------------------------------------------------------------- offset / displaced
def test_offset() -> None:
    gt = scene(entry("ref", BLOCK, rest(BLOCK, [0, 0])), entry("m", BLOCK, rest(BLOCK, [0.5, 0])))
    s = {"type": "offset", "reference": "ref", "direction": "left", "distance": 0.10}
    assert ok(s, gt, "m", rest(BLOCK, [0.0, 0.16]))  # 10 cm gap toward +y
    assert ok(s, gt, "m", rest(BLOCK, [0.0, 0.16 + 0.029]))
    assert not ok(s, gt, "m", rest(BLOCK, [0.0, 0.16 + 0.031]))  # 13.1 cm gap
    assert not ok(s, gt, "m", rest(BLOCK, [0.0, -0.16]))  # the right, not the left
    assert ok(s, gt, "m", rest(BLOCK, [0.079, 0.16]))  # within 5 cm + half the reference's 6 cm
    assert not ok(s, gt, "m", rest(BLOCK, [0.081, 0.16]))
    assert not ok(s, gt, "m", rest(BLOCK, [0.0, 0.16], surface=0.05))  # floating
    behind = {**s, "direction": "behind", "distance": 0.05}
    assert ok(behind, gt, "m", rest(BLOCK, [0.11, 0.0])) and not ok(behind, gt, "m", rest(BLOCK, [-0.11, 0.0]))
    with pytest.raises(TaskError):
        judge({**s, "direction": "north"}, gt, "m", rest(BLOCK, [0.0, 0.16]))
    with pytest.raises(TaskError):
        judge({k: v for k, v in s.items() if k != "distance"}, gt, "m", rest(BLOCK, [0.0, 0.16]))


def test_displaced() -> None:
    start = rest(MUG, [0.1, 0.05])
    gt = scene(entry("m", MUG, start))
    s = {"type": "displaced", "direction": "front", "distance": 0.1, "start": start.tolist()}
    assert ok(s, gt, "m", start + [-0.1, 0, 0])
    assert ok(s, gt, "m", start + [-0.1, 0.029, 0])
    assert not ok(s, gt, "m", start + [-0.1, 0.031, 0])
    assert not ok(s, gt, "m", start + [0.1, 0, 0])  # moved behind instead
    assert not ok(s, gt, "m", start)  # not moved
    assert not ok(s, gt, "m", start + [-0.1, 0, 0.05])  # floating
    explicit = {**s, "start_bottom": 0.0}
    assert ok(explicit, gt, "m", start + [-0.1, 0, 0])
    assert not ok({**s, "start_bottom": 0.1}, gt, "m", start + [-0.1, 0, 0])  # it started on a 10 cm surface
    with pytest.raises(TaskError):
        judge({**s, "start": [0.1, 0.2]}, gt, "m", start)
    with pytest.raises(TaskError):
        judge({k: v for k, v in s.items() if k != "start"}, gt, "m", start)


# ---------------------------------------------------------------------------- supports
def shelf_gt(*extra: dict) -> dict:
    return scene(entry("shelf", SHELF, [0.2, 0.0, 0.2]), *extra)


def test_shelf_levels_unchanged() -> None:
    """The values support_levels gave before it read the catalogue's levels."""
    levels = support_levels(entry("shelf", SHELF, [0.2, 0.0, 0.2]))
    assert [z for z, _ in levels] == pytest.approx([0.02, 0.22])
    for _, poly in levels:
        np.testing.assert_allclose(poly.bounds, [0.1, -0.28, 0.3, 0.28], atol=1e-9)
        assert poly.area == pytest.approx(0.2 * 0.56)


def test_generic_catalogue_levels(monkeypatch) -> None:
    """A kind with catalogue levels: rectangles in the object's frame, heights above its base, placed by its pose."""
    kind = dataclasses.replace(catalogue.kind("block"), levels=lambda s: [(0.02, (-0.03, -0.01, 0.02, 0.01))])
    monkeypatch.setitem(catalogue.KINDS, "block", kind)
    q = quat("z", 90)
    o = entry("stand", BLOCK, [0.5, 0.1, 0.3], q)
    [(z, poly)] = support_levels(o)
    assert z == pytest.approx(0.3 - 0.052 / 2 + 0.02)
    np.testing.assert_allclose(poly.bounds, [0.5 - 0.01, 0.1 - 0.03, 0.5 + 0.01, 0.1 + 0.02], atol=1e-9)


def test_container_interior_from_catalogue(monkeypatch) -> None:
    assert container_interior(entry("bowl", BOWL, rest(BOWL, [0, 0]))) == ("round", pytest.approx((0.084,)))
    box = {"type": "metal_box", "extents": [0.14, 0.12, 0.06]}
    assert container_interior(entry("box", box, rest(box, [0, 0]))) == ("rect", pytest.approx((0.065, 0.055)))
    # kinds without a catalogue interior keep the fallback
    assert container_interior(entry("mug", MUG, rest(MUG, [0, 0]))) == ("round", pytest.approx((0.036,)))
    kind = dataclasses.replace(catalogue.kind("mug"), interior=lambda s: ("round", (0.03,)))
    monkeypatch.setitem(catalogue.KINDS, "mug", kind)
    assert container_interior(entry("mug", MUG, rest(MUG, [0, 0]))) == ("round", (0.03,))


def test_on_support_levels() -> None:
    gt = shelf_gt(entry("m", CAN, rest(CAN, [-0.3, 0])))
    top = {"type": "on_support", "support": "shelf", "level": 1}
    on_upper = rest(CAN, [0.2, 0.1], surface=0.22)
    assert ok(top, gt, "m", on_upper)
    assert ok({**top, "level": -1}, gt, "m", on_upper)
    assert ok({"type": "on_support", "support": "shelf"}, gt, "m", on_upper)  # any level
    assert not ok({**top, "level": 0}, gt, "m", on_upper)  # wrong level
    assert ok({**top, "level": 0}, gt, "m", rest(CAN, [0.2, 0.1], surface=0.02))
    assert not ok(top, gt, "m", rest(CAN, [0.2, 0.1], surface=0.27))  # floating 5 cm above the level
    assert not ok(top, gt, "m", rest(CAN, [0.2, 0.29], surface=0.22))  # centre past the side panel
    assert not ok(top, gt, "m", rest(CAN, [-0.3, 0.0]))  # still on the table
    out = judge(top, gt, "m", on_upper)
    assert out.detail["level"] == 1 and out.detail["found_level"] == 1
    with pytest.raises(TaskError):
        judge({**top, "level": 2}, gt, "m", on_upper)
    with pytest.raises(TaskError):
        judge({**top, "level": "top"}, gt, "m", on_upper)


def test_on_support_table() -> None:
    s = {"type": "on_support", "support": "table"}
    gt = shelf_gt(entry("m", CAN, rest(CAN, [0.2, 0.1], surface=0.02)))
    assert ok(s, gt, "m", rest(CAN, [-0.2, 0.0]))
    assert ok({**s, "level": 3}, gt, "m", rest(CAN, [-0.2, 0.0]))  # level ignored
    assert not ok(s, gt, "m", rest(CAN, [-0.2, 0.0], surface=0.05))  # floating
    assert not ok(s, gt, "m", rest(CAN, [0.2, 0.1], surface=0.0))  # inside the shelf's footprint
    assert not ok(s, gt, "m", rest(CAN, [0.2, 0.1], surface=0.02))  # on the shelf
    # objects tagged furniture count too
    gt2 = scene(entry("stool", COOKIES, rest(COOKIES, [0, 0]), tags=["furniture"]),
                entry("m", CAN, rest(CAN, [0.3, 0])))
    assert not ok(s, gt2, "m", rest(CAN, [0.0, 0.0]))
    assert ok(s, gt2, "m", rest(CAN, [0.2, 0.0]))


# ---------------------------------------------------------------------------- orientation
def test_upright_upside_down_on_side() -> None:
    gt = scene(entry("m", CAN, rest(CAN, [0, 0])))
    up, down, side = {"type": "upright"}, {"type": "upside_down"}, {"type": "on_side"}
    assert ok(up, gt, "m", [0, 0, 0.055], UP)
    assert ok(up, gt, "m", [0, 0, 0.055], quat("x", 14.9))
    assert not ok(up, gt, "m", [0, 0, 0.055], quat("y", 15.1))
    assert not ok(up, gt, "m", [0, 0, 0.055], quat("x", 180))
    assert ok({**up, "max_tilt_deg": 20}, gt, "m", [0, 0, 0.055], quat("y", 18))
    assert ok(down, gt, "m", [0, 0, 0.055], quat("x", 180))
    assert ok(down, gt, "m", [0, 0, 0.055], quat("x", 166))
    assert not ok(down, gt, "m", [0, 0, 0.055], quat("x", 160))
    assert not ok(down, gt, "m", [0, 0, 0.055], UP)
    assert ok(side, gt, "m", [0, 0, 0.03], quat("x", 90))
    assert ok(side, gt, "m", [0, 0, 0.03], quat("y", -100))
    assert not ok(side, gt, "m", [0, 0, 0.03], quat("y", 60))
    assert not ok(side, gt, "m", [0, 0, 0.055], UP)
    with pytest.raises(TaskError):
        judge({**up, "max_tilt_deg": -1}, gt, "m", [0, 0, 0.055])


def test_flat() -> None:
    gt = scene(entry("m", BOOK, rest(BOOK, [0, 0])))  # standing: its thinnest axis (x) is horizontal
    s = {"type": "flat"}
    assert not ok(s, gt, "m", rest(BOOK, [0, 0]))
    assert ok(s, gt, "m", [0, 0, 0.015], quat("y", 90))
    assert ok(s, gt, "m", [0, 0, 0.015], quat("y", -90))  # either way up
    assert ok(s, gt, "m", [0, 0, 0.015], quat("y", 80))
    assert not ok(s, gt, "m", [0, 0, 0.015], quat("y", 70))
    assert not ok(s, gt, "m", [0, 0, 0.015], quat("x", 90))  # on its spine: a thick axis vertical


def test_facing() -> None:
    gt = scene(entry("m", MUG, rest(MUG, [0, 0])))
    handle = {"type": "facing", "part": "handle", "direction": "behind"}
    assert ok(handle, gt, "m", rest(MUG, [0, 0]))  # the handle points along local +x = behind
    assert ok(handle, gt, "m", rest(MUG, [0, 0], quat("z", 29)), quat("z", 29))
    assert not ok(handle, gt, "m", rest(MUG, [0, 0], quat("z", 31)), quat("z", 31))
    yaw90 = quat("z", 90)
    assert ok({**handle, "direction": "left"}, gt, "m", rest(MUG, [0, 0], yaw90), yaw90)
    assert not ok(handle, gt, "m", rest(MUG, [0, 0], yaw90), yaw90)
    assert not ok({**handle, "direction": "right"}, gt, "m", rest(MUG, [0, 0], yaw90), yaw90)
    handle_up = quat("y", -90)  # local +x to world +z: no horizontal direction
    assert not ok(handle, gt, "m", rest(MUG, [0, 0], handle_up), handle_up)
    assert ok({**handle, "direction": "up"}, gt, "m", rest(MUG, [0, 0], handle_up), handle_up)
    opening = {"type": "facing", "part": "opening", "direction": "up"}
    assert ok(opening, gt, "m", rest(MUG, [0, 0]))
    assert not ok({**opening, "direction": "down"}, gt, "m", rest(MUG, [0, 0]))
    flip = quat("x", 180)
    assert ok({**opening, "direction": "down"}, gt, "m", rest(MUG, [0, 0], flip), flip)
    on_side = quat("y", 90)  # opening (local +z) toward world +x
    assert ok({**opening, "direction": "behind"}, gt, "m", rest(MUG, [0, 0], on_side), on_side)
    assert not ok({**opening, "direction": "front"}, gt, "m", rest(MUG, [0, 0], on_side), on_side)
    with pytest.raises(TaskError):
        judge({**handle, "part": "spout"}, gt, "m", rest(MUG, [0, 0]))
    with pytest.raises(TaskError):
        judge({**handle, "direction": "sideways"}, gt, "m", rest(MUG, [0, 0]))


# ---------------------------------------------------------------------------- conjunction
def test_all() -> None:
    gt = scene(entry("ref", CAN, rest(CAN, [0, 0])), entry("m", MUG, rest(MUG, [0.4, 0])))
    s = {"type": "all", "predicates": [{"type": "left_of", "reference": "ref"}, {"type": "upright"},
                                       {"type": "facing", "part": "handle", "direction": "behind"}]}
    pos = rest(MUG, [0.0, 0.14])
    out = judge(s, gt, "m", pos)
    assert out.success and set(out.detail) == {"0:left_of", "1:upright", "2:facing"}
    assert out.detail["0:left_of"]["success"] and "gap" in out.detail["0:left_of"]
    flip = quat("x", 180)
    out = judge(s, gt, "m", rest(MUG, [0.0, 0.14], flip), flip)  # left of it, but upside down
    assert not out.success and out.detail["0:left_of"]["success"] and not out.detail["1:upright"]["success"]
    assert not ok(s, gt, "m", rest(MUG, [0.0, -0.14]))  # upright, but on the right
    nested = {"type": "all", "predicates": [s, {"type": "near", "reference": "ref"}]}
    assert ok(nested, gt, "m", pos)
    with pytest.raises(TaskError, match="unknown type"):
        judge({"type": "all", "predicates": [{"type": "levitating"}]}, gt, "m", pos)
    with pytest.raises(TaskError, match="no parameter"):
        judge({"type": "all", "predicates": [{"type": "upright", "reference": "ref"}]}, gt, "m", pos)
    with pytest.raises(TaskError):
        judge({"type": "all", "predicates": []}, gt, "m", pos)


# ---------------------------------------------------------------------------- extend a line
def test_extend_line() -> None:
    row = [entry(f"c{i}", CAN, rest(CAN, [0.1 + 0.07 * i, 0.05]), tags=["row"]) for i in range(3)]
    gt = scene(*row, entry("m", CAN, rest(CAN, [0.0, -0.3]), tags=["row"]))
    s = {"type": "extend_line", "tag": "row"}
    assert ok(s, gt, "m", rest(CAN, [0.31, 0.05]))  # one spacing past the last
    assert ok(s, gt, "m", rest(CAN, [0.03, 0.05]))  # or past the first
    assert ok(s, gt, "m", rest(CAN, [0.24 + 0.07 * 1.49, 0.05]))
    assert not ok(s, gt, "m", rest(CAN, [0.24 + 0.07 * 1.51, 0.05]))  # too far past the end
    assert not ok(s, gt, "m", rest(CAN, [0.24 + 0.07 * 0.49, 0.05]))  # too close (overlapping the last)
    assert not ok(s, gt, "m", rest(CAN, [0.31, 0.05 + 0.021]))  # off the line
    assert not ok(s, gt, "m", rest(CAN, [0.135, 0.05]))  # inside the row
    assert not ok(s, gt, "m", rest(CAN, [0.31, 0.05], surface=0.05))  # floating
    bent = [*row[:2], entry("c2", CAN, rest(CAN, [0.24, 0.12]), tags=["row"])]
    with pytest.raises(TaskError, match="do not form a line"):
        judge(s, scene(*bent, entry("m", CAN, rest(CAN, [0.0, -0.3]))), "m", rest(CAN, [0.31, 0.05]))
    with pytest.raises(TaskError):
        judge({**s, "tag": "nothing"}, gt, "m", rest(CAN, [0.31, 0.05]))


# ---------------------------------------------------------------------------- pattern templates
TEMPLATES = [
    ({"kind": "line", "n": 5, "spacing": 0.05}, 5, 2),
    ({"kind": "triangle", "side": 4, "spacing": 0.045}, 10, 4),
    ({"kind": "square_outline", "side": 4, "spacing": 0.05}, 12, 0),
    ({"kind": "grid", "rows": 3, "cols": 4, "spacing": 0.04}, 12, 5),
    ({"kind": "grid", "rows": 3, "cols": 3, "spacing": [0.05, 0.07]}, 9, 8),
    ({"kind": "circle", "n": 8, "radius": 0.12}, 8, 3),
]


@pytest.mark.parametrize("template,count,removed", TEMPLATES)
def test_new_templates_gap(template: dict, count: int, removed: int) -> None:
    pts = pattern_template(template)
    assert pts.shape == (count, 2) and len(np.unique(np.round(pts, 9), axis=0)) == count
    rng = np.random.default_rng(count + removed)
    for _ in range(3):
        th = rng.uniform(-np.pi, np.pi)
        R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        world = pts @ R.T + rng.uniform(-0.3, 0.3, 2)
        obs = rng.permutation(np.delete(world, removed, axis=0))
        gaps = lattice_gaps(obs, pts)
        assert gaps.shape == (1, 2)
        np.testing.assert_allclose(gaps[0], world[removed], atol=1e-6)
    # a complete pattern has no gap; a foreign point does not fit
    assert len(lattice_gaps(world, pts)) == 0
    with pytest.raises(TaskError):
        lattice_gaps(np.vstack([obs[1:], obs[0] + [0.013, 0.017]]), pts)


def test_template_geometry() -> None:
    line = pattern_template({"kind": "line", "n": 4, "spacing": 0.1})
    np.testing.assert_allclose(np.diff(line[:, 0]), 0.1) and np.testing.assert_allclose(line[:, 1], 0)
    tri = pattern_template({"kind": "triangle", "side": 3, "spacing": 0.05})
    d = np.linalg.norm(tri[:, None] - tri[None], axis=-1)
    assert np.isclose(d[d > 1e-9].min(), 0.05) and np.sum(np.isclose(d, 0.05)) == 2 * 9  # 9 unit edges
    sq = pattern_template({"kind": "square_outline", "side": 3, "spacing": 0.05})
    assert len(sq) == 8 and not any(np.allclose(p, [0.05, 0.05]) for p in sq)  # no centre point
    grid = pattern_template({"kind": "grid", "rows": 2, "cols": 3, "spacing": [0.05, 0.08]})
    np.testing.assert_allclose(np.ptp(grid, axis=0), [0.1, 0.08])
    circ = pattern_template({"kind": "circle", "n": 6, "radius": 0.1})
    np.testing.assert_allclose(np.linalg.norm(circ, axis=1), 0.1)


@pytest.mark.parametrize("template", [
    {"kind": "line", "n": 2}, {"kind": "line", "n": 4.5}, {"kind": "triangle", "side": 1},
    {"kind": "square_outline", "side": 3, "spacing": -0.1}, {"kind": "grid", "rows": 1, "cols": 2},
    {"kind": "grid", "rows": 2, "cols": 2, "spacing": [0.1, 0.1, 0.1]}, {"kind": "circle", "n": 6, "radius": "big"},
    {"kind": "hexagon"},
])
def test_bad_templates(template: dict) -> None:
    with pytest.raises(TaskError):
        pattern_template(template)


def test_pattern_gap_region_with_new_template() -> None:
    tpl = {"kind": "grid", "rows": 2, "cols": 3, "spacing": 0.08}
    pts = pattern_template(tpl) + [0.1, -0.1]
    members = [entry(f"b{i}", CAN, rest(CAN, p), tags=["grid"]) for i, p in enumerate(pts) if i != 4]
    gt = scene(*members, entry("m", CAN, rest(CAN, [-0.3, 0])))
    s = {"type": "pattern_gap", "tag": "grid", "template": tpl}
    assert ok(s, gt, "m", rest(CAN, pts[4]))
    assert not ok(s, gt, "m", rest(CAN, pts[4] + [0.03, 0]))
    assert not ok(s, gt, "m", rest(CAN, pts[4], surface=0.05))
