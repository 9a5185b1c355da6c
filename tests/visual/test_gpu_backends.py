"""GPU back-ends: a clear error without CUDA (or gsplat); the hash-grid code itself runs anywhere (tiny CPU
smoke test); the gsplat back-end's CPU-side parts; GPU training where CUDA is present."""

from __future__ import annotations

import importlib.util
import subprocess
import sys

import numpy as np
import pytest
import torch

from dream2real.errors import UserError
from dream2real.visual import VISUAL_MODELS, require_cuda

CUDA = torch.cuda.is_available()
GSPLAT = importlib.util.find_spec("gsplat") is not None


@pytest.mark.skipif(CUDA, reason="CUDA is available here")
def test_hash_grid_refused_without_cuda():
    with pytest.raises(UserError) as exc:
        VISUAL_MODELS.create("hash-grid")
    msg = str(exc.value)
    assert "CUDA" in msg and "voxel-nerf" in msg and "\n" not in msg


def test_missing_package_is_named():
    with pytest.raises(UserError, match="pip install no_such_pkg_d2r"):
        require_cuda("gsplat", "no_such_pkg_d2r")


def test_importing_the_package_does_not_import_torch():
    code = "import sys, dream2real.visual; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


@pytest.mark.skipif(CUDA and GSPLAT, reason="gsplat and CUDA are available here")
def test_gsplat_refused_without_cuda_or_package():
    with pytest.raises(UserError) as exc:
        VISUAL_MODELS.create("gsplat")
    msg = str(exc.value)
    assert "gsplat" in msg and "voxel-nerf" in msg and "\n" not in msg
    if not GSPLAT:
        assert "pip install gsplat" in msg and "dream2real[gsplat]" in msg
    if not CUDA:
        assert "CUDA" in msg


@pytest.mark.parametrize("have_pkg,have_cuda", [(False, True), (True, False), (False, False)])
def test_gsplat_error_names_exactly_what_is_missing(monkeypatch, have_pkg, have_cuda):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: (real("numpy") if have_pkg else None) if name == "gsplat" else real(name, *a))
    monkeypatch.setattr(torch.cuda, "is_available", lambda: have_cuda)
    with pytest.raises(UserError) as exc:
        require_cuda("gsplat", "gsplat", extra="gsplat")
    msg = str(exc.value)
    assert ("pip install gsplat" in msg) == (not have_pkg)
    assert ("CUDA" in msg) == (not have_cuda)


def test_gsplat_module_does_not_import_gsplat_until_it_trains():
    code = ("import sys, dream2real.visual.gsplat_field as g; from dream2real.visual import VISUAL_MODELS\n"
            "try:\n    VISUAL_MODELS.create('gsplat')\nexcept Exception:\n    pass\n"
            "print('gsplat' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


@pytest.mark.skipif(GSPLAT, reason="gsplat is installed here")
def test_gsplat_training_without_the_package_is_a_one_line_error():
    from dream2real.visual.gsplat_field import GsplatConfig, train_gsplat

    train, _, lo, hi = _sphere_views()
    with pytest.raises(UserError, match="pip install gsplat"):
        train_gsplat(train, lo, hi, GsplatConfig(device="cpu"))


def test_gaussian_field_cpu_parts(tmp_path):
    """Baking, save / load and the occlusion-aware targets need no gsplat."""
    from dream2real.visual.gsplat_field import GaussianField, _targets, _view_tensors

    n = 50
    g = torch.Generator().manual_seed(0)
    params = {"means": torch.rand(n, 3, generator=g) * 0.1, "quats": torch.tensor([[1.0, 0, 0, 0]]).repeat(n, 1),
              "scales": torch.full((n, 3), -6.0), "opacities": torch.linspace(-3, 3, n),
              "colors": torch.zeros(n, 3)}
    f = GaussianField(params, np.zeros(3), np.full(3, 0.1), background=False, device="cpu")
    pts, cols = f.bake_points(threshold=0.5)
    assert len(pts) == n // 2 and np.allclose(cols, 0.5)
    f.save(tmp_path / "g.npz")
    h = GaussianField.load(tmp_path / "g.npz", device="cpu")
    assert all(torch.equal(h.params[k], f.params[k]) for k in params)
    train, _, _, _ = _sphere_views()
    v = _view_tensors(train, 0, "cpu")
    m = v["mask"]
    v["depth"] = torch.where(m, v["depth"], torch.ones_like(v["depth"]))  # a wall 1 m away behind the sphere
    # rendered 1 cm behind the wall's pixels in the left half: hidden there, so not supervised
    rendered = torch.zeros_like(v["depth"])
    left = torch.zeros_like(m)
    left[:, : m.shape[1] // 2] = True
    rendered[left] = 1.01
    target, keep = _targets(v, True, rendered, stop_before=0.003)
    assert torch.all(keep[m]) and not torch.any(keep[left & ~m]) and torch.all(keep[~left & ~m])
    assert torch.all(target[~m] == 0) and torch.allclose(target[m], v["rgb"][m])


def _sphere_views():
    from tests.visual.test_voxel_nerf import HI, LO, TEST, TRAIN

    return TRAIN, TEST, LO, HI


def test_hash_grid_field_trains_on_cpu():
    from dream2real.visual.hash_grid import HashGridConfig, train_hash_grid

    train, test, lo, hi = _sphere_views()
    cfg = HashGridConfig(levels=4, log2_table=12, base_resolution=8, max_resolution=32, hidden=16,
                         occupancy_resolution=24, density_resolution=24, steps=30, rays_per_batch=256, lr=3e-2,
                         device="cpu")
    f0 = train_hash_grid(train, lo, hi, HashGridConfig(**{**cfg.__dict__, "steps": 0}))
    f = train_hash_grid(train, lo, hi, cfg)
    assert f.psnr_on(test) > f0.psnr_on(test) + 2.0
    pts, cols = f.bake_points(threshold=0.3)
    assert pts.shape == cols.shape and (len(pts) == 0 or np.all(pts >= f.lo.numpy() - 1e-6))


@pytest.mark.skipif(not CUDA, reason="needs CUDA")
def test_hash_grid_on_cuda():
    train, test, lo, hi = _sphere_views()
    be = VISUAL_MODELS.create("hash-grid", steps=300, rays_per_batch=4096)
    f = be.fit(train, lo, hi)
    assert f.psnr_on(test) > 22.0


@pytest.mark.skipif(not (CUDA and GSPLAT), reason="needs CUDA and gsplat")
def test_gsplat_on_cuda():
    from dream2real.visual.composite import BackgroundRender, render_arrangement

    train, test, lo, hi = _sphere_views()
    f = VISUAL_MODELS.create("gsplat", steps=500).fit(train, lo, hi)
    assert f.psnr_on(test) > 22.0
    pts, cols = f.bake_points()
    assert len(pts) > 100 and np.all(pts >= lo - 0.02) and np.all(pts <= hi + 0.02)
    intr, pose = test.intr, test.poses[0]
    grey = torch.full((intr.height, intr.width, 3), 0.5)
    rgb, _ = render_arrangement(BackgroundRender(grey, torch.full((intr.height, intr.width), 1.0), intr, pose),
                                [(f, np.eye(4))])
    m = torch.from_numpy(test.masks[0])
    assert float((rgb[m] - torch.from_numpy(test.images[0][test.masks[0]] / 255.0).float()).abs().mean()) < 0.1
