"""Object-level clean-up (perception/fragments.py) on a ray-cast scene: a bowl seen from above at 45 degrees,
a tall can standing in it, a short can standing in it, and a can standing behind it, touching it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dream2real.perception.fragments import refine_objects
from dream2real.perception.geometry import find_support, make_view
from dream2real.perception.segment import foreground
from dream2real.scan.camera import Intrinsics

R_OUT, R_IN = 0.08, 0.074  # hemispherical bowl: centre of the sphere at rim height, resting on the table
TALL = ((0.0, 0.0), 0.022, 0.006, 0.13)  # (centre, radius, bottom, top) of a can standing in the bowl
SHORT = ((0.03, 0.02), 0.015, 0.03, 0.06)
BEHIND = ((0.0, 0.112), 0.03, 0.0, 0.07)


def _sphere(c: np.ndarray, r: float, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both ray parameters (nan: miss) of rays o + t d against a sphere."""
    oc = o - c
    a = np.sum(d * d, -1)
    b = 2 * np.sum(d * oc, -1)
    disc = b * b - 4 * a * (oc @ oc - r * r)
    s = np.sqrt(np.where(disc >= 0, disc, np.nan))
    return (-b - s) / (2 * a), (-b + s) / (2 * a)


def _cylinder(can, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest hit (t, normal) of rays on a closed vertical cylinder."""
    (cx, cy), r, z0, z1 = can
    ox, oy = o[0] - cx, o[1] - cy
    a = d[..., 0] ** 2 + d[..., 1] ** 2
    b = 2 * (ox * d[..., 0] + oy * d[..., 1])
    disc = b * b - 4 * a * (ox * ox + oy * oy - r * r)
    t_side = (-b - np.sqrt(np.where(disc >= 0, disc, np.nan))) / (2 * a)
    z = o[2] + t_side * d[..., 2]
    t_side = np.where((z >= z0) & (z <= z1), t_side, np.nan)
    t_top = (z1 - o[2]) / d[..., 2]
    p = o + t_top[..., None] * d
    t_top = np.where((p[..., 0] - cx) ** 2 + (p[..., 1] - cy) ** 2 <= r * r, t_top, np.nan)
    p = o + t_side[..., None] * d
    n_side = np.stack([p[..., 0] - cx, p[..., 1] - cy, np.zeros_like(t_side)], -1) / r
    use_top = np.nan_to_num(t_top, nan=np.inf) < np.nan_to_num(t_side, nan=np.inf)
    t = np.where(use_top, t_top, t_side)
    n = np.where(use_top[..., None], np.array([0.0, 0.0, 1.0]), n_side)
    return t, n


def _scene(cans):
    """Depth (camera z, OpenCV axes at the origin), rgb and a per-pixel surface id: 1 bowl outside and rim,
    2 bowl inside, 3.. the cans in order; 0 table."""
    intr = Intrinsics.from_fov(320, 240, 40.0)
    eye = np.array([0.0, -0.4, 0.4])
    f = -eye / np.linalg.norm(eye)
    right = np.cross(f, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(f, right)
    R = np.stack([right, down, f], 1)  # camera -> table axes
    vs, us = np.mgrid[0:240, 0:320].astype(np.float64)
    d = np.stack([(us - intr.cx) / intr.fx, (vs - intr.cy) / intr.fy, np.ones_like(us)], -1) @ R.T
    cands = [(-eye[2] / d[..., 2], 0)]  # the table, z = 0 (t is the camera z-depth: d has unit camera z)
    c = np.array([0.0, 0.0, R_OUT])
    t_out, _ = _sphere(c, R_OUT, eye, d)
    _, t_in = _sphere(c, R_IN, eye, d)
    below = lambda t: np.where(eye[2] + t * d[..., 2] <= R_OUT, t, np.nan)  # noqa: E731  the lower hemisphere
    cands += [(below(t_out), 1), (below(t_in), 2)]
    t_rim = (R_OUT - eye[2]) / d[..., 2]
    p = eye + t_rim[..., None] * d
    rr = np.hypot(p[..., 0], p[..., 1])
    cands.append((np.where((rr >= R_IN) & (rr <= R_OUT), t_rim, np.nan), 1))
    for k, can in enumerate(cans):
        cands.append((_cylinder(can, eye, d)[0], 3 + k))
    ts = np.stack([np.nan_to_num(t, nan=np.inf) for t, _ in cands])
    ts[ts <= 0] = np.inf
    best = ts.argmin(0)
    depth = ts.min(0).astype(np.float32)
    ids = np.array([i for _, i in cands])[best]
    palette = np.array([(120, 90, 60), (40, 140, 140), (40, 140, 140), (200, 40, 40), (230, 200, 40), (40, 60, 200)])
    return palette[ids].astype(np.uint8), depth, ids, intr


@pytest.fixture(scope="module")
def bowl_scene():
    rgb, depth, ids, intr = _scene([TALL, SHORT, BEHIND])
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
