"""Object-level clean-up (perception/fragments.py) on ray-cast scenes: a bowl seen from above at 45 degrees,
a tall can standing in it, a short can standing in it, and a can standing behind it, touching it; a can
standing on a tin, a bottle with a cap, a body overhanging its base."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dream2real.perception.fragments import refine_objects
from dream2real.perception.geometry import find_support, make_view
from dream2real.perception.segment import foreground
from dream2real.scan.camera import Intrinsics
from tests.perception.conftest import BEHIND, SHORT, TALL, _cylinder, bowl_frame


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


def _box(lo, hi, o: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Nearest ray parameter (nan: miss) of rays o + t d on an axis-aligned box (slab test)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t0, t1 = (np.asarray(lo) - o) / d, (np.asarray(hi) - o) / d
    near = np.nanmax(np.minimum(t0, t1), -1)
    far = np.nanmin(np.maximum(t0, t1), -1)
    return np.where((near <= far) & (far > 0), near, np.nan)


def _stack_frame(parts):
    """A ray-cast one-frame capture (exact depth, the camera 45 degrees above the table, 0.57 m from its
    origin, as :func:`bowl_frame`) of ``parts``: ("box", lo, hi) or ("can", (centre, radius, bottom, top)),
    all one colour (no colour change where they meet). Returns rgb, depth, a per-pixel part id (0 table,
    1.. the parts in order) and the intrinsics."""
    intr = Intrinsics.from_fov(320, 240, 40.0)
    eye = np.array([0.0, -0.4, 0.4])
    f = -eye / np.linalg.norm(eye)
    right = np.cross(f, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    R = np.stack([right, np.cross(f, right), f], 1)
    vs, us = np.mgrid[0:240, 0:320].astype(np.float64)
    d = np.stack([(us - intr.cx) / intr.fx, (vs - intr.cy) / intr.fy, np.ones_like(us)], -1) @ R.T
    ts = [-eye[2] / d[..., 2]]
    for kind, *p in parts:
        ts.append(_box(p[0], p[1], eye, d) if kind == "box" else _cylinder(p[0], eye, d)[0])
    ts = np.stack([np.nan_to_num(t, nan=np.inf) for t in ts])
    ids = ts.argmin(0)
    rgb = np.where(ids[..., None] > 0, np.array([200, 120, 40]), np.array([120, 90, 60])).astype(np.uint8)
    return rgb, ts.min(0).astype(np.float32), ids, intr


def _refine_one_segment(parts):
    """refine_objects on the foreground of ``parts`` given as one segment (links found no cut)."""
    rgb, depth, ids, intr = _stack_frame(parts)
    view = make_view(0, rgb, depth, np.eye(4), intr)
    sup = find_support(view, 0.004)
    lab = foreground(view, sup).astype(np.int32)
    out, groups = refine_objects(view, sup, lab, blurred=False)
    return out, groups, np.where(lab > 0, ids, 0)


def test_a_can_standing_on_a_tin_is_split_from_it():
    # a 10 x 8 x 7.5 cm tin, a can 6.6 cm across and 10 cm tall standing on its lid, seen as one segment
    tin = ("box", (-0.05, -0.04, 0.0), (0.05, 0.04, 0.075))
    can = ("can", ((0.01, 0.005), 0.033, 0.075, 0.175))
    out, groups, ids = _refine_one_segment([tin, can])
    assert groups == [[1], [1]]  # both pieces come from the one segment
    for part in (1, 2):  # each piece is one part (apart from the few pixels where they meet)
        piece = out == np.bincount(out[ids == part]).argmax()
        assert np.sum(piece & (ids == part)) / np.sum(piece | (ids == part)) > 0.85
    # the can is the piece above
    assert np.bincount(out[ids == 2]).argmax() == 2


def test_a_bottle_and_its_cap_and_a_body_overhanging_its_base_are_not_split():
    body = ("can", ((0.0, 0.0), 0.035, 0.0, 0.16))
    cap = ("can", ((0.0, 0.0), 0.014, 0.16, 0.21))  # a flat shoulder 16 cm up, a cap 5 cm tall on it
    # a drill-like block: a base 4 cm tall, its top seen in front of a body 10 cm tall that overhangs it by 9 cm
    base = ("box", (-0.03, -0.04, 0.0), (0.03, 0.03, 0.04))
    over = ("box", (-0.02, -0.01, 0.04), (0.12, 0.03, 0.14))
    for parts in ([body, cap], [base, over]):
        out, groups, _ = _refine_one_segment(parts)
        assert groups == [[1]] and out.max() == 1
