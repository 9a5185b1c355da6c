"""Images of a pick-and-place for people (before/after pictures, GIF frames); the robot never sees these."""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from dream2real.scan.camera import Intrinsics
    from dream2real.sim.world import SimWorld


def overview_camera(width: int = 320, height: int = 240) -> tuple[Intrinsics, np.ndarray]:
    """A fixed camera beside the table that sees the arm and the scene (before/after images, GIF)."""
    from dream2real.scan.camera import Intrinsics, look_at

    return Intrinsics.from_fov(width, height, 50.0), look_at(np.array([0.7, -0.85, 0.8]), np.array([-0.12, 0.0, 0.15]))


def render_rgb(world: SimWorld, intr: Intrinsics, cam: np.ndarray, shadows: bool = True) -> np.ndarray:
    """An RGB image of the world; without shadows for GIF frames (TinyRenderer's shadow pass doubles the cost)."""
    saved = world.render_cfg
    world.render_cfg = replace(saved, shadows=shadows and saved.shadows)
    try:
        return world.render(intr, cam)[0]
    finally:
        world.render_cfg = saved
