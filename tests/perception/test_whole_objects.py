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
