"""Small scans for the perception tests: simulated (few views, low resolution) and synthetic one-frame ones."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from dream2real.scan.camera import Intrinsics
from dream2real.scan.format import Frame, write_scan


def perceive_scene(root: Path, scene: dict, views: int, seed: int, width: int = 480, height: int = 360):
    """Scan a scene given as a dict (free camera) into ``root/scan`` and perceive it with weight-free
    back-ends: (scan folder, SceneModel)."""
    import yaml

    from dream2real.perception import PerceptionConfig, load_or_build
    from dream2real.sim.scanner import ScanConfig, scan_scene
    from dream2real.sim.scene import load_scene

    scene_file = root / "scene.yaml"
    scene_file.write_text(yaml.safe_dump(scene))
    scan = root / "scan"
    scan_scene(load_scene(str(scene_file)), scan, ScanConfig(views=views, width=width, height=height, camera="free",
                                                             seed=seed))
    return scan, load_or_build(scan, PerceptionConfig(labels="basic"))


def pixels_by_object(scan, model, gid: int) -> np.ndarray:
    """(256,) pixels of ground-truth object ``gid`` (evaluation only) labelled as each perceived id, over the
    used views; index 0 (no object) zeroed."""
    inter = np.zeros(256)
    for v in model.config["used_views"]:
        inter += np.bincount(model.labels[v][scan.mask(v) == gid], minlength=256)[:256]
    inter[0] = 0
    return inter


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


# a ray-cast bowl scene (exact depth): a hemispherical bowl resting on the table, cans in and behind it
R_OUT, R_IN = 0.08, 0.074  # hemispherical bowl: centre of the sphere at rim height, resting on the table
TALL = ((0.0, 0.0), 0.022, 0.006, 0.13)  # (centre, radius, bottom, top) of a can standing in the bowl
SHORT = ((0.03, 0.02), 0.015, 0.03, 0.06)
BEHIND = ((0.0, 0.112), 0.03, 0.0, 0.07)


def _sphere(c: np.ndarray, r: float, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both ray parameters (nan: miss) of rays o + t d against a sphere."""
    oc = o - c
    a = np.sum(d * d, -1)
    b = 2 * np.sum(d * oc, -1)
    disc = b * b - 4 * a * (oc @ oc - r * r)
    s = np.sqrt(np.where(disc >= 0, disc, np.nan))
    return (-b - s) / (2 * a), (-b + s) / (2 * a)


def _cylinder(can, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest hit (t, normal) of rays on a closed vertical cylinder."""
    (cx, cy), r, z0, z1 = can
    ox, oy = o[0] - cx, o[1] - cy
    a = d[..., 0] ** 2 + d[..., 1] ** 2
    b = 2 * (ox * d[..., 0] + oy * d[..., 1])
    disc = b * b - 4 * a * (ox * ox + oy * oy - r * r)
    t_side = (-b - np.sqrt(np.where(disc >= 0, disc, np.nan))) / (2 * a)
    z = o[2] + t_side * d[..., 2]
    t_side = np.where((z >= z0) & (z <= z1), t_side, np.nan)
    t_top = (z1 - o[2]) / d[..., 2]
    p = o + t_top[..., None] * d
    t_top = np.where((p[..., 0] - cx) ** 2 + (p[..., 1] - cy) ** 2 <= r * r, t_top, np.nan)
    p = o + t_side[..., None] * d
    n_side = np.stack([p[..., 0] - cx, p[..., 1] - cy, np.zeros_like(t_side)], -1) / r
    use_top = np.nan_to_num(t_top, nan=np.inf) < np.nan_to_num(t_side, nan=np.inf)
    t = np.where(use_top, t_top, t_side)
    n = np.where(use_top[..., None], np.array([0.0, 0.0, 1.0]), n_side)
    return t, n


def bowl_frame(cans):
    """A ray-cast one-frame capture (camera at the origin, OpenCV axes, 0.57 m from the bowl, 45 degrees
    above the table) of a hemispherical bowl and ``cans`` (see TALL, SHORT, BEHIND): rgb, depth (camera
    z), a per-pixel surface id (0 table, 1 the bowl's outside and rim, 2 its inside, 3.. the cans in
    order), the intrinsics and the (4, 4) camera-to-table transform (table: z up, the bowl at the origin)."""
    intr = Intrinsics.from_fov(320, 240, 40.0)
    eye = np.array([0.0, -0.4, 0.4])
    f = -eye / np.linalg.norm(eye)
    right = np.cross(f, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(f, right)
    R = np.stack([right, down, f], 1)  # camera -> table axes
    vs, us = np.mgrid[0:240, 0:320].astype(np.float64)
    d = np.stack([(us - intr.cx) / intr.fx, (vs - intr.cy) / intr.fy, np.ones_like(us)], -1) @ R.T
    cands = [(-eye[2] / d[..., 2], 0)]  # the table, z = 0 (t is the camera z-depth: d has unit camera z)
    c = np.array([0.0, 0.0, R_OUT])
    t_out, _ = _sphere(c, R_OUT, eye, d)
    _, t_in = _sphere(c, R_IN, eye, d)
    below = lambda t: np.where(eye[2] + t * d[..., 2] <= R_OUT, t, np.nan)  # noqa: E731  the lower hemisphere
    cands += [(below(t_out), 1), (below(t_in), 2)]
    t_rim = (R_OUT - eye[2]) / d[..., 2]
    p = eye + t_rim[..., None] * d
    rr = np.hypot(p[..., 0], p[..., 1])
    cands.append((np.where((rr >= R_IN) & (rr <= R_OUT), t_rim, np.nan), 1))
    for k, can in enumerate(cans):
        cands.append((_cylinder(can, eye, d)[0], 3 + k))
    ts = np.stack([np.nan_to_num(t, nan=np.inf) for t, _ in cands])
    ts[ts <= 0] = np.inf
    best = ts.argmin(0)
    depth = ts.min(0).astype(np.float32)
    ids = np.array([i for _, i in cands])[best]
    palette = np.array([(120, 90, 60), (40, 140, 140), (40, 140, 140), (200, 40, 40), (230, 200, 40), (40, 60, 200)])
    cam_to_table = np.eye(4)
    cam_to_table[:3, :3], cam_to_table[:3, 3] = R, eye
    return palette[ids].astype(np.uint8), depth, ids, intr, cam_to_table
