"""Whole objects across views: thin objects lying flat (cutlery, 3-4 mm above the table) are one object each;
a container's lining joins its walls."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.perception.conftest import perceive_scene, pixels_by_object

SCENE = {
    "name": "cutlery",
    "description": "a fork, a spoon and a knife lying flat beside a mug",
    "workspace": [-0.25, -0.25, 0.25, 0.25],
    "scan": {"center": [0.0, 0.0, 0.02], "radius": 0.6, "first_view": "top", "elevations_deg": [70, 50],
             "azimuth_center_deg": 180, "azimuth_span_deg": 140},
    "objects": [
        {"name": "fork", "description": "a black fork",
         "shape": {"type": "fork", "length": 0.18, "color": [0.2, 0.2, 0.22]},
         "position": [-0.1, -0.08], "orientation": [0, 0, 20], "tags": ["movable"]},
        {"name": "spoon", "description": "a blue spoon",
         "shape": {"type": "spoon", "length": 0.17, "color": [0.1, 0.3, 0.8]},
         "position": [0.02, 0.1], "orientation": [0, 0, -35], "tags": ["movable"]},
        {"name": "knife", "description": "a knife", "shape": {"type": "knife", "length": 0.21}, "position": [0.1, -0.1],
         "orientation": [0, 0, 80], "tags": ["movable"]},
        {"name": "mug", "description": "a red mug",
         "shape": {"type": "mug", "radius": 0.04, "height": 0.09, "color": [0.8, 0.2, 0.2]},
         "position": [0.15, 0.12], "tags": ["movable"]},
    ],
}


@pytest.fixture(scope="module")
def cutlery_model(tmp_path_factory):
    return perceive_scene(tmp_path_factory.mktemp("thin"), SCENE, views=6, seed=1)


def test_each_piece_of_cutlery_is_one_object(cutlery_model):
    from dream2real.scan.format import load_scan

    scan_dir, model = cutlery_model
    scan = load_scan(Path(scan_dir))
    gt = {o["name"]: int(o["id"]) for o in scan.ground_truth()["objects"]}
    assert len(model.objects) == 4, [o.description for o in model.objects]
    owners = {}
    for name, gid in gt.items():
        inter = pixels_by_object(scan, model, gid)
        assert inter.sum() > 0, f"the {name} is not found"
        owners[name] = int(inter.argmax())
        assert inter.max() >= 0.9 * inter.sum(), f"the {name} is split: {np.flatnonzero(inter).tolist()}"
    assert len(set(owners.values())) == 4, owners
    for name in ("fork", "spoon", "knife"):  # lying flat: a few mm tall, most of their length long
        o = model.object(owners[name])
        assert o.size[2] < 0.02 and max(o.size[:2]) > 0.12, (name, o.size)


def test_a_lining_that_absorbed_a_piece_still_joins_its_container():
    """merge_contained: a flat piece joins the lining first (it lies in the lining's footprint only), then the
    grown lining joins the container (the lining check reads the lining's points as they were measured)."""
    from dream2real.perception.associate import merge_contained
    from dream2real.perception.geometry import Support

    rng = np.random.default_rng(0)
    sup = Support(np.array([0.0, 0.0, 1.0, 0.0]), 0.002, 0.0005, np.array([[1.0, 0, 0], [0, 1.0, 0]]),
                  np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]))

    def shell(r, a0, a1, z0, z1, n):
        a, z = rng.uniform(a0, a1, n), rng.uniform(z0, z1, n)
        return np.c_[r * np.cos(a), r * np.sin(a), z].astype(np.float32)

    wall = shell(0.05, 0, 2 * np.pi, 0.0, 0.08, 3000)  # the container's outside
    tab = np.c_[rng.uniform(0.045, 0.07, 60), rng.uniform(-0.004, 0.004, 60), rng.uniform(0.03, 0.08, 60)]
    lining = np.concatenate([shell(0.045, 0, np.pi, 0.03, 0.08, 800), tab.astype(np.float32)])
    piece = np.c_[rng.uniform(0.058, 0.062, 20), rng.uniform(0.0, 0.003, 20), np.full(20, 0.05)].astype(np.float32)
    points = {1: wall, 2: lining, 3: piece}
    first, border = {1: 0, 2: 0, 3: 0}, {1: False, 2: False, 3: False}
    merge_contained(points, sup, first, border)
    assert list(points) == [1] and len(points[1]) == 3000 + 860 + 20


def test_a_foot_seen_apart_under_its_object_joins_it_and_things_beside_or_in_it_do_not():
    """join_feet: a translucent bottle read through above its foot: the foot, a small piece on the table under
    the bottle's surface, joins the bottle; a sweet beside the bottle, a sweet in a bowl against its wall (the
    bowl's floor under it) and a tin under a can (as large as the can) stay objects."""
    from dream2real.perception.associate import join_feet
    from dream2real.perception.geometry import Support

    rng = np.random.default_rng(0)
    sup = Support(np.array([0.0, 0.0, 1.0, 0.0]), 0.002, 0.0005, np.array([[1.0, 0, 0], [0, 1.0, 0]]),
                  np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]))

    def front(cx, r, z0, z1, n):  # the camera-facing half of a standing cylinder
        a, z = rng.uniform(np.pi, 2 * np.pi, n), rng.uniform(z0, z1, n)
        return np.c_[cx + r * np.cos(a), r * np.sin(a), z].astype(np.float32)

    def blob(c, r, n):
        return (np.asarray(c) + rng.uniform(-r, r, (n, 3))).astype(np.float32)

    bottle = front(0.0, 0.04, 0.055, 0.26, 2000)
    foot = front(0.0, 0.04, 0.005, 0.022, 1000)
    foot = foot[(foot[:, 0] > -0.01) & (foot[:, 0] < 0.02)][:80]  # a patch of it, right under the bottle
    beside = blob([0.09, -0.02, 0.012], 0.008, 80)
    bowl = np.concatenate([front(0.3, 0.07, 0.0, 0.06, 1500),
                           np.c_[rng.uniform(0.24, 0.36, 800), rng.uniform(-0.06, 0.06, 800),
                                 np.full(800, 0.008)].astype(np.float32)])
    sweet = blob([0.3, -0.058, 0.018], 0.008, 80)  # against the bowl's wall, which rises over it
    can = front(0.6, 0.033, 0.095, 0.19, 700)
    tin = np.concatenate([front(0.6, 0.05, 0.0, 0.085, 600),
                          np.c_[rng.uniform(0.56, 0.64, 200), rng.uniform(-0.05, -0.035, 200),
                                np.full(200, 0.085)].astype(np.float32)])
    points = {1: bottle, 2: foot, 3: beside, 4: bowl, 5: sweet, 6: can, 7: tin}
    first, border = dict.fromkeys(points, 0), dict.fromkeys(points, False)
    join_feet(points, sup, first, border)
    assert sorted(points) == [1, 3, 4, 5, 6, 7] and len(points[1]) == len(bottle) + len(foot)
