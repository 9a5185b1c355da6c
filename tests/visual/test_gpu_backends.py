"""GPU back-ends: a clear error without CUDA; the hash-grid code itself runs anywhere (tiny CPU smoke test)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import torch

from dream2real.errors import UserError
from dream2real.visual import VISUAL_MODELS, require_cuda

CUDA = torch.cuda.is_available()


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
