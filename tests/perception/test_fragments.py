"""Object-level clean-up (perception/fragments.py) on a ray-cast scene: a bowl seen from above at 45 degrees,
a tall can standing in it, a short can standing in it, and a can standing behind it, touching it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dream2real.perception.fragments import refine_objects
from dream2real.perception.geometry import find_support, make_view
from dream2real.perception.segment import foreground
from tests.perception.conftest import BEHIND, SHORT, TALL, bowl_frame


@pytest.fixture(scope="module")
def bowl_scene():
    rgb, depth, ids, intr, _ = bowl_frame([TALL, SHORT, BEHIND])
    view = make_view(0, rgb, depth, np.eye(4), intr)
    sup = find_support(view, 0.004)
    lab = np.where(foreground(view, sup), ids, 0).astype(np.int32)
    return view, sup, lab


def test_a_bowls_inside_and_outside_become_one_object_the_cans_stay_apart(bowl_scene):
    view, sup, lab = bowl_scene
    assert set(np.unique(lab)) == {0, 1, 2, 3, 4, 5}  # every surface is seen
    out, groups = refine_objects(view, sup, lab, blurred=False)
    assert sorted(map(sorted, groups)) == [[1, 2], [3], [4], [5]]
    assert out.max() == 4 and np.array_equal(out == 0, lab == 0)
    # the merged label covers exactly the bowl's two surfaces
    g = 1 + [sorted(x) for x in groups].index([1, 2])
    assert np.array_equal(out == g, (lab == 1) | (lab == 2))


def test_slivers_are_dropped_only_for_blurred_sensors(bowl_scene):
    view, sup, lab = bowl_scene
    lab = lab.copy()
    points = view.points.copy()
    # a 3-pixel band of raised table along the right edge of the can behind the bowl (where a real sensor
    # smears the can's silhouette into the table), 1 cm above the table
    ys, xs = np.nonzero(lab == 5)
    rows = np.unique(ys)
    for v in rows:
        u = xs[ys == v].max()
        cols = slice(u + 1, u + 4)
        if (lab[v, cols] == 0).all():
            lab[v, cols] = 6
            points[v, cols] += 0.01 * sup.plane[:3].astype(np.float32)
    assert (lab == 6).sum() >= 45
    view = dataclasses.replace(view, points=points)
    out, groups = refine_objects(view, sup, lab, blurred=True)
    assert [6] not in groups and (out[lab == 6] == 0).all()
    assert sorted(map(sorted, groups)) == [[1, 2], [3], [4], [5]]
    _, groups = refine_objects(view, sup, lab, blurred=False)
    assert [6] in groups


def test_one_view_of_a_bowl_leaves_its_hidden_inside_free(tmp_path):
    """Carving one view makes everything behind the bowl's near wall solid, its inside included; the open-
    container prior frees what lies within the inner wall seen, above the floor and below the rim."""
    from dream2real.perception import PerceptionConfig, build_scene_model
    from dream2real.scan.format import load_scan
    from tests.perception.conftest import R_IN, R_OUT, write_one_frame

    rgb, depth, _, intr, cam_to_table = bowl_frame([SHORT])
    model = build_scene_model(load_scan(write_one_frame(tmp_path / "s", rgb, depth, intr)),
                              PerceptionConfig(labels="basic", voxel_size=0.004))
    table_to_model = model.scan_to_model @ np.linalg.inv(cam_to_table)

    def to_model(p):
        p = np.asarray(p, float)
        return (p @ table_to_model[:3, :3].T + table_to_model[:3, 3]).astype(np.float32)

    bowl = min(model.objects, key=lambda o: np.linalg.norm(o.points.mean(0) - to_model([0, 0, 0.04])))
    assert float(np.max(bowl.size)) > 1.5 * R_OUT
    # hidden from the camera (its line of sight passes under the near rim), 1 cm inside the inner wall
    hidden = to_model([[0.0, -0.05, 0.04], [0.03, -0.045, 0.05]])
    assert (bowl.sdf.query(hidden) > 0).all()
    # the walls and the space under the floor stay solid; the far wall and the rim were seen
    solid = to_model([[0.0, 0.5 * (R_IN + R_OUT) * np.cos(0.3), R_OUT - 0.5 * (R_IN + R_OUT) * np.sin(0.3)]])
    assert (bowl.sdf.query(solid) < 0).all()
