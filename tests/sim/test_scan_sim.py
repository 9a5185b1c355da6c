"""Scanning simulated scenes: round trip, pose conventions, ground truth, errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dream2real.scan.camera import CV_TO_GL, backproject, project
from dream2real.scan.format import load_scan
from tests.helpers import assert_one_line_error, run_cli


@pytest.fixture(scope="module")
def shelf_scan(tmp_path_factory):
    """The issue's 'done when' command, with the arm, at a small size to stay fast."""
    out = tmp_path_factory.mktemp("scans") / "shelf"
    from dream2real.cli import main

    assert main(["scan", "--scene", "shelf", "--out", str(out), "--views", "6", "--width", "160",
                 "--height", "120", "--no-shadows"]) == 0
    return out


def test_scan_round_trip(shelf_scan):
    scan = load_scan(shelf_scan)
    assert scan.num_views == 6 and scan.has_masks and scan.has_ground_truth
    assert (scan.intrinsics.width, scan.intrinsics.height) == (160, 120)
    f = scan.frame(0, with_mask=True)
    assert f.rgb.shape == (120, 160, 3) and f.rgb.dtype == np.uint8
    assert f.depth.dtype == np.float32 and 0.2 < np.median(f.depth[f.depth > 0]) < 2.0
    cam = json.loads((shelf_scan / "camera.json").read_text())
    assert cam["convention"] == "opencv" and cam["depth_scale"] == 1000.0
    tj = json.loads((shelf_scan / "transforms.json").read_text())
    assert len(tj["frames"]) == 6
    for i, fr in enumerate(tj["frames"]):
        assert (shelf_scan / fr["file_path"]).is_file() and (shelf_scan / fr["depth_file_path"]).is_file()
        np.testing.assert_allclose(np.array(fr["transform_matrix"]), scan.poses[i] @ CV_TO_GL, atol=1e-6)
    assert not list(shelf_scan.parent.glob(".*partial*"))


def test_ground_truth_extras(shelf_scan):
    scan = load_scan(shelf_scan)
    gt = scan.ground_truth()
    for o in gt["objects"]:
        assert {"id", "name", "description", "position", "quaternion"} <= set(o)
        assert len(o["position"]) == 3 and abs(np.linalg.norm(o["quaternion"]) - 1) < 1e-6
    # ground-truth masks agree with ground-truth poses: each object's visible pixels
    # back-project to points inside its world bounding box
    f = scan.frame(0, with_mask=True)
    for o in gt["objects"]:
        sel = f.mask == o["id"]
        if sel.sum() < 20:
            continue
        pts, idx = backproject(np.where(sel, f.depth, 0), scan.intrinsics, f.pose)
        lo, hi = np.array(o["aabb_min"]) - 0.01, np.array(o["aabb_max"]) + 0.01
        inside = np.all((pts >= lo) & (pts <= hi), axis=1).mean()
        assert inside > 0.97, (o["name"], inside)


def test_depth_of_two_views_agrees_in_the_world(shelf_scan):
    """Pose convention check: view A's depth, moved into the world and then into view B,
    matches B's own depth to within 5 mm where the surface is visible in both."""
    scan = load_scan(shelf_scan)
    a, b = scan.frame(0), scan.frame(3)
    pts, _ = backproject(a.depth, scan.intrinsics, a.pose)
    uv, z = project(pts, scan.intrinsics, b.pose)
    u, v = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
    ok = (z > 0) & (u >= 0) & (u < scan.intrinsics.width) & (v >= 0) & (v < scan.intrinsics.height)
    db = b.depth[v[ok], u[ok]]
    diff = np.abs(db - z[ok])
    visible = (db > 0) & (diff < 0.03)  # the rest is occluded in B
    assert visible.mean() > 0.5
    assert np.median(diff[visible]) < 0.005


