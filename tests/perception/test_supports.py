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
