"""Support levels found from fused points: a shelf's boards (covered) and its top, a box's lid, none for a ball."""

from __future__ import annotations

import numpy as np
import trimesh

from dream2real.perception.supports import mark_covered, support_levels
from tests.imagination.conftest import make_object


def shelf_mesh(levels=(0.0, 0.2, 0.4), depth=0.2, width=0.6, board=0.02) -> trimesh.Trimesh:
    parts = [trimesh.creation.box([depth, width, board]).apply_translation([0, 0, z + board / 2]) for z in levels]
    for sy in (-1, 1):  # side panels
        parts.append(trimesh.creation.box([depth, board, levels[-1] + board])
                     .apply_translation([0, sy * (width - board) / 2, (levels[-1] + board) / 2]))
    return trimesh.util.concatenate(parts)


def test_shelf_boards_and_top():
    o = make_object(1, "shelf", shelf_mesh(), [0.5, 0.3, 0.1], n=40000)
    levels = mark_covered(support_levels(o.points, o.normals))
    assert [round(lv.z, 2) for lv in levels] == [0.02, 0.22, 0.42]
    assert [lv.covered for lv in levels] == [True, True, False]  # the unit's top has nothing above it
    lo, hi = levels[1].hull.min(0), levels[1].hull.max(0)
    assert hi[0] - lo[0] > 0.15 and hi[1] - lo[1] > 0.5
    assert all(lv.contains(np.array([[0.0, 0.0]]))[0] for lv in levels)
    assert not levels[0].contains(np.array([[0.5, 0.0]]))[0]


def test_small_and_round_things_offer_no_shelf():
    box = make_object(2, "box", trimesh.creation.box([0.2, 0.15, 0.1]).apply_translation([0, 0, 0.05]), [1, 0, 0],
                      n=8000)
    levels = support_levels(box.points, box.normals)
    assert len(levels) == 1 and abs(levels[0].z - 0.1) < 0.005 and not mark_covered(levels)[0].covered
    ball = make_object(3, "ball", trimesh.creation.icosphere(3, 0.03).apply_translation([0, 0, 0.03]), [1, 0, 0])
    assert support_levels(ball.points, ball.normals) == []


def test_a_piece_of_furniture_stands_for_the_whole_unit():
    """A shelf mostly in the background, with one piece of it an object (a board's edge on the middle board):
    the piece's own levels are those under it; as furniture it has every board of the unit and its top."""
    from pathlib import Path

    from dream2real.perception.model import SceneModel
    from dream2real.perception.supports import furniture_levels, scene_levels
    from dream2real.scan.camera import Intrinsics

    table = trimesh.creation.box([0.8, 0.8, 0.02]).apply_translation([0, 0, -0.01])
    shelf = shelf_mesh(levels=(0.0, 0.2, 0.4, 0.6)).apply_translation([0.25, 0.0, 0.0])
    support = make_object(0, "support", trimesh.util.concatenate([table, shelf]), [0.6, 0.6, 0.6], n=120000,
                          voxel=0.006)
    piece = make_object(1, "shelf", trimesh.creation.box([0.03, 0.1, 0.01]).apply_translation([0.17, 0.0, 0.225]),
                        [0.5, 0.4, 0.3], n=600)
    cup = make_object(2, "cup", trimesh.creation.cylinder(0.03, 0.08).apply_translation([-0.2, 0.0, 0.04]),
                      [0.9, 0.1, 0.1])
    model = SceneModel(Path("."), Intrinsics.from_fov(320, 240, 60.0), np.eye(4)[None], [piece, cup], support,
                       np.zeros((1, 240, 320), np.uint8), np.array([0.0, 0.0, 1.0, 0.0]))
    own = [round(lv.z, 2) for lv in scene_levels(model)[1]]
    unit = furniture_levels(model)
    assert own == [0.02, 0.22]  # what is under the piece
    assert [round(lv.z, 2) for lv in unit[1]] == [0.02, 0.22, 0.42, 0.62]
    assert [lv.covered for lv in unit[1]] == [True, True, True, False]
    assert unit[2] == scene_levels(model)[2] == []  # a cup on the table is no furniture
    summary = {s["id"]: s for s in model.summaries()}
    assert len(summary[1]["furniture_levels"]) == 4 and "furniture_levels" not in summary[2]


def test_an_object_on_a_shelf_board_is_solid_from_the_board_up_only():
    from dream2real.perception.fusion import rest_height
    from dream2real.perception.geometry import Support, SupportSurface

    hull = np.array([[0.0, 0.0], [0.3, 0.0], [0.3, 0.2], [0.0, 0.2]])
    support = Support(np.array([0.0, 0.0, 1.0, 0.0]), 0.002, 0.0005, np.eye(3)[:2], hull * 3 - 0.3,
                      [SupportSurface(0.05, hull, 0.06)])
    rng = np.random.default_rng(0)
    tomato = rng.normal([0.15, 0.1, 0.08], 0.02, (500, 3)).astype(np.float32)
    tomato[:, 2] = np.clip(tomato[:, 2], 0.052, None)  # seen from above: its points stop at the board
    assert rest_height(tomato, support) == 0.05
    # the same thing on the table beside the furniture, or on the table under the board
    assert rest_height(tomato - np.array([0.4, 0.0, 0.0], np.float32), support) == 0.0
    assert rest_height(tomato - np.array([0.0, 0.0, 0.05], np.float32), support) == 0.0
    assert rest_height(tomato, Support(support.plane, 0.002, 0.0005, support.basis, support.hull)) == 0.0


def test_an_object_standing_on_another_is_solid_down_to_its_top_only():
    """A can on a tin, seen from one view: carving fills the can's solid down past the tin's lid, which the can
    hides; its solid is cut at the lid. A can on the table beside the tin, and the tin, keep their solids."""
    from dream2real.perception.fusion import stand_on_objects
    from dream2real.perception.geometry import Support
    from dream2real.perception.model import solid_points

    support = Support(np.array([0.0, 0.0, 1.0, 0.0]), 0.002, 0.0005, np.eye(3)[:2],
                      np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]))
    tin = make_object(1, "tin", trimesh.creation.box([0.1, 0.07, 0.085]).apply_translation([0, 0, 0.0425]),
                      [0.2, 0.2, 0.6], n=6000)
    # the can's solid reaches down to 3 cm, inside the tin; what is seen of it starts above the lid
    on = make_object(2, "can", trimesh.creation.cylinder(0.033, 0.16).apply_translation([0, 0, 0.11]),
                     [0.9, 0.9, 0.9], n=6000)
    seen = on.points[:, 2] >= 0.095
    on.points, on.colors, on.normals = on.points[seen], on.colors[seen], on.normals[seen]
    beside = make_object(3, "can", trimesh.creation.cylinder(0.033, 0.1).apply_translation([0.2, 0, 0.05]),
                         [0.9, 0.1, 0.1], n=6000)
    before = {o.id: o.sdf.values.copy() for o in (tin, beside)}
    stand_on_objects([tin, on, beside], support)
    assert abs(float(solid_points(on)[:, 2].min()) - 0.085) < 0.004
    assert float(on.sdf.query(np.array([[0.0, 0.0, 0.05]]))[0]) > 0.02  # inside the tin: not the can's
    assert float(on.sdf.query(np.array([[0.0, 0.0, 0.14]]))[0]) < 0  # the can itself still solid
    for o in (tin, beside):
        assert np.array_equal(o.sdf.values, before[o.id])