def test_free_camera_and_overwrite(tmp_path, capsys):
    out = tmp_path / "pool"
    args = ("scan", "--scene", "pool", "--out", out, "--views", "3", "--width", "64", "--height", "48",
            "--camera", "free", "--no-shadows")
    code, stdout, _ = run_cli(capsys, *args)
    assert code == 0 and "wrote 3 views" in stdout
    first = (out / "poses.txt").read_text()
    code, _, err = run_cli(capsys, *args)
    assert_one_line_error(code, err, "not empty", "--overwrite")
    assert (out / "poses.txt").read_text() == first  # untouched
    code, _, _ = run_cli(capsys, *args, "--overwrite", "--shuffle", "--seed", "5")
    assert code == 0 and load_scan(out).num_views == 3
    assert not list(tmp_path.glob(".*"))  # no temporary folders left behind


def test_seeded_scans_are_deterministic(tmp_path, capsys):
    outs = []
    for k in range(2):
        out = tmp_path / f"s{k}"
        run_cli(capsys, "scan", "--scene", "shopping", "--out", out, "--views", "2", "--width", "48", "--height",
                "36", "--camera", "free", "--shuffle", "--seed", "9", "--no-shadows")
        outs.append(out)
    assert (outs[0] / "poses.txt").read_text() == (outs[1] / "poses.txt").read_text()
    assert (outs[0] / "scene.json").read_text() == (outs[1] / "scene.json").read_text()


def test_rendered_silhouette_lands_where_project_puts_it():
    """No sub-pixel offset between rendering and the pinhole model: sweep a box by sub-pixel steps and compare
    its silhouette's centre with the projection of its top face's centre (a half-pixel bias averages to 0.5)."""
    from dream2real.scan.camera import Intrinsics, look_at
    from dream2real.sim.scene import parse_scene
    from dream2real.sim.world import SimWorld

    intr = Intrinsics(64, 48, 60.0, 60.0, 31.5, 23.5)
    cam = look_at(np.array([0.0001, 0.0, 0.6]), np.array([0.0, 0.0, 0.0]))
    errs = []
    for s in np.linspace(0.0, 0.01, 6):  # about one pixel at this range
        scene = parse_scene({"name": "t", "objects": [{"name": "box", "description": "box", "fixed": True,
                                                       "shape": {"type": "box", "extents": [0.08, 0.06, 0.04]},
                                                       "position": [s, s]}]})
        with SimWorld(scene, with_robot=False) as w:
            _, _, mask = w.render(intr, cam)
            pos, _ = w.object_pose("box")
        pc = np.linalg.inv(cam) @ np.array([pos[0], pos[1], 0.04, 1.0])
        uv = np.array([intr.fx * pc[0] / pc[2] + intr.cx, intr.fy * pc[1] / pc[2] + intr.cy])
        vs, us = np.nonzero(mask > 0)
        errs.append([us.mean() - uv[0], vs.mean() - uv[1]])
    assert np.all(np.abs(np.mean(errs, axis=0)) < 0.15), np.mean(errs, axis=0)


def test_views_rendered_in_a_second_process_are_the_same_images():
    """Half the views are rendered by a forked child where there is a second core: the same pixels, in order."""
    from dream2real.scan.camera import Intrinsics
    from dream2real.sim.scanner import _render, hemisphere_trajectory, render_views
    from dream2real.sim.scene import load_scene
    from dream2real.sim.world import SimWorld

    scene = load_scene("pool")
    intr = Intrinsics.from_fov(64, 48, 60.0)
    with SimWorld(scene, with_robot=False) as world:
        cams = hemisphere_trajectory(scene.scan, 5, np.random.default_rng(0), 0.0)
        views = [(c, None) for c in cams]
        both = render_views(world, intr, views)
        one = _render(world, intr, views)
    assert len(both) == len(one) == 5
    for a, b in zip(both, one, strict=True):
        assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(both[0][0], both[-1][0])  # different views: the order is checked too
