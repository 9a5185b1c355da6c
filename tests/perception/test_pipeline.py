"""SceneModel building on a small simulated scan: segmentation, association, fusion, fields, caching."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dream2real.perception import PerceptionConfig, SceneModel, build_scene_model, load_or_build
from dream2real.perception.pipeline import CACHE_DIR
from dream2real.scan.format import load_scan
from dream2real.utils.io import MARKER


def _gt_matches(model: SceneModel, scan_root) -> dict[str, float]:
    """Best first-view mask IoU of each ground-truth object (evaluation code may read masks/)."""
    scan = load_scan(scan_root)
    gt = scan.ground_truth()
    gm = scan.mask(0)
    lab = model.labels[0]
    out = {}
    for o in gt["objects"]:
        g = gm == o["id"]
        if not g.any():
            continue
        best = 0.0
        for p in model.objects:
            m = lab == p.id
            best = max(best, (g & m).sum() / max((g | m).sum(), 1))
        out[o["name"]] = best
    return out


def test_objects_found_and_masks_match(shop_model, shop_scan):
    ious = _gt_matches(shop_model, shop_scan)
    good = [n for n, v in ious.items() if v >= 0.8]
    assert len(good) >= len(ious) - 1, ious
    assert len(shop_model.objects) <= len(ious) + 2
    # every view used has a label image; later views are labelled by projection too
    used = shop_model.config["used_views"]
    assert used == [0, 1, 2, 3]
    assert all((shop_model.labels[v] > 0).any() for v in used)


def test_every_object_has_geometry_fields_and_visual_models(shop_model):
    lo_plane = shop_model.support_plane
    assert lo_plane[2] > 0.99 and abs(lo_plane[3]) < 0.005  # fitted table at z = 0, normal up
    for o in shop_model.objects:
        assert len(o.points) > 20 and o.points.shape == o.colors.shape == o.normals.shape
        assert len(o.mesh_triangles) > 0 and o.mesh_colors.shape == o.mesh_vertices.shape
        assert o.sdf is not None
        assert o.first_view_points is not None and len(o.first_view_points) > 0
        # the visual model holds only this object: its points sit on its own surface, above the table
        assert np.percentile(o.points[:, 2], 5) > -0.005
        # a point deep below the object's top surface is inside (solid) or in its cavity; far above is free
        assert o.sdf.query(o.centroid[None] + [0, 0, 0.3])[0] > 0
    assert shop_model.support.sdf is not None
    assert shop_model.support.sdf.query(np.array([[0.0, 0.0, -0.01]]))[0] < 0  # under the table top
    assert shop_model.support.sdf.query(np.array([[0.0, -0.25, 0.05]]))[0] > 0


def test_background_field_excludes_the_movable(shop_model):
    solid = max(shop_model.objects, key=lambda o: float((o.sdf.values < 0).sum()))
    inner = solid.points[np.argmin(solid.sdf.query(solid.points))]  # a surface point, then step inside
    p = solid.centroid[None]
    if solid.sdf.query(p)[0] >= 0:
        p = inner[None]
    full = shop_model.background_field()
    without = shop_model.background_field(exclude=[solid.id])
    q = np.r_[p, [[0.0, 0.0, -0.01]]]
    assert full.query(q)[0] <= without.query(q)[0]
    assert without.query(q)[1] < 0  # the table stays
    pts = np.random.default_rng(0).uniform([-0.3, -0.3, -0.02], [0.3, 0.3, 0.15], (200000, 3))
    assert full.query(pts).shape == (200000,)


def test_cache_reused_only_for_the_same_config(shop_scan, shop_model):
    cached = load_or_build(shop_scan, PerceptionConfig(labels="basic"))
    assert cached.config.get("cached") is True
    assert [o.name for o in cached.objects] == [o.name for o in shop_model.objects]
    folder = shop_scan / CACHE_DIR
    summary = json.loads((folder / "objects.json").read_text())
    assert {"id", "name", "description", "size", "centroid"} <= set(summary[0])
    assert (folder / "overview.png").is_file()


def test_interrupted_build_keeps_the_previous_cache(shop_scan, shop_model, monkeypatch):
    import dream2real.perception.pipeline as pl

    before = sorted(p.name for p in (shop_scan / CACHE_DIR).iterdir())

    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(pl.SceneModel, "save", boom)
    with pytest.raises(KeyboardInterrupt):
        load_or_build(shop_scan, PerceptionConfig(labels="basic", voxel_size=0.008), rebuild=True)
    assert sorted(p.name for p in (shop_scan / CACHE_DIR).iterdir()) == before
    assert not [p for p in shop_scan.iterdir() if p.name.startswith(".") and p.name != MARKER]  # no partial folder
    monkeypatch.undo()
    again = load_or_build(shop_scan, PerceptionConfig(labels="basic"))
    assert again.config.get("cached") is True


def test_one_view_model_uses_only_the_first_view(shop_scan):
    scan = load_scan(shop_scan)
    model = build_scene_model(scan, PerceptionConfig(labels="basic", one_view=True, voxel_size=0.006))
    assert model.config["used_views"] == [0]
    assert len(model.objects) >= 8
    for o in model.objects:
        assert o.sdf is not None and len(o.first_view_points) > 0
    assert not model.labels[1:].any()


def test_oracle_labels_name_objects_from_ground_truth(shop_scan, shop_model):
    from dream2real.perception.geometry import make_view
    from dream2real.perception.labels import LABELERS, LabelContext

    scan = load_scan(shop_scan)
    views = [make_view(0, scan.rgb(0), scan.depth(0), scan.poses[0], scan.intrinsics)]
    objs = [SceneModel.load(shop_scan / CACHE_DIR).objects[i] for i in range(len(shop_model.objects))]
    LABELERS.create("oracle", PerceptionConfig(), scan).label(objs, LabelContext(scan, views,
                                                                                [shop_model.labels[0]], None))
    names = {o.name.rstrip(" 0123456789") for o in objs}
    assert {"apple", "bowl", "banana"} <= names


def test_one_frame_scan_with_camera_at_the_origin(shop_scan, tmp_path):
    """D2R-One-View on a one-frame scan whose world frame is the camera frame (y down, no z = 0 table)."""
    from dream2real.scan.format import Frame, write_scan

    scan = load_scan(shop_scan)
    out = write_scan(tmp_path / "one", [Frame(scan.rgb(0), scan.depth(0), np.eye(4))], scan.intrinsics)
    model = build_scene_model(load_scan(out), PerceptionConfig(labels="basic", voxel_size=0.006))
    # the model is built in a support-aligned frame: z up along the table's normal, the origin on the table
    n, d = model.support_plane[:3], model.support_plane[3]
    assert n[2] > 0.999 and abs(d) < 0.005
    S = model.scan_to_model
    assert np.allclose(S[:3, :3] @ S[:3, :3].T, np.eye(3), atol=1e-9) and np.linalg.det(S[:3, :3]) > 0
    assert np.allclose(model.poses[0], S)  # the camera's pose in the model frame (it sat at the scan's origin)
    # the same plane in the scan's (camera) frame: the camera about 0.6 m above the table, looking straight down
    n_scan, d_scan = S[:3, :3].T @ n, d + n @ S[:3, 3]
    assert d_scan > 0.5 and n_scan @ np.array([0.0, 0.0, -1.0]) > 0.99
    assert len(model.objects) >= 9
    for o in model.objects:
        h = o.points @ n + d
        assert np.percentile(h, 5) > -0.005 and o.sdf is not None
    # the simulated scan's own world (z up) needs no new frame
    assert np.array_equal(build_scene_model(scan, PerceptionConfig(labels="basic", one_view=True,
                                                                   voxel_size=0.006)).scan_to_model, np.eye(4))


def test_object_missing_from_the_first_view_is_found_in_later_views(shop_scan):
    from dream2real.perception.associate import associate
    from dream2real.perception.geometry import find_support, make_view
    from dream2real.perception.segment import split_components

    scan = load_scan(shop_scan)
    cfg = PerceptionConfig(labels="basic")
    views = [make_view(i, scan.rgb(i), scan.depth(i), scan.poses[i], scan.intrinsics) for i in range(scan.num_views)]
    sup = find_support(views[0], cfg.min_height)
    seg0 = split_components(views[0], sup, scan.intrinsics, cfg)
    gt = scan.ground_truth()
    apple_id = next(o["id"] for o in gt["objects"] if o["name"] == "apple")
    gm = scan.mask(0) == apple_id
    hidden = np.bincount(seg0.objects[gm]).argmax()
    assert hidden > 0
    seg0.objects[seg0.objects == hidden] = 0  # pretend the first view did not see the apple
    assoc = associate(views, sup, seg0, scan.intrinsics, cfg, [])
    later = [o for o, v in assoc.first_seen.items() if v > 0]
    assert later, "no object was discovered in a later view"
    lab1 = assoc.labels[1]
    apple1 = scan.mask(1) == apple_id
    best = max(((lab1 == o) & apple1).sum() / max(((lab1 == o) | apple1).sum(), 1) for o in later)
    assert best > 0.7


def test_shuffled_shopping_scan_gives_one_object_per_item(tmp_path):
    """The execution benchmark's scan (8 arm views at 320x240, no shadows) of shuffle seed 0 used to split the
    metal box (its outer walls, seen edge-on from above, fell apart into one-pixel bands) and to fold the apple
    and the orange, standing a few centimetres from the basket, into it."""
    from dream2real.sim.scanner import ScanConfig, scan_scene
    from dream2real.sim.scene import load_scene
    from dream2real.sim.shuffle import shuffle_scene
    from dream2real.sim.world import RenderConfig

    scene = shuffle_scene(load_scene("shopping"), seed=0)
    scan_scene(scene, tmp_path / "s", ScanConfig(views=8, width=320, height=240, render=RenderConfig(shadows=False)))
    model = build_scene_model(load_scan(tmp_path / "s"), PerceptionConfig(labels="oracle"))
    names = sorted(o.name for o in model.objects)
    assert names == sorted(o.name for o in scene.objects), names


def test_blurred_depth_edges_are_told_from_exact_ones():
    from scipy import ndimage

    from dream2real.perception.geometry import edges_blurred

    depth = np.full((120, 160), 0.9, np.float32)
    depth[30:90, 40:120] = 0.8  # a box 10 cm in front of a wall: exact (rendered) edges
    assert not edges_blurred(depth)
    assert edges_blurred(ndimage.uniform_filter(depth, 7))  # a stereo camera's edges ramp over a few pixels
