"""``voxel-nerf``: a dense voxel radiance field trained on the CPU (DVGO / Plenoxels style).

One grid of 4 channels (density logit, RGB logits), trilinear lookups, view
independent colour (the scenes are diffuse; view dependence costs time and
overfits 20-odd views). Training is fast on two cores because

- density starts from the scan's geometry (TSDF field and/or back-projected
  depth), so only a thin shell is optimised, and samples in cells the
  occupancy grid marks empty are skipped (recomputed every few steps);
- only rays that cross the field's box are kept, and the colour grid starts
  from the observed colours of the back-projected points;
- samples are laid out ray after ray (no padding to the longest ray), and a
  gradient-free density pass drops those behind an opaque surface before the
  differentiable one (early ray termination).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from dream2real.errors import UserError
from dream2real.scan.camera import Intrinsics
from dream2real.visual.field import RadianceField
from dream2real.visual.views import RayBatch, Views, masked_points, supervised_rays


@dataclass
class VoxelNerfConfig:
    resolution: int = 64  # voxels along the box's longest side (used unless voxel_size is set)
    voxel_size: float | None = None  # metres; overrides resolution (background fields)
    max_voxels: int = 4_000_000  # refuse boxes whose grid would be larger (memory, time)
    steps: int = 400
    lr: float = 0.2
    lr_final_ratio: float = 0.1  # exponential decay to lr * ratio at the last step
    rays_per_batch: int = 4096
    step_ratio: float = 0.5  # sample spacing along a ray, in voxels
    near: float = 0.05  # metres; otherwise rays start and end where they cross the box
    margin: float = 0.01  # metres added around the box given by the caller
    stop_before_vox: float = 1.5  # empty rays stop this many voxels before the observed surface
    tv_weight: float = 1e-4  # total variation of density (smooths unseen parts)
    # keeps each ray's opacity on the depth camera's surface (RadianceField.march_depth), so colour lands on
    # the surface instead of view-specific fog and generalises to unseen views (+0.9 dB held-out on the
    # printed cookie box); rays without a depth reading are unaffected
    depth_weight: float = 0.01
    occupancy_every: int = 50
    occupancy_threshold: float = 1e-3  # one-voxel opacity below which a cell is skipped
    init_dilate_vox: int = 2  # how far around the initial geometry density may grow at first
    init_grow: bool = True  # seed the cells around the geometry too (see _init_grid)
    init_density: float = 0.0  # density logit of the initial geometry (one-voxel opacity 0.5: easy to carve)
    empty_density: float = -7.0  # elsewhere (one-voxel opacity ~ 1e-3)
    seed: int = 0
    time_limit_s: float | None = None  # stop early after this long (the step count is the normal stop)
    device: str = "cpu"


def background_config(**overrides) -> VoxelNerfConfig:
    """Defaults for a background (support + other objects) field: fixed voxel size, longer training."""
    base = dict(voxel_size=0.005, steps=600, rays_per_batch=8192, margin=0.02)
    base.update(overrides)
    return VoxelNerfConfig(**base)


class VoxelRadianceField(RadianceField):
    """Dense density + colour grid on the box [lo, hi] (scan / world frame)."""

    def __init__(self, lo: np.ndarray, hi: np.ndarray, voxel_size: float, step_ratio: float = 0.5,
                 background: bool = False, near: float = 0.05, device: str = "cpu") -> None:
        self.device = torch.device(device)
        self.voxel_size = float(voxel_size)
        dims = np.maximum(np.ceil((np.asarray(hi) - np.asarray(lo)) / voxel_size).astype(int) + 1, 2)
        self.dims = tuple(int(x) for x in dims)
        self.lo = torch.tensor(lo, dtype=torch.float32, device=self.device)
        self.hi = self.lo + voxel_size * (torch.tensor(self.dims, dtype=torch.float32, device=self.device) - 1)
        self.step = step_ratio * self.voxel_size
        self.near = near
        self.grid = torch.zeros((1, 4, *self.dims), device=self.device)
        self.occ = torch.ones(self.dims, dtype=torch.bool, device=self.device)
        self.far_color = torch.zeros(3, device=self.device) if background else None

    # ------------------------------------------------------------- field
    def _norm(self, p: torch.Tensor) -> torch.Tensor:
        # grid_sample wants (x, y, z) -> (W, H, D) = our (k, j, i) order, in [-1, 1]
        g = (p - self.lo) / (self.hi - self.lo) * 2 - 1
        return g.flip(-1)

    def query(self, p: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        v = F.grid_sample(self.grid, self._norm(p).view(1, 1, 1, -1, 3), mode="bilinear",
                          padding_mode="border", align_corners=True).view(4, -1)
        return F.softplus(v[0]), torch.sigmoid(v[1:].T)

    def query_density(self, p: torch.Tensor) -> torch.Tensor:
        v = F.grid_sample(self.grid[:, :1], self._norm(p).view(1, 1, 1, -1, 3), mode="bilinear",
                          padding_mode="border", align_corners=True).view(-1)
        return F.softplus(v)

    def occupied(self, p: torch.Tensor) -> torch.Tensor:
        # one flat lookup into the grid padded with an empty cell all round (no per-axis bounds tests);
        # the cell indices are small integers, exact in float32, so the flattening is a matmul
        occ = getattr(self, "_occ_pad", None)
        if occ is None or occ[1] is not self.occ:
            occ = (F.pad(self.occ[None, None].float(), (1, 1, 1, 1, 1, 1))[0, 0] > 0.5).reshape(-1), self.occ
            self._occ_pad = occ
        D = torch.tensor(self.dims, dtype=p.dtype, device=p.device)
        idx = torch.round((p - self.lo) / self.voxel_size + 1).clamp_(min=torch.zeros_like(D), max=D + 1)
        strides = torch.tensor([(self.dims[1] + 2) * (self.dims[2] + 2), self.dims[2] + 2, 1], dtype=p.dtype,
                               device=p.device)
        return occ[0][(idx @ strides).long()]

    def update_occupancy(self, threshold: float, keep: torch.Tensor | None = None) -> None:
        with torch.no_grad():
            alpha = 1 - torch.exp(-F.softplus(self.grid[0, 0]))
            occ = alpha > threshold
            if keep is not None:
                occ |= keep
            # a trilinear sample reads the 8 corners around it: grow by one cell
            self.occ = F.max_pool3d(occ[None, None].float(), 3, stride=1, padding=1)[0, 0] > 0.5

    @property
    def num_voxels(self) -> int:
        return int(np.prod(self.dims))

    # ------------------------------------------------------------- persistence
    def state_dict(self) -> dict[str, np.ndarray]:
        d = {"grid": self.grid.cpu().numpy(), "occ": self.occ.cpu().numpy(), "lo": self.lo.cpu().numpy(),
             "voxel_size": np.array([self.voxel_size]), "step": np.array([self.step]),
             "near": np.array([self.near])}
        if self.far_color is not None:
            d["far_color"] = self.far_color.cpu().numpy()
        return d

    def save(self, path) -> None:
        np.savez_compressed(path, **self.state_dict())

    @classmethod
    def load(cls, path, device: str = "cpu") -> VoxelRadianceField:
        with np.load(path) as z:
            a = {k: z[k] for k in z.files}
        vs = float(a["voxel_size"][0])
        dims = np.array(a["grid"].shape[2:])
        f = cls(a["lo"], a["lo"] + vs * (dims - 1), vs, float(a["step"][0]) / vs, "far_color" in a,
                float(a["near"][0]), device)
        f.grid = torch.from_numpy(a["grid"]).to(f.device)
        f.occ = torch.from_numpy(a["occ"]).to(f.device)
        # the saved grid's shape is the truth (recomputing it from the box can round up by a cell)
        f.dims = tuple(int(x) for x in dims)
        f.hi = f.lo + vs * (torch.tensor(f.dims, dtype=torch.float32, device=f.device) - 1)
        if "far_color" in a:
            f.far_color = torch.from_numpy(a["far_color"]).to(f.device)
        return f


# ----------------------------------------------------------------- training
def _init_grid(field: VoxelRadianceField, cfg: VoxelNerfConfig, init_sdf, init_points, init_colors
               ) -> torch.Tensor | None:
    """Seed density from geometry and colour from observed points. Returns the seeded cells (or None)."""
    dims = field.dims
    seeded = torch.zeros(dims, dtype=torch.bool)
    have = False
    lo = field.lo.cpu().numpy()
    if init_sdf is not None:
        axes = [lo[k] + field.voxel_size * np.arange(dims[k]) for k in range(3)]
        g = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        sd = init_sdf.query(g).reshape(dims)
        seeded |= torch.from_numpy(sd < 0.5 * field.voxel_size)
        have = True
    col_sum = torch.zeros(3, *dims)
    col_n = torch.zeros(dims)
    if init_points is not None and len(init_points):
        idx = np.round((np.asarray(init_points, np.float64) - lo) / field.voxel_size).astype(np.int64)
        ok = np.all((idx >= 0) & (idx < np.array(dims)), axis=1)
        idx = torch.from_numpy(idx[ok])
        flat = (idx[:, 0] * dims[1] + idx[:, 1]) * dims[2] + idx[:, 2]
        hit = torch.zeros(int(np.prod(dims)), dtype=torch.bool)
        hit[flat] = True
        seeded |= hit.view(dims)
        have = True
        if init_colors is not None:
            c = torch.from_numpy(np.asarray(init_colors, np.float32)[ok])
            col_n.view(-1).index_add_(0, flat, torch.ones(len(flat)))
            for k in range(3):
                col_sum[k].view(-1).index_add_(0, flat, c[:, k])
    grid = torch.zeros(1, 4, *dims)
    if have:
        # density logits are interpolated before the activation: a lone seeded corner among empty ones
        # would interpolate to ~empty, so seed a one-cell-thick neighbourhood of the geometry
        solid = F.max_pool3d(seeded[None, None].float(), 3, 1, 1)[0, 0] > 0.5 if cfg.init_grow else seeded
        grid[0, 0] = cfg.empty_density
        grid[0, 0][solid] = cfg.init_density
    else:  # no geometry: a faint fog everywhere that training carves
        grid[0, 0] = math.log(math.expm1(0.01))
    if col_n.sum() > 0:
        # exact mean colour where points fell; a blurred spread of it in the cells around them
        exact = col_sum / col_n.clamp_min(1)
        num, den = col_sum[None], col_n[None, None]
        for _ in range(3):
            num, den = F.avg_pool3d(num, 3, 1, 1), F.avg_pool3d(den, 3, 1, 1)
        spread = num[0] / den[0].clamp_min(1e-9)
        mean = torch.where(col_n[None] > 0, exact, spread).clamp(0.02, 0.98)
        grid[0, 1:] = torch.where(den[0] > 0, torch.logit(mean), torch.zeros_like(mean))
    field.grid = grid.to(field.device)
    if not have:
        return None
    keep = F.max_pool3d(seeded[None, None].float(), 2 * cfg.init_dilate_vox + 1, 1, cfg.init_dilate_vox)[0, 0] > 0.5
    return keep.to(field.device)


def _tv(density: torch.Tensor) -> torch.Tensor:
    return ((density[1:] - density[:-1]) ** 2).mean() + ((density[:, 1:] - density[:, :-1]) ** 2).mean() + \
        ((density[:, :, 1:] - density[:, :, :-1]) ** 2).mean()


def train_field(field: RadianceField, params: list[torch.Tensor], rays: RayBatch, cfg, object_mode: bool,
                on_step=None) -> dict[str, float]:
    """The training loop shared by the voxel and hash-grid fields. Returns timing / loss stats."""
    if len(rays) == 0:
        raise UserError("no training ray crosses the field's box: check the poses, masks and bounding box")
    gen = torch.Generator().manual_seed(cfg.seed)
    opt = torch.optim.Adam(params, lr=cfg.lr, betas=(0.9, 0.99))
    decay = cfg.lr_final_ratio ** (1.0 / max(cfg.steps, 1))
    dev = field.device
    t0 = time.perf_counter()
    loss_v = float("nan")
    done = 0
    for step in range(cfg.steps):
        idx = torch.randint(0, len(rays), (min(cfg.rays_per_batch, len(rays)),), generator=gen)
        b = rays.take(idx)
        o, d = b.origins.to(dev), b.dirs.to(dev)
        tn = b.t_near.to(dev)
        tf = b.t_far.to(dev)
        jitter = torch.rand(len(idx), generator=gen).to(dev)
        a_t = b.alpha.to(dev)
        d_t = b.depth.to(dev)
        rgb, acc, dep, spread = field.march_depth(o, d, tn, tf, jitter, d_t if cfg.depth_weight > 0 else None)
        if object_mode:  # mask-based alpha: RGBA target, premultiplied colour
            loss = F.mse_loss(rgb, b.rgb.to(dev) * a_t[:, None]) + F.mse_loss(acc, a_t)
        else:
            loss = F.mse_loss(rgb, b.rgb.to(dev))
        if cfg.depth_weight > 0:
            # the rays that see the field's surface: masked ones (objects), all unignored ones (background)
            sel = ((a_t > 0.5) if object_mode else torch.ones_like(a_t, dtype=torch.bool)) & (d_t > 0)
            loss = loss + cfg.depth_weight * (spread * sel).sum() / sel.sum().clamp_min(1)
        reg = field.regulariser() if hasattr(field, "regulariser") else None
        if reg is not None and cfg.tv_weight > 0:
            loss = loss + cfg.tv_weight * reg
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        for g in opt.param_groups:
            g["lr"] *= decay
        loss_v = float(loss.detach())
        done = step + 1
        if on_step is not None:
            on_step(step)
        if cfg.time_limit_s is not None and time.perf_counter() - t0 > cfg.time_limit_s:
            break
    return {"train_s": time.perf_counter() - t0, "steps": done, "final_loss": loss_v, "rays": len(rays)}


class _GridField(VoxelRadianceField):
    """The trainable view of a voxel field (the grid is a leaf tensor; TV on density)."""

    def regulariser(self) -> torch.Tensor:
        # only where samples are taken: elsewhere TV would drag (Adam-normalised) empty cells up
        return _tv(torch.where(self.occ, self.grid[0, 0], self.grid[0, 0].detach()))


def train_voxel_nerf(images: np.ndarray, masks: np.ndarray, poses: np.ndarray, intr: Intrinsics,
                     bbox_min: np.ndarray, bbox_max: np.ndarray, init_sdf=None,
                     cfg: VoxelNerfConfig | None = None, *, depths: np.ndarray | None = None,
                     ignore: np.ndarray | None = None, init_points: np.ndarray | None = None,
                     init_colors: np.ndarray | None = None, background: bool = False) -> VoxelRadianceField:
    """Fit a voxel radiance field to posed RGB views.

    ``masks`` (V, H, W) bool are the field's pixels. An object field
    (``background=False``) is trained with mask-based alpha (RGBA targets,
    empty outside the mask in front of the observed depth). A background field
    is trained on colour only, ignoring ``ignore`` pixels (the excluded objects).
    ``init_sdf`` (a perception ``VoxelField``) and/or ``init_points`` (e.g.
    back-projected masked depth; taken from ``depths`` when not given) seed the
    density; without either the field starts as uniform fog.
    The result's ``stats`` holds training time, steps and ray count.
    """
    cfg = cfg or VoxelNerfConfig()
    views = Views(np.asarray(images), np.asarray(masks, bool), np.asarray(poses, np.float64), intr,
                  None if depths is None else np.asarray(depths, np.float32),
                  None if ignore is None else np.asarray(ignore, bool))
    torch.manual_seed(cfg.seed)
    lo = np.asarray(bbox_min, np.float64) - cfg.margin
    hi = np.asarray(bbox_max, np.float64) + cfg.margin
    if np.any(hi <= lo):
        raise UserError(f"empty bounding box {np.round(bbox_min, 3).tolist()} .. {np.round(bbox_max, 3).tolist()}")
    vs = cfg.voxel_size or float((hi - lo).max() / cfg.resolution)
    n_vox = np.prod(np.ceil((hi - lo) / vs) + 1)
    if n_vox > cfg.max_voxels:
        raise UserError(f"a {vs * 1000:.1f} mm grid over a {np.round(hi - lo, 2).tolist()} m box needs "
                        f"{n_vox:.3g} voxels (limit {cfg.max_voxels:.3g}); raise voxel_size or shrink the box")
    field = _GridField(lo, hi, vs, cfg.step_ratio, background, cfg.near, cfg.device)
    if init_points is None and depths is not None:
        init_points, init_colors = masked_points(views)
    keep = _init_grid(field, cfg, init_sdf, init_points, init_colors)
    field.update_occupancy(cfg.occupancy_threshold, keep)
    rays = supervised_rays(views, field.lo.cpu().numpy(), field.hi.cpu().numpy(), cfg.near,
                           cfg.stop_before_vox * vs, cap_empty=not background)
    field.grid.requires_grad_(True)
    # cells that no sample reads get no update (Adam would otherwise move them with stale momentum)
    field.grid.register_hook(lambda g: g * field.occ.to(g.dtype))
    params = [field.grid]
    if field.far_color is not None:
        field.far_color.requires_grad_(True)
        params.append(field.far_color)

    def on_step(step: int) -> None:
        if (step + 1) % cfg.occupancy_every == 0:
            # seeded cells stay live for the first half so that density can move within the shell
            field.update_occupancy(cfg.occupancy_threshold, keep if step < cfg.steps // 2 else None)

    stats = train_field(field, params, rays, cfg, not background, on_step)
    field.grid = field.grid.detach()
    if field.far_color is not None:
        field.far_color = field.far_color.detach()
    field.update_occupancy(cfg.occupancy_threshold)
    out = VoxelRadianceField.__new__(VoxelRadianceField)
    out.__dict__.update(field.__dict__)
    out.stats = stats
    return out
