"""``gsplat``: 3D Gaussian splatting with the `gsplat` CUDA rasteriser (optional extra ``dream2real[gsplat]``).

Same supervision as ``voxel-nerf``: an object is trained with mask-based alpha
(premultiplied RGBA target; outside the mask the object must be empty, except
where the depth camera saw a nearer surface, which may hide it) and a
background ignores the pixels of the excluded objects and learns a far colour.
Gaussians start on the back-projected masked depth (one per point, isotropic,
the size of the local point spacing); gsplat's default strategy densifies and
prunes them. A masked pixel's expected depth is pulled to the observed depth
(``depth_weight``), which keeps colour on the surface.

`gsplat` (and CUDA) is needed only to train and render: this module imports it
lazily, and ``VISUAL_MODELS.create("gsplat")`` refuses with a one-line error
when it or a CUDA GPU is missing. Results are not bit-reproducible (the CUDA
kernels accumulate gradients with atomics), unlike the CPU back-ends.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from dream2real.errors import UserError
from dream2real.scan.camera import Intrinsics
from dream2real.visual.field import RadianceField
from dream2real.visual.rays import camera_rays, ray_box
from dream2real.visual.views import Views, masked_points


@dataclass
class GsplatConfig:
    steps: int = 3000
    max_init_points: int = 200_000  # back-projected points kept to start from (seeded subsample)
    lr_means: float = 1.6e-4  # times the box's diagonal, as in 3DGS
    lr_scales: float = 5e-3
    lr_quats: float = 1e-3
    lr_opacities: float = 5e-2
    lr_colors: float = 2.5e-3
    lr_far: float = 1e-2
    densify: bool = True  # gsplat's DefaultStrategy (clone / split / prune)
    refine_stop_frac: float = 0.5  # stop densifying after this fraction of the steps
    depth_weight: float = 0.01  # L1 of expected depth on masked pixels, in units of the box diagonal / 100
    stop_before: float = 0.003  # metres: outside the mask, emptiness is known only this far before the surface
    margin: float = 0.01
    near: float = 0.05
    seed: int = 0
    device: str = "cuda"


def _gsplat():
    try:
        import gsplat
    except ImportError as exc:  # the registry checks first; this covers direct use of the module
        raise UserError(f"the gsplat back-end needs the 'gsplat' package: pip install gsplat ({exc})") from None
    return gsplat


def _K(intr: Intrinsics, device) -> torch.Tensor:
    # gsplat puts pixel i's centre at i + 0.5, our cameras at i (cx = (W - 1) / 2): shift by half a pixel
    return torch.tensor([[intr.fx, 0.0, intr.cx + 0.5], [0.0, intr.fy, intr.cy + 0.5], [0.0, 0.0, 1.0]],
                        dtype=torch.float32, device=device)


class GaussianField(RadianceField):
    """Anisotropic Gaussians (means, log-scales, quaternions wxyz, opacity and colour logits) in the scan frame."""

    def __init__(self, params: dict[str, torch.Tensor], lo: np.ndarray, hi: np.ndarray, background: bool,
                 near: float = 0.05, device: str = "cuda") -> None:
        self.device = torch.device(device)
        self.params = {k: v.to(self.device) for k, v in params.items()}
        self.lo = torch.tensor(lo, dtype=torch.float32, device=self.device)
        self.hi = torch.tensor(hi, dtype=torch.float32, device=self.device)
        self.voxel_size = float((self.hi - self.lo).norm()) / 100  # depth loss unit
        self.step = self.voxel_size
        self.near = near
        self.far_color = torch.zeros(3, device=self.device) if background else None

    def query(self, p: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        raise NotImplementedError("Gaussians are rasterised, not queried along rays")

    def rasterize(self, intr: Intrinsics, world_to_cams: torch.Tensor, params: dict[str, torch.Tensor] | None = None
                  ) -> tuple[torch.Tensor, torch.Tensor, dict]:
        """(C, 4, 4) world-to-camera (OpenCV) -> premultiplied rgb (C, H, W, 3), alpha (C, H, W), expected
        z-depth in the last channel of the first output's 4 (gsplat's ``RGB+ED``), and gsplat's info."""
        p = self.params if params is None else params
        C = len(world_to_cams)
        # gsplat appends the depth channel's (zero) background itself
        bg = None if self.far_color is None else torch.sigmoid(self.far_color)[None].expand(C, 3)
        out, alpha, info = _gsplat().rasterization(
            p["means"], p["quats"], torch.exp(p["scales"]), torch.sigmoid(p["opacities"]), torch.sigmoid(p["colors"]),
            world_to_cams, _K(intr, self.device)[None].expand(C, 3, 3), intr.width, intr.height,
            near_plane=self.near, render_mode="RGB+ED", backgrounds=bg, packed=False)
        return out, alpha[..., 0], info

    def render(self, intr: Intrinsics, cam_to_world: np.ndarray, field_to_world: np.ndarray | None = None,
               t_far: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """As :meth:`RadianceField.render`; ``t_far`` hides the Gaussians behind that depth (per pixel)."""
        w2c = np.linalg.inv(np.asarray(cam_to_world, np.float64))
        if field_to_world is not None:
            w2c = w2c @ np.asarray(field_to_world, np.float64)  # moving the field = moving the camera back
        with torch.no_grad():
            out, alpha, _ = self.rasterize(intr, torch.tensor(w2c, dtype=torch.float32, device=self.device)[None])
        rgb, depth, alpha = out[0, ..., :3], out[0, ..., 3], alpha[0]
        if t_far is not None:
            hidden = depth > t_far.to(self.device).view(intr.height, intr.width)
            rgb = torch.where(hidden[..., None], torch.zeros_like(rgb), rgb)
            alpha = torch.where(hidden, torch.zeros_like(alpha), alpha)
        depth = torch.where(alpha > 1e-3, depth, torch.zeros_like(depth))
        return rgb.cpu(), alpha.cpu(), depth.cpu()

    def render_rays(self, o, d, t_far=None, field_to_world=None, chunk: int = 32768):
        raise NotImplementedError("Gaussian fields render whole images: use render()")

    def psnr_on(self, views: Views, stop_before: float = 0.003) -> float:
        """Held-out PSNR (dB) over the pixels whose ray crosses the box, supervised as in training."""
        se, n = 0.0, 0
        for i in range(len(views)):
            rgb, alpha, depth = self.render(views.intr, views.poses[i])
            target, keep = _targets(_view_tensors(views, i, "cpu"), self.far_color is None, depth, stop_before)
            o, d = camera_rays(views.intr, views.poses[i])
            _, _, hit = ray_box(o, d, self.lo.cpu(), self.hi.cpu(), self.near)
            keep = keep & hit.view(keep.shape)
            se += float(((rgb.clamp(0, 1) - target) ** 2)[keep].sum())
            n += int(keep.sum())
        return float(10 * np.log10(1.0 / max(se / max(3 * n, 1), 1e-12)))

    def bake_points(self, threshold: float = 0.5, spacing: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Centres and colours of the Gaussians at least ``threshold`` opaque (``spacing`` is unused)."""
        keep = torch.sigmoid(self.params["opacities"]) > threshold
        pts = self.params["means"][keep].detach().cpu().numpy().astype(np.float32)
        cols = torch.sigmoid(self.params["colors"][keep]).detach().cpu().numpy().astype(np.float32)
        return pts, cols

    @property
    def num_gaussians(self) -> int:
        return int(len(self.params["means"]))

    def save(self, path) -> None:
        d = {k: v.detach().cpu().numpy() for k, v in self.params.items()}
        d.update(lo=self.lo.cpu().numpy(), hi=self.hi.cpu().numpy(), near=np.array([self.near]))
        if self.far_color is not None:
            d["far_color"] = self.far_color.detach().cpu().numpy()
        np.savez_compressed(path, **d)

    @classmethod
    def load(cls, path, device: str = "cuda") -> GaussianField:
        with np.load(path) as z:
            a = {k: z[k] for k in z.files}
        params = {k: torch.from_numpy(a[k]) for k in ("means", "quats", "scales", "opacities", "colors")}
        f = cls(params, a["lo"], a["hi"], "far_color" in a, float(a["near"][0]), device)
        if "far_color" in a:
            f.far_color = torch.from_numpy(a["far_color"]).to(f.device)
        return f


def _view_tensors(views: Views, i: int, device) -> dict[str, torch.Tensor | None]:
    def t(a, dtype):
        return None if a is None else torch.from_numpy(np.ascontiguousarray(a[i])).to(device=device, dtype=dtype)

    return {"rgb": t(views.images, torch.float32) / 255.0, "mask": t(views.masks, torch.bool),
            "depth": t(views.depths, torch.float32), "ignore": t(views.ignore, torch.bool)}


def _targets(v: dict[str, torch.Tensor | None], object_mode: bool, rendered_depth: torch.Tensor, stop_before: float
             ) -> tuple[torch.Tensor, torch.Tensor]:
    """Target colour (premultiplied for objects) and the supervised pixels of one view.

    Outside an object's mask the target is empty, but where the depth camera saw a surface in front
    of what the field renders there, the field may be hidden behind it: those pixels are not supervised.
    """
    rgb, m = v["rgb"], v["mask"]
    keep = torch.ones_like(m) if v["ignore"] is None else ~v["ignore"]
    if not object_mode:
        return rgb, keep
    if v["depth"] is not None:
        obs = v["depth"]
        keep = keep & ~((~m) & (obs > 0) & (rendered_depth > obs - stop_before))
    return rgb * m[..., None], keep


def train_gsplat(views: Views, bbox_min: np.ndarray, bbox_max: np.ndarray, cfg: GsplatConfig | None = None,
                 background: bool = False, init_points: np.ndarray | None = None,
                 init_colors: np.ndarray | None = None) -> GaussianField:
    """Fit Gaussians to posed RGB(-D) views (one full view per step). The result's ``stats`` holds timings."""
    import time

    from scipy.spatial import cKDTree

    _gsplat()  # fail early, before any work, if the package is missing
    cfg = cfg or GsplatConfig()
    dev = torch.device(cfg.device)
    lo = np.asarray(bbox_min, np.float64) - cfg.margin
    hi = np.asarray(bbox_max, np.float64) + cfg.margin
    if np.any(hi <= lo):
        raise UserError("empty bounding box for the gsplat field")
    if init_points is None:
        init_points, init_colors = masked_points(views)
    inside = np.all((init_points >= lo) & (init_points <= hi), axis=1)
    pts, cols = np.asarray(init_points)[inside], np.asarray(init_colors)[inside]
    if len(pts) < 4:
        raise UserError("gsplat needs depth points of the object inside its box to start from; none were found")
    rng = np.random.default_rng(cfg.seed)
    if len(pts) > cfg.max_init_points:
        sel = np.sort(rng.choice(len(pts), cfg.max_init_points, replace=False))
        pts, cols = pts[sel], cols[sel]
    nn = cKDTree(pts).query(pts, k=4)[0][:, 1:].mean(1)
    n = len(pts)
    params = {
        "means": torch.tensor(pts, dtype=torch.float32),
        "scales": torch.log(torch.tensor(np.maximum(nn, 1e-4), dtype=torch.float32))[:, None].repeat(1, 3),
        "quats": torch.tensor([[1.0, 0.0, 0.0, 0.0]]).repeat(n, 1),
        "opacities": torch.zeros(n),  # logit: half opaque
        "colors": torch.logit(torch.tensor(cols, dtype=torch.float32).clamp(0.02, 0.98)),
    }
    field = GaussianField(params, lo, hi, background, cfg.near, cfg.device)
    extent = float(np.linalg.norm(hi - lo))
    plist = torch.nn.ParameterDict({k: torch.nn.Parameter(v) for k, v in field.params.items()})
    lrs = {"means": cfg.lr_means * extent, "scales": cfg.lr_scales, "quats": cfg.lr_quats,
           "opacities": cfg.lr_opacities, "colors": cfg.lr_colors}
    optim = {k: torch.optim.Adam([plist[k]], lr=lrs[k], eps=1e-15) for k in plist}
    extra = []
    if field.far_color is not None:
        field.far_color.requires_grad_(True)
        extra = [torch.optim.Adam([field.far_color], lr=cfg.lr_far)]
    strategy = state = None
    if cfg.densify:
        from gsplat.strategy import DefaultStrategy

        strategy = DefaultStrategy(refine_stop_iter=int(cfg.steps * cfg.refine_stop_frac), verbose=False)
        strategy.check_sanity(plist, optim)
        state = strategy.initialize_state(scene_scale=extent / 2)
    w2c = torch.tensor(np.linalg.inv(views.poses), dtype=torch.float32, device=dev)
    vt = [_view_tensors(views, i, dev) for i in range(len(views))]
    gen = torch.Generator().manual_seed(cfg.seed)
    decay = 0.01 ** (1.0 / max(cfg.steps, 1))  # means' learning rate decays 100x, as in 3DGS
    t0 = time.perf_counter()
    loss_v = float("nan")
    for step in range(cfg.steps):
        i = int(torch.randint(0, len(views), (1,), generator=gen))
        v = vt[i]
        out, alpha, info = field.rasterize(views.intr, w2c[i:i + 1], dict(plist))
        if strategy is not None:
            strategy.step_pre_backward(plist, optim, state, step, info)
        rgb, depth, alpha = out[0, ..., :3], out[0, ..., 3], alpha[0]
        target, keep = _targets(v, not background, depth.detach(), cfg.stop_before)
        w = keep.float()
        loss = (((rgb - target) ** 2).sum(-1) * w).sum() / (3 * w.sum()).clamp_min(1)
        if not background:  # mask-based alpha
            loss = loss + ((alpha - v["mask"].float()) ** 2 * w).sum() / w.sum().clamp_min(1)
        if cfg.depth_weight > 0 and v["depth"] is not None:
            sel = (v["depth"] > 0) & keep & (v["mask"] if not background else torch.ones_like(keep))
            if bool(sel.any()):
                loss = loss + cfg.depth_weight * F.l1_loss(depth[sel], v["depth"][sel]) / field.voxel_size
        for o in (*optim.values(), *extra):
            o.zero_grad(set_to_none=True)
        loss.backward()
        for o in (*optim.values(), *extra):
            o.step()
        for g in optim["means"].param_groups:
            g["lr"] *= decay
        if strategy is not None:
            strategy.step_post_backward(plist, optim, state, step, info, packed=False)
        loss_v = float(loss.detach())
    if dev.type == "cuda":
        torch.cuda.synchronize()  # the kernels run asynchronously: time them to the end
    field.params = {k: v.detach() for k, v in plist.items()}
    if field.far_color is not None:
        field.far_color = field.far_color.detach()
    field.stats = {"train_s": time.perf_counter() - t0, "steps": cfg.steps, "final_loss": loss_v,
                   "gaussians": field.num_gaussians}
    return field
