"""``hash-grid``: an Instant-NGP-style multiresolution hash encoding + tiny MLP (pure torch, CUDA).

No compiled extension is needed (tiny-cuda-nn would be faster but is hard to
install); the registry refuses it without CUDA because on two CPU cores it is
an order of magnitude slower than ``voxel-nerf`` for no gain in quality. It
shares the ray marching, mask-based alpha and training loop of the voxel field.
The class itself runs on any device, which is how the CPU tests exercise it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from dream2real.errors import UserError
from dream2real.visual.field import RadianceField
from dream2real.visual.views import Views, masked_points, supervised_rays

_PRIMES = (1, 2654435761, 805459861)


@dataclass
class HashGridConfig:
    levels: int = 12
    features: int = 2
    log2_table: int = 17
    base_resolution: int = 16
    max_resolution: int = 512
    hidden: int = 64
    occupancy_resolution: int = 96  # coarse grid used to skip empty samples
    density_resolution: int = 128  # density unit = box / this; samples every half unit
    steps: int = 3000
    lr: float = 1e-2
    lr_final_ratio: float = 0.1
    rays_per_batch: int = 8192
    margin: float = 0.01
    near: float = 0.05
    stop_before_vox: float = 1.5
    tv_weight: float = 0.0
    depth_weight: float = 0.0
    seed: int = 0
    time_limit_s: float | None = None
    device: str = "cuda"


class HashGridField(RadianceField, torch.nn.Module):
    def __init__(self, lo: np.ndarray, hi: np.ndarray, cfg: HashGridConfig, background: bool = False) -> None:
        torch.nn.Module.__init__(self)
        dev = torch.device(cfg.device)
        self.device = dev
        self.cfg = cfg
        self.lo = torch.tensor(lo, dtype=torch.float32, device=dev)
        self.hi = torch.tensor(hi, dtype=torch.float32, device=dev)
        ext = float((self.hi - self.lo).max())
        self.voxel_size = ext / cfg.density_resolution  # density unit; sampling at half of it
        self.step = self.voxel_size / 2
        self.near = cfg.near
        growth = np.exp((np.log(cfg.max_resolution) - np.log(cfg.base_resolution)) / max(cfg.levels - 1, 1))
        self.res = [int(np.floor(cfg.base_resolution * growth ** i)) for i in range(cfg.levels)]
        self.T = 2 ** cfg.log2_table
        g = torch.Generator().manual_seed(cfg.seed)
        self.tables = torch.nn.Parameter(
            (torch.rand(cfg.levels, self.T, cfg.features, generator=g) * 2 - 1).mul(1e-4).to(dev))
        d_in = cfg.levels * cfg.features
        self.mlp = torch.nn.Sequential(torch.nn.Linear(d_in, cfg.hidden), torch.nn.ReLU(),
                                       torch.nn.Linear(cfg.hidden, 4)).to(dev)
        self.far_color = torch.nn.Parameter(torch.zeros(3, device=dev)) if background else None
        n = cfg.occupancy_resolution
        self.occ = torch.ones((n, n, n), dtype=torch.bool, device=dev)
        self._primes = torch.tensor(_PRIMES, dtype=torch.int64, device=dev)

    def encode(self, p: torch.Tensor) -> torch.Tensor:
        x = ((p - self.lo) / (self.hi - self.lo)).clamp(0, 1)
        feats = []
        for lvl, r in enumerate(self.res):
            g = x * r
            g0 = g.floor().long().clamp(0, r - 1)
            f = g - g0
            acc = 0
            for corner in range(8):
                off = torch.tensor([(corner >> 2) & 1, (corner >> 1) & 1, corner & 1], device=p.device)
                c = g0 + off
                if (r + 1) ** 3 <= self.T:  # coarse levels: dense, collision free
                    idx = (c[:, 0] * (r + 1) + c[:, 1]) * (r + 1) + c[:, 2]
                else:
                    h = c * self._primes
                    idx = (h[:, 0] ^ h[:, 1] ^ h[:, 2]) % self.T
                w = torch.where(off.bool(), f, 1 - f).prod(-1)
                acc = acc + w[:, None] * self.tables[lvl][idx]
            feats.append(acc)
        return torch.cat(feats, -1)

    def query(self, p: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        out = self.mlp(self.encode(p))
        return F.softplus(out[:, 0] - 1.0), torch.sigmoid(out[:, 1:])

    def occupied(self, p: torch.Tensor) -> torch.Tensor:
        n = self.occ.shape[0]
        idx = ((p - self.lo) / (self.hi - self.lo) * (n - 1)).round().long()
        inside = ((idx >= 0) & (idx < n)).all(-1)
        idx = idx.clamp(0, n - 1)
        return inside & self.occ[idx[..., 0], idx[..., 1], idx[..., 2]]

    def seed_occupancy(self, points: np.ndarray | None, dilate: int = 3) -> None:
        if points is None or not len(points):
            return
        n = self.occ.shape[0]
        lo, hi = self.lo.cpu().numpy(), self.hi.cpu().numpy()
        idx = np.round((points - lo) / (hi - lo) * (n - 1)).astype(np.int64)
        idx = idx[np.all((idx >= 0) & (idx < n), axis=1)]
        occ = torch.zeros((n, n, n), dtype=torch.bool)
        occ[idx[:, 0], idx[:, 1], idx[:, 2]] = True
        occ = F.max_pool3d(occ[None, None].float(), 2 * dilate + 1, 1, dilate)[0, 0] > 0.5
        self.occ = occ.to(self.device)


def train_hash_grid(views: Views, bbox_min: np.ndarray, bbox_max: np.ndarray, cfg: HashGridConfig | None = None,
                    background: bool = False, init_points: np.ndarray | None = None) -> HashGridField:
    """Fit a hash-grid field; same supervision as :func:`dream2real.visual.voxel_nerf.train_voxel_nerf`."""
    from dream2real.visual.voxel_nerf import train_field

    cfg = cfg or HashGridConfig()
    torch.manual_seed(cfg.seed)
    lo = np.asarray(bbox_min, np.float64) - cfg.margin
    hi = np.asarray(bbox_max, np.float64) + cfg.margin
    if np.any(hi <= lo):
        raise UserError("empty bounding box for the hash-grid field")
    field = HashGridField(lo, hi, cfg, background)
    if init_points is None:
        init_points, _ = masked_points(views)
    field.seed_occupancy(init_points)
    rays = supervised_rays(views, lo, hi, cfg.near, cfg.stop_before_vox * field.voxel_size, cap_empty=not background)
    field.stats = train_field(field, list(field.parameters()), rays, cfg, not background)
    return field
