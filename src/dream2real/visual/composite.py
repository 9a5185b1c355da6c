"""Rendering an imagined arrangement straight from the fields: background once, objects over it by depth.

The background (support + every object that stays put) does not change
between candidates, so its image and depth are rendered once and cached. Each
moved object is rendered with its rays stopped at the background's depth (so
it hides behind nearer background surfaces) and composited over it with its
premultiplied colour: ``out = rgb_obj + (1 - alpha_obj) * out``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from dream2real.scan.camera import Intrinsics
from dream2real.visual.field import RadianceField


@dataclass
class BackgroundRender:
    rgb: torch.Tensor  # (H, W, 3)
    depth: torch.Tensor  # (H, W), 0 = nothing (treated as infinitely far)
    intr: Intrinsics
    cam_to_world: np.ndarray


def render_background(background: RadianceField, intr: Intrinsics, cam_to_world: np.ndarray) -> BackgroundRender:
    rgb, _, depth = background.render(intr, cam_to_world)
    return BackgroundRender(rgb.clamp(0, 1), depth, intr, np.asarray(cam_to_world, float))


def render_arrangement(bg: BackgroundRender, objects: list[tuple[RadianceField, np.ndarray]]
                       ) -> tuple[torch.Tensor, torch.Tensor]:
    """Composite object fields at new poses over a cached background render.

    ``objects``: (field, motion) pairs, where motion is the 4x4 rigid transform
    taking the object from where it was scanned to the candidate pose (world frame).
    Returns rgb (H, W, 3) in [0, 1] and z-depth (H, W).
    """
    h, w = bg.intr.height, bg.intr.width
    out = bg.rgb.reshape(-1, 3).clone()
    depth = bg.depth.reshape(-1).clone()
    for field, motion in objects:
        far = torch.where(depth > 0, depth, torch.full_like(depth, 1e9))
        rgb, a, dep = (x.reshape(h * w, -1).squeeze(-1) for x in
                       field.render(bg.intr, bg.cam_to_world, np.asarray(motion, float), t_far=far))
        out = rgb + (1 - a)[:, None] * out
        nearer = (a > 0.5) & ((depth == 0) | (dep < depth))
        depth = torch.where(nearer, dep, depth)
    return out.clamp(0, 1).view(h, w, 3), depth.view(h, w)
