"""Images of a pick-and-place for people (before/after pictures, GIF frames); the robot never sees these."""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from dream2real.scan.camera import Intrinsics
    from dream2real.sim.scene import ScanSpec
    from dream2real.sim.world import SimWorld


def overview_camera(width: int = 320, height: int = 240, scan: ScanSpec | None = None) -> tuple[Intrinsics, np.ndarray]:
    """A camera beside the table that sees the arm and the scene (before/after images, GIF).

    With the scene's scan trajectory it stands 35 degrees round from the side the scan looked from (the side a
    shelf opens to), so a shelf's levels are seen, not its back; otherwise a fixed camera across the table."""
    from dream2real.scan.camera import Intrinsics, look_at

    intr = Intrinsics.from_fov(width, height, 50.0)
    if scan is None:
        return intr, look_at(np.array([0.7, -0.85, 0.8]), np.array([-0.12, 0.0, 0.15]))
    c = np.asarray(scan.center, float)
    a, e = np.deg2rad(scan.azimuth_center_deg + 35.0), np.deg2rad(45.0)
    eye = c + 1.35 * np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    return intr, look_at(eye, c + np.array([-0.1, 0.0, 0.05]))


def render_rgb(world: SimWorld, intr: Intrinsics, cam: np.ndarray, shadows: bool = True) -> np.ndarray:
    """An RGB image of the world; without shadows for GIF frames (TinyRenderer's shadow pass doubles the cost)."""
    saved = world.render_cfg
    world.render_cfg = replace(saved, shadows=shadows and saved.shadows)
    try:
        return world.render(intr, cam)[0]
    finally:
        world.render_cfg = saved
