"""voxel-nerf on a tiny analytic scene: a coloured sphere seen by a ring of cameras."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dream2real.errors import UserError
from dream2real.scan.camera import Intrinsics, look_at
from dream2real.visual import VISUAL_MODELS
from dream2real.visual.composite import BackgroundRender, render_arrangement
from dream2real.visual.metrics import psnr, ssim
from dream2real.visual.rays import camera_rays
from dream2real.visual.views import Views, supervised_rays
from dream2real.visual.voxel_nerf import VoxelNerfConfig, VoxelRadianceField, train_voxel_nerf

CENTRE = np.array([0.0, 0.0, 0.05])
RADIUS = 0.05
INTR = Intrinsics.from_fov(48, 40, 40.0)


def sphere_colour(n: np.ndarray) -> np.ndarray:
    """Smoothly varying albedo (so that colour, not only the silhouette, must be learnt)."""
    return np.clip(0.5 + 0.45 * n[:, [2, 0, 1]] * np.array([1.0, 0.8, -0.8]), 0, 1)


def render_sphere(pose: np.ndarray, intr: Intrinsics = INTR) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    o, d = (t.double().numpy() for t in camera_rays(intr, pose))
    oc = o - CENTRE
    a, b, c = (d * d).sum(1), 2 * (d * oc).sum(1), (oc * oc).sum(1) - RADIUS ** 2
    disc = b * b - 4 * a * c
    hit = disc > 0
    t = np.where(hit, (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a), 0.0)  # t is z-depth (unnormalised d)
    p = o + d * t[:, None]
    rgb = np.zeros((len(o), 3))
    rgb[hit] = sphere_colour((p[hit] - CENTRE) / RADIUS)
    h, w = intr.height, intr.width
    return (rgb.reshape(h, w, 3) * 255).round().astype(np.uint8), hit.reshape(h, w), t.reshape(h, w).astype(np.float32)


def ring(n: int, elev_deg: float, offset_deg: float = 0.0) -> np.ndarray:
    poses = []
    for k in range(n):
        az = np.deg2rad(offset_deg + 360.0 * k / n)
        e = np.deg2rad(elev_deg)
        eye = CENTRE + 0.3 * np.array([np.cos(e) * np.cos(az), np.cos(e) * np.sin(az), np.sin(e)])
        poses.append(look_at(eye, CENTRE))
    return np.stack(poses)


def make_views(poses: np.ndarray) -> Views:
    r = [render_sphere(p) for p in poses]
    return Views(np.stack([x[0] for x in r]), np.stack([x[1] for x in r]), poses, INTR, np.stack([x[2] for x in r]))


TRAIN = make_views(np.concatenate([ring(6, 30), ring(4, 65, 45)]))
TEST = make_views(ring(3, 45, 20))
LO, HI = CENTRE - RADIUS, CENTRE + RADIUS
CFG = VoxelNerfConfig(resolution=24, steps=100, rays_per_batch=2048, margin=0.01)


def fit(cfg: VoxelNerfConfig = CFG, views: Views = TRAIN, **kw) -> VoxelRadianceField:
    return train_voxel_nerf(views.images, views.masks, views.poses, views.intr, LO, HI, None, cfg,
                            depths=views.depths, **kw)


@pytest.fixture(scope="module")
def trained() -> VoxelRadianceField:
    return fit()


def test_training_improves_heldout_psnr(trained):
    init = fit(VoxelNerfConfig(**{**CFG.__dict__, "steps": 0}))
    before, after = init.psnr_on(TEST), trained.psnr_on(TEST)
    assert after > before + 2.0, (before, after)
    assert after > 22.0, after
    assert trained.stats["steps"] == CFG.steps and trained.stats["train_s"] > 0


def test_training_from_fog_without_geometry():
    cfg = VoxelNerfConfig(**{**CFG.__dict__, "steps": 60})
    f = train_voxel_nerf(TRAIN.images, TRAIN.masks, TRAIN.poses, INTR, LO, HI, None, cfg)  # no depth, no sdf
    init = train_voxel_nerf(TRAIN.images, TRAIN.masks, TRAIN.poses, INTR, LO, HI, None,
                            VoxelNerfConfig(**{**cfg.__dict__, "steps": 0}))
    assert f.psnr_on(TEST) > init.psnr_on(TEST) + 3.0


def test_mask_based_alpha_is_empty_outside_the_mask(trained):
    for i in range(len(TEST)):
        rgb, alpha, depth = trained.render(INTR, TEST.poses[i])
        m = torch.from_numpy(TEST.masks[i])
        grown = torch.nn.functional.max_pool2d(m[None, None].float(), 3, 1, 1)[0, 0] > 0.5
        assert float(alpha[~grown].mean()) < 0.03
        assert float(alpha[~grown].max()) < 0.5
        assert float(alpha[m].mean()) > 0.9
        # rendered depth agrees with the analytic one on the object (within ~2 voxels)
        err = (depth[m] - torch.from_numpy(TEST.depths[i])[m]).abs()
        assert float(err.median()) < 2 * trained.voxel_size


def test_bake_points_inside_box_with_colours(trained):
    pts, cols = trained.bake_points(threshold=0.5)
    assert len(pts) > 200 and pts.shape == cols.shape and pts.dtype == np.float32
    lo, hi = trained.lo.numpy(), trained.hi.numpy()
    assert np.all(pts >= lo - 1e-6) and np.all(pts <= hi + 1e-6)
    assert cols.min() >= 0 and cols.max() <= 1
    r = np.linalg.norm(pts - CENTRE, axis=1)
    assert abs(np.median(r) - RADIUS) < 2 * trained.voxel_size  # a shell on the sphere's surface
    n = (pts - CENTRE) / r[:, None]
    err = np.abs(cols - sphere_colour(n)).mean()
    assert err < 0.12, err


def test_deterministic_with_seed():
    cfg = VoxelNerfConfig(**{**CFG.__dict__, "steps": 8})
    a, b = fit(cfg), fit(cfg)
    assert torch.equal(a.grid, b.grid)
    c = fit(VoxelNerfConfig(**{**cfg.__dict__, "seed": 1}))
    assert not torch.equal(a.grid, c.grid)


def test_occluded_object_is_not_carved():
    """Pixels outside the mask whose surface lies in front of the box say nothing about the object."""
    v = TRAIN.subset([0])
    occluder_depth = np.full(v.masks.shape, 0.1, np.float32)  # 'something' 0.1 m from the camera everywhere
    occl = Views(v.images, np.zeros_like(v.masks), v.poses, INTR, occluder_depth)
    rays = supervised_rays(occl, LO, HI, near=0.05, stop_before=0.003)
    assert len(rays) == 0  # every empty ray ends before it reaches the object's box
    free = supervised_rays(v, LO, HI, near=0.05, stop_before=0.003)
    assert len(free) > 0 and float(free.alpha.sum()) == float(v.masks.sum())


def test_save_load_round_trip(trained, tmp_path):
    trained.save(tmp_path / "f.npz")
    g = VoxelRadianceField.load(tmp_path / "f.npz")
    a = trained.render(INTR, TEST.poses[0])[0]
    b = g.render(INTR, TEST.poses[0])[0]
    assert torch.allclose(a, b)


def test_composite_moves_the_object_and_hides_it_behind_the_background(trained):
    pose = look_at(CENTRE + np.array([0.0, 0.0, 0.4]), CENTRE)  # top-down
    h, w = INTR.height, INTR.width
    grey = torch.full((h, w, 3), 0.5)
    bg_far = BackgroundRender(grey, torch.full((h, w), 1.0), INTR, pose)
    still, _ = render_arrangement(bg_far, [(trained, np.eye(4))])
    M = np.eye(4)
    M[:3, 3] = [0.04, 0.0, 0.0]  # world +x: the camera's image moves along its axes
    moved, _ = render_arrangement(bg_far, [(trained, M)])
    diff_still = (still - grey).abs().sum(-1) > 0.1
    diff_moved = (moved - grey).abs().sum(-1) > 0.1
    assert diff_still.sum() > 30 and diff_moved.sum() > 30
    ys, xs = np.nonzero(diff_still.numpy())
    ym, xm = np.nonzero(diff_moved.numpy())
    shift = np.hypot(xm.mean() - xs.mean(), ym.mean() - ys.mean())
    assert shift > 3.0  # pixels
    bg_near = BackgroundRender(grey, torch.full((h, w), 0.2), INTR, pose)  # a wall in front of the object
    hidden, _ = render_arrangement(bg_near, [(trained, np.eye(4))])
    assert torch.allclose(hidden, grey, atol=1e-3)


def test_metrics():
    rng = np.random.default_rng(0)
    a = rng.integers(0, 255, (40, 48, 3), dtype=np.uint8)
    assert psnr(a, a) > 100 and ssim(a, a) == pytest.approx(1.0, abs=1e-5)
    b = np.clip(a.astype(int) + rng.integers(-40, 40, a.shape), 0, 255).astype(np.uint8)
    assert 10 < psnr(a, b) < 25 and ssim(a, b) < 0.99
    other = rng.integers(0, 255, a.shape, dtype=np.uint8)
    assert abs(ssim(a, other)) < 0.2  # unrelated images
    m = np.zeros((40, 48), bool)
    m[:10] = True
    c = a.copy()
    c[~m] = 0
    assert psnr(a, c, m) > 100


def test_registry_and_config_errors():
    assert {"voxel-nerf", "hash-grid"} <= set(VISUAL_MODELS.names())
    with pytest.raises(UserError, match="unknown visual model"):
        VISUAL_MODELS.create("nope")
    with pytest.raises(UserError, match="voxel-nerf"):
        VISUAL_MODELS.create("voxel-nerf", bogus=1)
    with pytest.raises(UserError, match="masks"):
        Views(TRAIN.images, TRAIN.masks[:, :5], TRAIN.poses, INTR)
    with pytest.raises(UserError, match="voxels"):
        train_voxel_nerf(TRAIN.images, TRAIN.masks, TRAIN.poses, INTR, np.zeros(3), np.full(3, 10.0), None,
                         VoxelNerfConfig(voxel_size=0.001))


def test_backend_fit_through_registry():
    be = VISUAL_MODELS.create("voxel-nerf", resolution=16, steps=10, rays_per_batch=512)
    f = be.fit(TRAIN, LO, HI)
    rgb, alpha, depth = f.render(INTR, TEST.poses[0])
    assert rgb.shape == (INTR.height, INTR.width, 3) and alpha.shape == depth.shape == (INTR.height, INTR.width)
