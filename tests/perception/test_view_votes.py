"""Objects the first view cuts apart are joined when the other views see them as one: a teddy bear's head,
cut from its body at the depth jump under its chin; objects that other views cut apart stay apart."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.perception.conftest import perceive_scene, pixels_by_object

SCENE = {
    "name": "bear",
    "description": "a teddy bear facing the first camera, a box beside it",
    "workspace": [-0.25, -0.25, 0.25, 0.25],
    "scan": {"center": [0.0, 0.0, 0.04], "radius": 0.6, "first_view": "front", "elevations_deg": [70, 45],
             "azimuth_center_deg": 180, "azimuth_span_deg": 160},
    "objects": [
        {"name": "teddy bear", "description": "a brown teddy bear",
         "shape": {"type": "teddy_bear", "height": 0.13, "color": [0.55, 0.35, 0.14], "seed": 82},
         "position": [0.0, 0.0], "orientation": [0, 0, 180], "tags": ["movable"]},
        {"name": "box", "description": "a blue box",
         "shape": {"type": "box", "extents": [0.08, 0.06, 0.07], "color": [0.1, 0.3, 0.8]},
         "position": [0.12, 0.12], "tags": ["movable"]},
    ],
}


@pytest.fixture(scope="module")
def bear_model(tmp_path_factory):
    return perceive_scene(tmp_path_factory.mktemp("bear"), SCENE, views=8, seed=1)


def test_the_bears_head_and_body_are_one_object(bear_model):
    from dream2real.scan.format import load_scan

    scan_dir, model = bear_model
    scan = load_scan(Path(scan_dir))
    owners = {}
    for o in scan.ground_truth()["objects"]:
        inter = pixels_by_object(scan, model, int(o["id"]))
        assert inter.max() >= 0.9 * inter.sum(), f"the {o['name']} is split: {np.flatnonzero(inter).tolist()}"
        owners[o["name"]] = int(inter.argmax())
    assert len(model.objects) == 2 and len(set(owners.values())) == 2, owners


def _blobs() -> dict[int, np.ndarray]:
    rng = np.random.default_rng(0)
    return {k: rng.normal(k, 0.01, (50, 3)).astype(np.float32) for k in (1, 2, 3, 4)}


def test_votes_join_only_what_more_views_join_than_cut():
    from dream2real.perception.associate import merge_by_votes

    points = _blobs()
    first_seen, border = {1: 0, 2: 3, 3: 0, 4: 5}, {1: False, 2: True, 3: False, 4: False}
    # 1-2: joined by 4 views, cut by 1 -> one object; 3-4: joined by 2, cut by 3 -> two; 1-3: a single view
    merge_by_votes(points, {(1, 2): [4, 1], (3, 4): [2, 3], (1, 3): [1, 0]}, first_seen, border)
    assert sorted(points) == [1, 3, 4]
    assert len(points[1]) == 100 and border[1] and first_seen[1] == 0


def test_votes_join_chains_of_pieces():
    from dream2real.perception.associate import merge_by_votes

    points = _blobs()
    merge_by_votes(points, {(2, 3): [3, 0], (3, 4): [2, 0]}, {k: 0 for k in points}, {k: False for k in points})
    assert sorted(points) == [1, 2] and len(points[2]) == 150


def test_votes_never_join_two_whole_things_standing_side_by_side():
    """Two balls resting on the table, touching at a point: however many views join them, they stay two; a
    head resting on a body (not on the table) is joined."""
    from dream2real.perception.associate import merge_by_votes
    from dream2real.perception.geometry import Support

    table = Support(np.array([0.0, 0.0, 1.0, 0.0]), 0.003, 0.001, np.array([[1.0, 0, 0], [0, 1.0, 0]]),
                    np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]))
    rng = np.random.default_rng(1)

    def ball(x: float, z0: float = 0.0, r: float = 0.03) -> np.ndarray:
        d = rng.normal(size=(400, 3))
        return (np.array([x, 0.0, z0 + r]) + r * d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)

    points = {1: ball(0.0), 2: ball(0.06), 3: ball(0.3), 4: ball(0.3, z0=0.06, r=0.025)}
    merge_by_votes(points, {(1, 2): [5, 0], (3, 4): [5, 0]}, {k: 0 for k in points}, {k: False for k in points},
                   table)
    assert sorted(points) == [1, 2, 3] and len(points[3]) == 800
