"""Thin parts the TSDF mesh cannot hold (a screwdriver's 6 mm shaft at 4 mm voxels) are kept as the object's
points, so its box and footprint have its whole length; surface no view agrees on is not added."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.perception.conftest import perceive_scene, pixels_by_object

LENGTH = 0.22
SCENE = {
    "name": "screwdriver",
    "description": "a screwdriver lying beside a box",
    "workspace": [-0.25, -0.25, 0.25, 0.25],
    "scan": {"center": [0.0, 0.0, 0.02], "radius": 0.7, "first_view": "front", "elevations_deg": [35, 55],
             "azimuth_center_deg": 180, "azimuth_span_deg": 160},
    "objects": [
        {"name": "screwdriver", "description": "a red screwdriver",
         "shape": {"type": "screwdriver", "length": LENGTH, "handle_radius": 0.015, "color": [0.8, 0.15, 0.1]},
         "position": [-0.05, 0.0], "orientation": [0, 0, 75], "tags": ["movable"]},
        {"name": "box", "description": "a blue box",
         "shape": {"type": "box", "extents": [0.08, 0.06, 0.07], "color": [0.1, 0.3, 0.8]},
         "position": [0.12, 0.1], "tags": ["movable"]},
    ],
}


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    return perceive_scene(tmp_path_factory.mktemp("thin_parts"), SCENE, views=8, seed=2)


def _owner(scan_dir: Path, model, name: str):
    from dream2real.scan.format import load_scan

    scan = load_scan(Path(scan_dir))
    gid = next(int(o["id"]) for o in scan.ground_truth()["objects"] if o["name"] == name)
    return model.object(int(pixels_by_object(scan, model, gid).argmax()))


def test_the_shaft_is_part_of_the_screwdriver(model):
    scan_dir, m = model
    o = _owner(scan_dir, m, "screwdriver")
    P = np.asarray(o.points, np.float64)[:, :2]
    axis = np.array([np.cos(np.deg2rad(75)), np.sin(np.deg2rad(75))])
    along = P @ axis
    assert along.max() - along.min() > 0.9 * LENGTH, (along.min(), along.max())
    # the mesh alone is shorter: the points beyond it are what the test is about
    M = np.asarray(o.mesh_vertices, np.float64)[:, :2] @ axis
    assert M.max() - M.min() < along.max() - along.min()
    # and the collision field has the shaft: its far end is inside or on the object's surface
    far = np.argmax(along) if along.max() - M.max() > M.min() - along.min() else np.argmin(along)
    tip = np.asarray(o.points, np.float64)[far]
    assert float(o.sdf.query(tip[None])[0]) < 0.004


def test_no_surface_beyond_the_objects(model):
    """Every point of each object lies within 1.5 cm of that object's true box (nothing from the table or the
    other object was added)."""
    from dream2real.scan.format import load_scan

    scan_dir, m = model
    gt = {o["name"]: o for o in load_scan(Path(scan_dir)).ground_truth()["objects"]}
    for name, half in (("screwdriver", LENGTH / 2), ("box", 0.05)):
        o = _owner(scan_dir, m, name)
        c = np.asarray(gt[name]["position"], float)[:2]
        d = np.linalg.norm(np.asarray(o.points, np.float64)[:, :2] - c, axis=1)
        assert d.max() < half + 0.015, (name, d.max())
