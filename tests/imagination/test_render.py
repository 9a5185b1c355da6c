"""Point-splat renders: the object appears where its pose projects; distractors hidden; the visual models."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dream2real.errors import UserError
from dream2real.imagination.render import PointRenderer, square_intrinsics
from dream2real.scan.camera import project


def _pose(x, y, z):
    T = np.eye(4)
    T[:3, 3] = [x, y, z]
    return T


def test_object_appears_where_its_pose_projects(scene):
    r = PointRenderer(scene, 1, [2], size=96)
    poses = np.stack([_pose(-0.1, 0.1, 0.03), _pose(0.15, -0.12, 0.03)])
    ims = r.render(poses).numpy()
    assert ims.shape == (2, 1, 3, 96, 96) and ims.dtype == np.uint8
    intr = square_intrinsics(scene.intrinsics, 96)
    for k, T in enumerate(poses):
        uv, _ = project(T[None, :3, 3], intr, scene.poses[0])
        u, v = np.rint(uv[0]).astype(int)
        assert tuple(ims[k, 0, :, v, u]) == (255, 0, 0)  # the ball is pure red
        # and it is gone from where it was scanned
        uv0, _ = project(scene.object(1).centroid[None], intr, scene.poses[0])
        u0, v0 = np.rint(uv0[0]).astype(int)
        assert tuple(ims[k, 0, :, v0, u0]) != (255, 0, 0)


def test_distractors_hidden_unless_shown_and_several_views(scene):
    hidden = PointRenderer(scene, 1, [2], size=64, views=(0, 1))
    shown = PointRenderer(scene, 1, [2, 3], size=64, views=(0, 1))
    green = np.array([0, 255, 0])[:, None, None]
    bg_h = hidden.render_background(0).numpy()
    bg_s = shown.render_background(0).numpy()
    assert not np.any(np.all(bg_h == green, axis=0))
    assert np.any(np.all(bg_s == green, axis=0))
    ims = hidden.render(np.stack([_pose(-0.1, 0.1, 0.03)]))
    assert ims.shape == (1, 2, 3, 64, 64)


def test_one_view_visual_model(scene):
    r = PointRenderer(scene, 1, [2], size=64, visual="one_view")
    assert len(r.q) == len(scene.object(1).first_view_points)


def test_mesh_visual_model_is_dense_and_the_default(scene):
    r = PointRenderer(scene, 1, [2], size=64)
    pts = PointRenderer(scene, 1, [2], size=64, visual="points")
    assert len(r.q) > len(pts.q)  # the mesh sampled every 1.5 mm, not the 3000 fused points
    ims = r.render(np.stack([_pose(-0.1, 0.1, 0.03)])).numpy()
    uv, _ = project(np.array([[-0.1, 0.1, 0.03]]), square_intrinsics(scene.intrinsics, 64), scene.poses[0])
    u, v = np.rint(uv[0]).astype(int)
    assert tuple(ims[0, 0, :, v, u]) == (255, 0, 0)


def test_unknown_visual_model_is_refused(scene):
    with pytest.raises(UserError, match="visual model"):
        PointRenderer(scene, 1, [2], size=64, visual="voxels")


def test_nerf_needs_the_scans_images(scene, tmp_path):
    model = dataclasses.replace(scene, scan_root=tmp_path / "no_scan")
    with pytest.raises(UserError, match="nerf.*scan"):
        PointRenderer(model, 1, [2], size=64, visual="nerf", nerf={"steps": 1})


@pytest.fixture(scope="module")
def sim_model(tmp_path_factory):
    """A simulated shopping scan (4 views, 160x120) and its oracle scene model."""
    from dream2real.perception.config import PerceptionConfig
    from dream2real.perception.pipeline import build_scene_model
    from dream2real.scan.format import load_scan
    from dream2real.sim.scanner import ScanConfig, scan_scene
    from dream2real.sim.scene import load_scene

    out = tmp_path_factory.mktemp("nerf_scan") / "shop"
    scan_scene(load_scene("shopping"), out, ScanConfig(views=4, width=160, height=120, camera="free"))
    return build_scene_model(load_scan(out), PerceptionConfig(segmenter="oracle", labels="oracle"))


def test_nerf_visual_model_trains_once_then_uses_the_cache(sim_model, monkeypatch):
    import dream2real.visual.scene as vscene

    apple, bowl = sim_model.find("apple").id, sim_model.find("bowl").id
    tiny = {"steps": 15, "resolution": 16, "rays_per_batch": 512}
    r = PointRenderer(sim_model, apple, [bowl], size=64, visual="nerf", nerf=tiny)
    cached = sorted(p.name.split("-")[0] for p in (sim_model.scan_root / "visual_fields").iterdir())
    assert cached == [f"object_{min(apple, bowl):03d}", f"object_{max(apple, bowl):03d}", "support"]
    assert len(r.q) > 50
    # baked points sit on the apple: near its fused surface points, in the object frame
    assert np.abs(np.median(r.q.numpy(), axis=0)).max() < 0.03

    def no_training(*a, **k):
        raise AssertionError("trained again instead of using the cache")

    monkeypatch.setattr(vscene, "fit_object_nerf", no_training)
    monkeypatch.setattr(vscene, "fit_background_nerf", no_training)
    again = PointRenderer(sim_model, apple, [bowl], size=64, visual="nerf", nerf=tiny)
    assert np.array_equal(again.q.numpy(), r.q.numpy())
    T = np.eye(4)
    T[:3, 3] = sim_model.find("apple").centroid + np.array([0.05, 0.0, 0.0])
    ims = again.render(T[None]).numpy()
    assert ims.shape == (1, 1, 3, 64, 64)
    assert not np.array_equal(ims[0, 0], again.render_background(0).numpy())  # the apple is drawn


def test_cli_visual_model_option(scene, tmp_path, monkeypatch, capsys):
    import json

    import dream2real.perception as perception
    from dream2real.cli import main

    monkeypatch.setattr(perception, "load_or_build", lambda scan_root, cfg=None, rebuild=False: scene, raising=False)
    out = tmp_path / "run"
    (tmp_path / "scan").mkdir()  # the scan (its model comes from the patched perception); the run beside it
    rc = main(["imagine", str(tmp_path / "scan"), "put the ball next to the block", "--out", str(out), "--scorer",
               "relations", "--grid", "11x11x1", "--visual-model", "points"])
    assert rc == 0, capsys.readouterr().err
    assert json.loads((out / "result.json").read_text())["config"]["render"]["visual_model"] == "points"
    with pytest.raises(SystemExit):
        main(["imagine", str(tmp_path), "x", "--out", str(tmp_path / "r2"), "--visual-model", "voxels"])
