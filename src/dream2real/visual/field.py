"""Shared volume rendering for radiance fields (voxel grid on the CPU, hash grid on a GPU).

A field answers ``query(points) -> (density, rgb)`` in its own frame, where
density is optical thickness per voxel length (so it does not depend on the
scene's scale). Rendering marches evenly spaced samples between the ray's
entry into the field's box and ``t_far``, skipping samples in cells the
occupancy grid marks empty (most of them), and alpha-composites the rest.
Colours are returned *premultiplied* by alpha, so an object field composites
over anything with ``out = rgb + (1 - alpha) * behind``.
"""

from __future__ import annotations

import numpy as np
import torch

from dream2real.scan.camera import Intrinsics
from dream2real.visual.rays import camera_rays, ray_box, transform_rays


class RadianceField:
    """Base class: subclasses set ``lo``, ``hi``, ``voxel_size``, ``step`` and implement ``query``."""

    lo: torch.Tensor  # (3,) box of the field, in its own (scan) frame
    hi: torch.Tensor
    voxel_size: float  # density unit length (metres)
    step: float  # sample spacing along t (metres of z-depth scale)
    far_color: torch.Tensor | None = None  # background fields: colour of rays that leave the box
    near: float = 0.05
    device: torch.device = torch.device("cpu")

    # ------------------------------------------------------------- to implement
    def query(self, p: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(M, 3) points -> (M,) density per voxel length (>= 0) and (M, 3) rgb in [0, 1]."""
        raise NotImplementedError

    def query_density(self, p: torch.Tensor) -> torch.Tensor:
        """(M, 3) points -> (M,) density only (subclasses may do it more cheaply than :meth:`query`)."""
        return self.query(p)[0]

    def occupied(self, p: torch.Tensor) -> torch.Tensor:
        """(M,) bool: cells that may hold density (others are skipped)."""
        return torch.ones(p.shape[:-1], dtype=torch.bool, device=p.device)

    # ------------------------------------------------------------- rendering
    def march(self, o: torch.Tensor, d: torch.Tensor, tn: torch.Tensor, tf: torch.Tensor,
              jitter: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Render rays. Returns premultiplied rgb (R, 3), alpha (R,), premultiplied depth (R,)."""
        return self.march_depth(o, d, tn, tf, jitter)[:3]

    def march_depth(self, o: torch.Tensor, d: torch.Tensor, tn: torch.Tensor, tf: torch.Tensor,
                    jitter: torch.Tensor | None = None, depth_target: torch.Tensor | None = None,
                    spread_cap: float = 16.0) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """:meth:`march`, plus each ray's *spread* about ``depth_target`` (R,) z-depths:
        ``sum_i w_i min(((t_i - depth) / voxel)^2, spread_cap)``, zero when all its opacity sits on the
        observed surface. Penalising it (``depth_weight``) keeps colour on the surface instead of in
        view-specific fog in front of or behind it, which is what generalises to unseen views."""
        R, dev = len(o), o.device
        rgb = torch.zeros(R, 3, device=dev)
        acc = torch.zeros(R, device=dev)
        dep = torch.zeros(R, device=dev)
        spread = torch.zeros(R, device=dev)
        if R == 0:
            return (*self._finish(rgb, acc, dep), spread)
        off = jitter if jitter is not None else torch.full((R,), 0.5, device=dev)
        # ragged samples t = tn + (k + off) step < tf, ray after ray: no (rays x longest ray) padding, whose
        # dense cumsum / gather and their backward dominated the cost of a training step
        counts = torch.ceil((tf - tn).clamp_min(0) / self.step - off).clamp_min(0).long()
        total = int(counts.sum())
        if total == 0:
            return (*self._finish(rgb, acc, dep), spread)
        ri = torch.repeat_interleave(torch.arange(R, device=dev), counts)
        k = torch.arange(total, device=dev) - (torch.cumsum(counts, 0) - counts)[ri]
        t = tn[ri] + (k + off[ri]) * self.step
        pts = o[ri] + d[ri] * t[:, None]
        keep = self.occupied(pts)
        ri, t, pts = ri[keep], t[keep], pts[keep]
        if len(ri) == 0:
            return (*self._finish(rgb, acc, dep), spread)
        seg = (self.step / self.voxel_size) * d.norm(dim=-1)  # segment length in voxels, per ray
        # early ray termination: a density-only pass without gradients finds the samples still visible
        # (rays through a solid's occupied interior would otherwise query, and backpropagate, all of them)
        with torch.no_grad():
            vis = self._transmittance(self.query_density(pts) * seg[ri], ri) > 1e-4
        ri, t, pts = ri[vis], t[vis], pts[vis]
        sigma, col = self.query(pts)
        tau = sigma * seg[ri]  # optical thickness of each sample's segment
        w = self._transmittance(tau, ri) * (1 - torch.exp(-tau))
        rgb = rgb.index_add(0, ri, w[:, None] * col)
        acc = acc.index_add(0, ri, w)
        dep = dep.index_add(0, ri, w * t)
        if depth_target is not None:
            dz = ((t - depth_target[ri]) / self.voxel_size) ** 2
            spread = spread.index_add(0, ri, w * dz.clamp_max(spread_cap))
        return (*self._finish(rgb, acc, dep), spread)

    @staticmethod
    def _transmittance(tau: torch.Tensor, ri: torch.Tensor) -> torch.Tensor:
        """Transmittance before each sample: an exclusive cumsum of ``tau`` within each ray (``ri`` sorted,
        samples in order), in float64 as it is a difference of running sums over the whole batch."""
        cs = torch.cumsum(tau.double(), 0) - tau.double()
        return torch.exp(-(cs - cs[torch.searchsorted(ri, ri)]).float())

    def _finish(self, rgb, acc, dep):
        if self.far_color is not None:  # what lies beyond the box, seen through the field
            rgb = rgb + (1 - acc)[:, None] * torch.sigmoid(self.far_color)[None]
        return rgb, acc, dep

    def render_rays(self, o: torch.Tensor, d: torch.Tensor, t_far: torch.Tensor | None = None,
                    field_to_world: np.ndarray | None = None, chunk: int = 32768
                    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Render world-frame rays; ``field_to_world`` places the field at a new pose.

        Returns premultiplied rgb, alpha and *expected* depth (0 where alpha ~ 0).
        """
        with torch.no_grad():
            return self._render_rays(o, d, t_far, field_to_world, chunk)

    def _render_rays(self, o, d, t_far, field_to_world, chunk):
        if field_to_world is not None:
            o, d = transform_rays(o, d, np.linalg.inv(field_to_world))
        o, d = o.to(self.device), d.to(self.device)
        tn, tf, hit = ray_box(o, d, self.lo, self.hi, self.near)
        if t_far is not None:
            tf = torch.minimum(tf, t_far.to(self.device))
        out_rgb = torch.zeros(len(o), 3, device=self.device)
        out_a = torch.zeros(len(o), device=self.device)
        out_d = torch.zeros(len(o), device=self.device)
        idx = (hit & (tf > tn)).nonzero(as_tuple=True)[0]
        if self.far_color is not None:
            out_rgb[:] = torch.sigmoid(self.far_color)
        for s in range(0, len(idx), chunk):
            j = idx[s:s + chunk]
            r, a, dd = self.march(o[j], d[j], tn[j], tf[j])
            out_rgb[j], out_a[j], out_d[j] = r, a, dd
        depth = torch.where(out_a > 1e-3, out_d / out_a.clamp_min(1e-6), torch.zeros_like(out_d))
        return out_rgb, out_a, depth

    def render(self, intr: Intrinsics, cam_to_world: np.ndarray, field_to_world: np.ndarray | None = None,
               t_far: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Render a full image: premultiplied rgb (H, W, 3), alpha (H, W), z-depth (H, W), torch float32."""
        o, d = camera_rays(intr, cam_to_world)
        tf = None if t_far is None else t_far.reshape(-1)
        rgb, a, dep = self.render_rays(o, d, tf, field_to_world)
        h, w = intr.height, intr.width
        return rgb.view(h, w, 3).cpu(), a.view(h, w).cpu(), dep.view(h, w).cpu()

    # ------------------------------------------------------------- evaluation
    def psnr_on(self, views, stop_before: float | None = None) -> float:
        """Held-out PSNR (dB) over the rays that cross the field's box, supervised as in training.

        Object fields: premultiplied colour over black (masked pixels are the object,
        others must be empty in front of their observed surface); background fields:
        the composited colour.
        """
        from dream2real.visual.views import supervised_rays

        obj = self.far_color is None
        rays = supervised_rays(views, self.lo.cpu().numpy(), self.hi.cpu().numpy(), self.near,
                               stop_before if stop_before is not None else 1.5 * self.voxel_size, cap_empty=obj)
        se = 0.0
        with torch.no_grad():
            for s in range(0, len(rays), 32768):
                b = rays.take(torch.arange(s, min(s + 32768, len(rays))))
                tn, tf, _ = ray_box(b.origins.to(self.device), b.dirs.to(self.device), self.lo, self.hi, self.near)
                tf = torch.minimum(tf, b.t_far.to(self.device))
                rgb, _, _ = self.march(b.origins.to(self.device), b.dirs.to(self.device), tn, tf)
                target = b.rgb.to(self.device) * (b.alpha.to(self.device)[:, None] if obj else 1.0)
                se += float(((rgb.clamp(0, 1) - target) ** 2).sum())
        mse = se / max(3 * len(rays), 1)
        return float(10 * np.log10(1.0 / max(mse, 1e-12)))

    # ------------------------------------------------------------- baking
    def grid_points(self, spacing: float) -> torch.Tensor:
        axes = [torch.arange(float(self.lo[k]), float(self.hi[k]) + 1e-9, spacing, device=self.device)
                for k in range(3)]
        return torch.stack(torch.meshgrid(*axes, indexing="ij"), -1)

    def bake_points(self, threshold: float = 0.5, spacing: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Coloured surface points for the point-splat renderer.

        Keeps grid samples (every ``spacing`` metres, default half a voxel) whose
        one-voxel opacity exceeds ``threshold`` and that touch an empty
        neighbour (the visible shell; interior colours are never supervised).
        Returns (N, 3) float32 points in the field's frame and (N, 3) float32 colours in [0, 1].
        """
        spacing = spacing or self.voxel_size / 2
        g = self.grid_points(spacing)
        shape = g.shape[:3]
        with torch.no_grad():
            flat = g.reshape(-1, 3)
            sig = torch.zeros(len(flat), device=self.device)
            col = torch.zeros(len(flat), 3, device=self.device)
            occ = self.occupied(flat)
            oi = occ.nonzero(as_tuple=True)[0]
            for s in range(0, len(oi), 262144):
                j = oi[s:s + 262144]
                sig[j], col[j] = self.query(flat[j])
            solid = (1 - torch.exp(-sig)).view(shape) > threshold
            pad = torch.nn.functional.pad(solid[None, None].float(), (1, 1, 1, 1, 1, 1), value=0.0)
            all_solid = -torch.nn.functional.max_pool3d(-pad, 3, stride=1)[0, 0] > 0.5  # erosion
            shell = (solid & ~all_solid).reshape(-1)
        return flat[shell].cpu().numpy().astype(np.float32), col[shell].clamp(0, 1).cpu().numpy().astype(np.float32)
