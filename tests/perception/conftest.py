"""Small scans for the perception tests: simulated (few views, low resolution) and synthetic one-frame ones."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from dream2real.scan.camera import Intrinsics
from dream2real.scan.format import Frame, write_scan


@pytest.fixture(scope="session")
def shop_scan(tmp_path_factory) -> Path:
    """The shopping scene, 4 free-camera views at 320x240 (about a second to render)."""
    from dream2real.sim.scanner import ScanConfig, scan_scene
    from dream2real.sim.scene import load_scene

    out = tmp_path_factory.mktemp("scans") / "shop"
    scan_scene(load_scene("shopping"), out, ScanConfig(views=4, width=320, height=240, camera="free"))
    return out


@pytest.fixture(scope="session")
def shop_model(shop_scan: Path):
    """The SceneModel of ``shop_scan`` (weight-free back-ends), built once and cached in the scan."""
    from dream2real.perception import PerceptionConfig, load_or_build

    return load_or_build(shop_scan, PerceptionConfig(labels="basic"))


def synthetic_frame(width: int = 160, height: int = 120, boxes: list[tuple[int, int, int, int, float]] = (),
                    tilt_deg: float = 0.0, dist: float = 0.6) -> tuple[np.ndarray, np.ndarray, Intrinsics]:
    """One RGB-D frame, camera at the origin (OpenCV axes), of a plane facing it with boxes on it.

    The plane is ``dist`` away along the optical axis, tilted about the x axis; boxes are
    (u0, v0, u1, v1, height) pixel rectangles raised ``height`` metres toward the camera.
    """
    intr = Intrinsics.from_fov(width, height, 45.0)
    vs, us = np.mgrid[0:height, 0:width].astype(np.float64)
    rx, ry = (us - intr.cx) / intr.fx, (vs - intr.cy) / intr.fy
    t = np.deg2rad(tilt_deg)
    n = np.array([0.0, np.sin(t), -np.cos(t)])  # plane normal toward the camera
    p0 = np.array([0.0, 0.0, dist])
    denom = rx * n[0] + ry * n[1] + n[2]
    z = (p0 @ n) / denom  # ray-plane intersection, as z-depth
    rgb = np.zeros((height, width, 3), np.uint8)
    rgb[:] = (150, 120, 90)
    rgb[(us.astype(int) // 8 + vs.astype(int) // 8) % 2 == 0] = (140, 110, 80)  # wood-ish texture
    palette = [(200, 30, 30), (30, 60, 200), (240, 200, 30), (40, 160, 60)]
    for k, (u0, v0, u1, v1, h) in enumerate(boxes):
        sl = (slice(v0, v1), slice(u0, u1))
        # a raised face parallel to the plane, h closer to the camera along its normal
        z[sl] = ((p0 + h * n) @ n) / denom[sl]
        rgb[sl] = palette[k % len(palette)]
    return rgb, z.astype(np.float32), intr


def write_one_frame(out: Path, rgb: np.ndarray, depth: np.ndarray, intr: Intrinsics) -> Path:
    return write_scan(out, [Frame(rgb, depth, np.eye(4))], intr)


def real_frame_scan(src: Path, index: int, out: Path) -> Path:
    """A one-frame scan (identity pose) of one of the shared real RGB-D frames (kept in tmp, never the repo)."""
    from PIL import Image

    cam = json.loads((src / "camera_params.json").read_text())
    rgb = np.asarray(Image.open(src / f"{index:06d}-color.png").convert("RGB"))
    depth = np.asarray(Image.open(src / f"{index:06d}-depth.png")).astype(np.float32) / 1000.0
    intr = Intrinsics(rgb.shape[1], rgb.shape[0], float(cam["fx"]), float(cam["fy"]), float(cam["x_offset"]),
                      float(cam["y_offset"]))
    return write_one_frame(out, rgb, depth, intr)
