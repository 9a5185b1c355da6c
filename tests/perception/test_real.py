"""The shared real RGB-D frames (skipped when absent): one-frame scans, camera at the origin.

Overview images go to ``$DREAM2REAL_OVERVIEW_DIR`` when set (else the test's tmp folder) so a
person can judge them.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from dream2real.perception import PerceptionConfig, build_scene_model
from dream2real.perception.geometry import find_support, make_view
from dream2real.perception.pipeline import draw_overview, save_overview
from dream2real.perception.segment import split_components
from dream2real.scan.format import load_scan
from tests.perception.conftest import real_frame_scan


@pytest.mark.parametrize("index", [0, 1, 2, 3])
def test_real_frame_segments_objects_not_table_or_floor(real_tabletop_dir, tmp_path, index):
    scan = load_scan(real_frame_scan(real_tabletop_dir, index, tmp_path / "s"))
    view = make_view(0, scan.rgb(0), scan.depth(0), scan.poses[0], scan.intrinsics)
    sup = find_support(view, 0.004)
    assert sup.plane[3] > 0  # normal toward the camera at the origin
    assert sup.plane[1] < -0.5  # y is down in camera axes: the table's up is -y-ish
    seg = split_components(view, sup, scan.intrinsics, PerceptionConfig())
    n = int(seg.objects.max())
    assert 5 <= n <= 16, n
    # the table is not an object: no segment covers a large part of the image
    sizes = np.bincount(seg.objects.ravel())[1:]
    assert sizes.max() < 0.15 * seg.objects.size
    out = _overview_dir(tmp_path)
    draw_overview(view.rgb, seg.objects, [(k, f"segment {k}") for k in range(1, n + 1)]).save(
        out / f"real-tabletop-{index:06d}-segments.png")


def _overview_dir(tmp_path: Path) -> Path:
    out = Path(os.environ.get("DREAM2REAL_OVERVIEW_DIR", tmp_path))
    out.mkdir(parents=True, exist_ok=True)
    return out


def test_real_frame_full_model(real_tabletop_dir, tmp_path):
    scan = load_scan(real_frame_scan(real_tabletop_dir, 2, tmp_path / "s"))
    model = build_scene_model(scan, PerceptionConfig(labels="basic", voxel_size=0.006))
    assert 4 <= len(model.objects) <= 12
    for o in model.objects:
        assert o.sdf is not None and len(o.points) > 0
        assert float(np.max(o.size)) < 0.5  # objects, not the table
    out = _overview_dir(tmp_path)
    assert save_overview(model, scan, out / "real-tabletop-000002-overview.png").is_file()
