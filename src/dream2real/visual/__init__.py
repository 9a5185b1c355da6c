"""Radiance-field visual models (the paper's NeRFs) and baking them for the candidate renderer.

Back-ends, chosen by name from :data:`VISUAL_MODELS`:

- ``voxel-nerf`` (CPU, torch): dense voxel density + colour, trilinear, seeded
  from the scan's geometry, trained with mask-based alpha (see ``views``).
- ``hash-grid`` (CUDA, torch): Instant-NGP-style multiresolution hash encoding;
  refused with a clear error where CUDA is absent.
- ``gsplat`` (CUDA, optional extra ``dream2real[gsplat]``): 3D Gaussian splatting with the
  gsplat rasteriser; refused with a clear error where gsplat or CUDA is absent.

Each factory returns a :class:`VisualModelBackend`; ``fit`` turns :class:`Views`
into a :class:`RadianceField` with ``render``, ``bake_points`` and ``psnr_on``.
Torch is imported only when a back-end is used, not when this package is, and
gsplat only when its back-end trains. ``dream2real.visual.points`` turns the
fields (or the perception models) into the coloured points imagination renders.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from dream2real.errors import UserError
from dream2real.registry import Registry

if TYPE_CHECKING:
    import numpy as np

    from dream2real.visual.field import RadianceField
    from dream2real.visual.views import Views


class VisualModelBackend:
    """Fits a radiance field to posed views of one object (or of the background)."""

    name = ""
    device = "cpu"

    def fit(self, views: Views, bbox_min: np.ndarray, bbox_max: np.ndarray, init_sdf=None,
            background: bool = False) -> RadianceField:
        raise NotImplementedError


VISUAL_MODELS: Registry[VisualModelBackend] = Registry("visual model")


def _config(backend: str, cls: type, cfg: dict[str, Any]) -> Any:
    """The back-end's config dataclass from keyword options; an unknown option is a one-line UserError."""
    try:
        return cls(**cfg)
    except TypeError as exc:
        raise UserError(f"{backend}: {exc}") from None


class _VoxelNerf(VisualModelBackend):
    name = "voxel-nerf"

    def __init__(self, **cfg: Any) -> None:
        from dream2real.visual.voxel_nerf import VoxelNerfConfig, background_config

        self._cfg, self._bg = cfg, background_config
        self.cfg = _config(self.name, VoxelNerfConfig, cfg)

    def fit(self, views, bbox_min, bbox_max, init_sdf=None, background=False):
        from dream2real.visual.voxel_nerf import train_voxel_nerf

        cfg = self._bg(**self._cfg) if background else self.cfg
        return train_voxel_nerf(views.images, views.masks, views.poses, views.intr, bbox_min, bbox_max, init_sdf,
                                cfg, depths=views.depths, ignore=views.ignore, background=background)


def require_cuda(backend: str, package: str | None = None, extra: str | None = None) -> None:
    """Raise a one-line UserError naming everything a GPU back-end lacks here: its package and/or CUDA.

    The package is looked up without importing it (importing gsplat compiles or loads CUDA code).
    """
    import importlib.util

    missing = []
    if package is not None and importlib.util.find_spec(package) is None:
        how = f"pip install {package}" + (f", or pip install 'dream2real[{extra}]'" if extra else "")
        missing.append(f"the {package!r} package ({how})")
    import torch

    if not torch.cuda.is_available():
        missing.append(f"a CUDA GPU and torch built with CUDA (none here; torch {torch.__version__})")
    if missing:
        raise UserError(f"visual model {backend!r} needs {' and '.join(missing)}; "
                        f"choose 'voxel-nerf', which runs on the CPU")


class _HashGrid(VisualModelBackend):
    name = "hash-grid"
    device = "cuda"

    def __init__(self, **cfg: Any) -> None:
        require_cuda(self.name)
        from dream2real.visual.hash_grid import HashGridConfig

        self.cfg = _config(self.name, HashGridConfig, cfg)

    def fit(self, views, bbox_min, bbox_max, init_sdf=None, background=False):
        from dream2real.visual.hash_grid import train_hash_grid

        return train_hash_grid(views, bbox_min, bbox_max, self.cfg, background)


class _Gsplat(VisualModelBackend):
    name = "gsplat"
    device = "cuda"

    def __init__(self, **cfg: Any) -> None:
        require_cuda(self.name, "gsplat", extra="gsplat")
        from dream2real.visual.gsplat_field import GsplatConfig

        self.cfg = _config(self.name, GsplatConfig, cfg)

    def fit(self, views, bbox_min, bbox_max, init_sdf=None, background=False):
        from dream2real.visual.gsplat_field import train_gsplat

        return train_gsplat(views, bbox_min, bbox_max, self.cfg, background)


VISUAL_MODELS.register("voxel-nerf")(_VoxelNerf)
VISUAL_MODELS.register("hash-grid")(_HashGrid)
VISUAL_MODELS.register("gsplat")(_Gsplat)


def __getattr__(name: str):
    # convenience re-exports, imported lazily so that `import dream2real.visual` stays light
    lazy = {
        "VoxelNerfConfig": "voxel_nerf", "VoxelRadianceField": "voxel_nerf", "train_voxel_nerf": "voxel_nerf",
        "background_config": "voxel_nerf", "Views": "views", "RadianceField": "field",
        "render_arrangement": "composite", "render_background": "composite", "psnr": "metrics", "ssim": "metrics",
        "fit_object_nerf": "scene", "fit_background_nerf": "scene", "object_views": "scene",
        "POINT_MODELS": "points", "scene_points": "points", "mesh_points": "points",
    }
    if name in lazy:
        import importlib

        return getattr(importlib.import_module(f"dream2real.visual.{lazy[name]}"), name)
    raise AttributeError(name)
