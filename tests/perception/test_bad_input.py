"""Bad input gives a clear warning or error, never a crash."""

from __future__ import annotations

import numpy as np
import pytest

from dream2real.errors import ScanError
from dream2real.perception import PerceptionConfig, PerceptionWarning, build_scene_model, load_or_build
from dream2real.scan.format import Frame, load_scan, write_scan
from tests.perception.conftest import synthetic_frame, write_one_frame

FAST = PerceptionConfig(labels="basic", voxel_size=0.006)


def test_empty_table_warns_and_gives_a_model_with_no_objects(tmp_path):
    rgb, depth, intr = synthetic_frame()
    scan = load_scan(write_one_frame(tmp_path / "s", rgb, depth, intr))
    with pytest.warns(PerceptionWarning, match="no objects"):
        model = build_scene_model(scan, FAST)
    assert model.objects == []
    behind = model.scan_to_model @ np.array([0.0, 0.0, 0.61, 1.0])  # just behind the table (scan frame): inside
    assert model.background_field().query(behind[None, :3])[0] < 0


def test_object_cut_by_the_border_is_reported(tmp_path):
    rgb, depth, intr = synthetic_frame(boxes=[(0, 40, 30, 80, 0.05), (80, 40, 110, 70, 0.04)])
    scan = load_scan(write_one_frame(tmp_path / "s", rgb, depth, intr))
    with pytest.warns(PerceptionWarning, match="cut by the image border"):
        model = build_scene_model(scan, FAST)
    assert len(model.objects) == 2


def test_depth_holes_warn_and_still_find_the_objects(tmp_path):
    rgb, depth, intr = synthetic_frame(width=320, height=240, boxes=[(100, 80, 160, 140, 0.05)])
    rng = np.random.default_rng(0)
    depth = depth.copy()
    depth[rng.random(depth.shape) < 0.55] = 0  # more than half the readings missing
    scan = load_scan(write_one_frame(tmp_path / "s", rgb, depth, intr))
    with pytest.warns(PerceptionWarning, match="no reading"):
        model = build_scene_model(scan, FAST)
    assert len(model.objects) == 1


def test_all_holes_is_a_clear_error(tmp_path):
    rgb, depth, intr = synthetic_frame()
    scan = load_scan(write_one_frame(tmp_path / "s", rgb, np.zeros_like(depth), intr))
    with pytest.raises(ScanError, match="depth readings"):
        build_scene_model(scan, FAST)


def test_poses_inconsistent_with_depth_are_dropped_with_a_warning(shop_scan, tmp_path):
    scan = load_scan(shop_scan)
    frames = [scan.frame(i) for i in range(scan.num_views)]
    bad = frames[2].pose.copy()
    bad[:3, 3] += [0.0, 0.0, 0.25]  # the camera is said to be 25 cm higher than it was
    frames[2] = Frame(frames[2].rgb, frames[2].depth, bad)
    out = write_scan(tmp_path / "bad", frames, scan.intrinsics)
    with pytest.warns(PerceptionWarning, match="view 2"):
        model = load_or_build(out, FAST)
    assert 2 not in model.config["used_views"]
    assert len(model.objects) >= 8
