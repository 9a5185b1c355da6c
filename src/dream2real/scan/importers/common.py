"""Machinery shared by the scan importers: config, checks, image reading, writing.

Every importer turns its source into a list of :class:`FrameSource` (colour
path, depth path, camera-to-world pose in OpenCV axes) plus a
:class:`CameraSpec`, then calls :func:`write_imported`, which checks
everything it can before writing (image sizes, intrinsics, depth scale) and
writes the scan through :func:`dream2real.scan.format.write_scan`, so a failure
part-way leaves nothing behind.
"""

from __future__ import annotations

import json
import math
import os
import re
import sys
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from dream2real.errors import ScanError, UserError
from dream2real.scan.camera import Intrinsics, backproject, project
from dream2real.scan.format import Frame, write_scan
from dream2real.utils.io import check_output_dir

COLOR_EXTS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")
DEPTH_EXTS = (".png", ".tif", ".tiff", ".npy")

# Rotations whose columns are this far from orthonormal are rounding noise and
# get re-orthonormalised; beyond it the pose is not rigid and is rejected.
ORTHO_FIX_TOL = 1e-2
# Below this the error is just numbers printed with few decimals: fixed without a warning.
QUIET_FIX_TOL = 1e-4
# Plausible median depth for a tabletop / room RGB-D camera, in metres; outside
# it the depth scale is almost surely wrong.
MIN_MEDIAN_DEPTH = 0.05
MAX_MEDIAN_DEPTH = 20.0


class ScanImportWarning(UserWarning):
    """Something in the source was fixed up or is suspicious, but the import went on."""


@dataclass
class ImportConfig:
    """Options common to all importers (the ``dream2real import`` flags fill them)."""

    overwrite: bool = False
    depth_scale: float | None = None  # source depth units per metre; None = the format's own
    intrinsics: Path | None = None  # intrinsics file that overrides the source's
    poses: Path | None = None  # trajectory file that overrides the source's (tum, redwood)
    start: int = 0  # first frame to import (after association / pairing)
    stride: int = 1  # import every stride-th frame
    max_frames: int | None = None  # at most this many frames
    max_time_diff: float = 0.02  # tum: seconds allowed between associated time stamps
    capture_size: tuple[int, int] = (640, 480)  # realsense: width, height
    capture_fps: int = 30  # realsense
    warmup_frames: int = 30  # realsense: frames dropped while auto-exposure settles
    # colour from a separate camera (unregistered RGB-D): its intrinsics file and the 4x4 rigid transform
    # taking depth-camera coordinates to colour-camera coordinates; both or neither
    color_intrinsics: Path | None = None
    depth_to_color: Path | None = None

    def __post_init__(self) -> None:
        if self.stride < 1:
            raise UserError(f"--stride must be at least 1 (got {self.stride})")
        if self.start < 0:
            raise UserError(f"--start must be 0 or more (got {self.start})")
        if self.max_frames is not None and self.max_frames < 1:
            raise UserError(f"--max-frames must be at least 1 (got {self.max_frames})")
        if self.depth_scale is not None and not (math.isfinite(self.depth_scale) and self.depth_scale > 0):
            raise UserError(f"--depth-scale must be a positive number of depth units per metre "
                            f"(got {self.depth_scale})")
        if not self.max_time_diff > 0:
            raise UserError(f"--max-time-diff must be positive (got {self.max_time_diff})")
        if self.intrinsics is not None:
            self.intrinsics = Path(self.intrinsics)
        if self.poses is not None:
            self.poses = Path(self.poses)
        if (self.color_intrinsics is None) != (self.depth_to_color is None):
            raise UserError("--color-intrinsics and --depth-to-color go together: registering colour to depth "
                            "needs the colour camera's intrinsics and its pose relative to the depth camera")
        if self.color_intrinsics is not None:
            self.color_intrinsics, self.depth_to_color = Path(self.color_intrinsics), Path(self.depth_to_color)


class ImportLog:
    """Collects warnings: raised as :class:`ScanImportWarning` and kept for camera.json."""

    def __init__(self) -> None:
        self.messages: list[str] = []
        self._fixed = 0
        self._fixed_err = 0.0
        self._poses = 0

    def warn(self, msg: str) -> None:
        self.messages.append(msg)
        warnings.warn(msg, ScanImportWarning, stacklevel=3)

    def note_pose(self, fixed_err: float | None) -> None:
        self._poses += 1
        if fixed_err is not None:
            self._fixed += 1
            self._fixed_err = max(self._fixed_err, fixed_err)

    def flush_pose_notes(self) -> None:
        if self._fixed:
            self.warn(f"re-orthonormalised {self._fixed} of {self._poses} camera rotations that were slightly "
                      f"off (max error {self._fixed_err:.1e})")
            self._fixed = 0


@dataclass
class FrameSource:
    """One frame to import: where its images are and its pose (camera-to-world, OpenCV axes)."""

    color: Path
    depth: Path
    pose: np.ndarray


@dataclass
class CameraSpec:
    """Intrinsics as read from a source; width/height are None when the source does not say."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int | None = None
    height: int | None = None
    where: str = "intrinsics"
    extra: dict[str, Any] = field(default_factory=dict)
    # OpenCV radial-tangential lens distortion (k1, k2, p1, p2, k3); None or all zero: none
    distortion: tuple[float, float, float, float, float] | None = None


# ----------------------------------------------------------------------------- small helpers


def require_dir(src: Path, what: str) -> Path:
    src = Path(src)
    if not src.exists():
        raise UserError(f"{what} {src} does not exist")
    if not src.is_dir():
        raise UserError(f"{what} {src} is not a folder")
    return src


def require_file(path: Path, what: str) -> Path:
    path = Path(path)
    if not path.is_file():
        raise ScanError(f"missing {what}: {path}")
    return path


def begin(out: Path, cfg: ImportConfig) -> None:
    """Checks every importer makes before reading anything: fail fast on a bad --out."""
    check_output_dir(Path(out), cfg.overwrite)


def natural_key(s: str) -> list[Any]:
    """Sort key that orders 'frame-9' before 'frame-10'."""
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", s)]


def select(items: Sequence[Any], cfg: ImportConfig, what: str) -> list[Any]:
    """Apply --start, --stride and --max-frames."""
    picked = list(items[cfg.start::cfg.stride])
    if cfg.max_frames is not None:
        picked = picked[: cfg.max_frames]
    if not picked:
        raise UserError(f"--start {cfg.start} is past the last of the {len(items)} frames in {what}")
    return picked


def read_text(path: Path, what: str) -> str:
    require_file(path, what)
    try:
        return path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ScanError(f"cannot read {what} {path}: {exc}") from None


def read_numbers(path: Path, what: str) -> np.ndarray:
    """All numbers of a whitespace / comma separated text file, as a flat array."""
    text = read_text(path, what)
    toks = [t for t in re.split(r"[\s,;\[\]]+", text) if t]
    try:
        return np.array([float(t) for t in toks], dtype=np.float64)
    except ValueError as exc:
        raise ScanError(f"{what} {path} is not a list of numbers ({exc})") from None


# ----------------------------------------------------------------------------- poses


def rigid_pose(T: Any, where: str, log: ImportLog) -> np.ndarray:
    """Return ``T`` as a rigid 4x4 transform, re-orthonormalising a rotation that is slightly off.

    NaN/inf, a wrong last row, a reflection or a rotation error above
    ``ORTHO_FIX_TOL`` raise a one-line ScanError naming ``where``.
    """
    try:
        T = np.array(T, dtype=np.float64)
    except (TypeError, ValueError):
        raise ScanError(f"{where}: pose is not a 4x4 matrix of numbers") from None
    if T.shape == (3, 4):  # some tools drop the constant last row
        T = np.vstack([T, [0.0, 0.0, 0.0, 1.0]])
    if T.shape != (4, 4):
        raise ScanError(f"{where}: pose must be a 4x4 matrix (got shape {T.shape})")
    if not np.all(np.isfinite(T)):
        raise ScanError(f"{where}: pose contains NaN or infinite values")
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=1e-6):
        raise ScanError(f"{where}: pose's last row is {T[3].round(4).tolist()}, expected [0, 0, 0, 1]")
    R = T[:3, :3]
    err = float(np.abs(R.T @ R - np.eye(3)).max())
    det = float(np.linalg.det(R))
    if det <= 0:
        raise ScanError(f"{where}: pose rotation has determinant {det:.3g} (a reflection or degenerate); "
                        "poses must be rigid camera-to-world transforms")
    if err >= ORTHO_FIX_TOL:
        raise ScanError(f"{where}: pose is not rigid (rotation error {err:.2g}, tolerance {ORTHO_FIX_TOL:g}); "
                        "poses must be rotation + translation, without scale or shear")
    if err > 1e-9:
        U, _, Vt = np.linalg.svd(R)
        T[:3, :3] = U @ Vt  # nearest rotation (det stays +1 because the error is small)
    log.note_pose(err if err > QUIET_FIX_TOL else None)
    return T


def quat_pose(t: Sequence[float], q_xyzw: Sequence[float], where: str, log: ImportLog) -> np.ndarray:
    """4x4 pose from a translation and an [x, y, z, w] quaternion (normalised when slightly off)."""
    from scipy.spatial.transform import Rotation

    q = np.asarray(q_xyzw, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(t))):
        raise ScanError(f"{where}: pose contains NaN or infinite values")
    n = float(np.linalg.norm(q))
    if abs(n - 1.0) >= ORTHO_FIX_TOL:
        raise ScanError(f"{where}: quaternion norm is {n:.3g}, not 1, so the pose is not a rotation; "
                        "expected 'timestamp tx ty tz qx qy qz qw'")
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(q / n).as_matrix()
    T[:3, 3] = t
    log.note_pose(abs(n - 1.0) if abs(n - 1.0) > QUIET_FIX_TOL else None)
    return T


# ----------------------------------------------------------------------------- intrinsics

INTRINSICS_NAMES = (
    "camera_params.json", "camera.json", "intrinsics.json", "camera_intrinsics.json", "intrinsic.json",
    "camera-intrinsics.json", "camera-intrinsics.txt", "camera_intrinsics.txt", "intrinsics.txt",
    "intrinsic.txt", "K.txt", "cam_K.txt",
)

_KEYS = {
    "fx": ("fx", "fl_x", "focal_x", "f_x"),
    "fy": ("fy", "fl_y", "focal_y", "f_y"),
    "cx": ("cx", "x_offset", "ppx", "c_x", "principal_x"),
    "cy": ("cy", "y_offset", "ppy", "c_y", "principal_y"),
    "width": ("width", "img_width", "image_width", "w"),
    "height": ("height", "img_height", "image_height", "h"),
}


def find_intrinsics_file(*folders: Path) -> Path | None:
    for folder in folders:
        for name in INTRINSICS_NAMES:
            if (folder / name).is_file():
                return folder / name
    return None


def _pick(d: dict[str, Any], key: str) -> Any:
    for k in _KEYS[key]:
        if k in d:
            return d[k]
    return None


def _spec_from_matrix(K: np.ndarray, where: str, width: Any = None, height: Any = None) -> CameraSpec:
    if not np.allclose(K[2], [0.0, 0.0, 1.0], atol=1e-6) or abs(K[1, 0]) > 1e-9:
        raise ScanError(f"{where}: not a camera matrix [[fx, s, cx], [0, fy, cy], [0, 0, 1]] (got {K.tolist()})")
    spec = CameraSpec(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]),
                      None if width is None else int(width), None if height is None else int(height), where)
    if abs(K[0, 1]) > 1e-6:
        spec.extra["skew"] = float(K[0, 1])
    return spec


def _read_intrinsics_json(d: dict[str, Any], path: Path, where: str) -> CameraSpec:
    try:
        if "intrinsic_matrix" in d:  # Open3D PinholeCameraIntrinsic, column-major
            K = np.asarray(d["intrinsic_matrix"], dtype=np.float64).reshape(3, 3).T
            return _spec_from_matrix(K, where, _pick(d, "width"), _pick(d, "height"))
        for key in ("K", "camera_matrix", "intrinsic"):
            if key in d:
                K = np.asarray(d[key], dtype=np.float64).reshape(3, 3)
                return _spec_from_matrix(K, where, _pick(d, "width"), _pick(d, "height"))
        vals = {k: _pick(d, k) for k in _KEYS}
        missing = [k for k in ("fx", "fy", "cx", "cy") if vals[k] is None]
        if missing:
            raise ScanError(f"intrinsics file {path} lacks {', '.join(missing)} "
                            "(expected fx, fy, cx|x_offset, cy|y_offset)")
        return CameraSpec(float(vals["fx"]), float(vals["fy"]), float(vals["cx"]), float(vals["cy"]),
                          None if vals["width"] is None else int(vals["width"]),
                          None if vals["height"] is None else int(vals["height"]), where)
    except (TypeError, ValueError) as exc:
        raise ScanError(f"intrinsics file {path} has a value that is not a number ({exc})") from None


def read_intrinsics(path: Path) -> CameraSpec:
    """Read intrinsics from a JSON file or a text file of numbers.

    JSON: fx, fy, cx|x_offset|ppx, cy|y_offset|ppy (+ optional width|img_width,
    height|img_height), or Open3D's ``intrinsic_matrix`` (column-major), or a
    ``K`` / ``camera_matrix`` 3x3 list, with optional OpenCV lens distortion (``distortion`` /
    ``dist_coeffs`` / ``coeffs`` / ``D`` = k1 k2 p1 p2 [k3], or named k1, k2, p1, p2, k3), which the
    importers undo. Text: a 3x3 (or 4x4) matrix, ``fx fy cx cy`` or ``width height fx fy cx cy``.
    """
    path = Path(path)
    where = str(path)
    require_file(path, "intrinsics file")
    if path.suffix.lower() == ".json":
        try:
            d = json.loads(read_text(path, "intrinsics file"))
        except json.JSONDecodeError as exc:
            raise ScanError(f"intrinsics file {path} is not valid JSON ({exc})") from None
        if isinstance(d, dict) and isinstance(d.get("intrinsics"), dict):
            d = {**d, **d["intrinsics"]}
        if not isinstance(d, dict):
            raise ScanError(f"intrinsics file {path} must hold a JSON object")
        spec = _read_intrinsics_json(d, path, where)
        spec.distortion = parse_distortion(d, where)
        return spec
    nums = read_numbers(path, "intrinsics file")
    if nums.size == 9:
        return _spec_from_matrix(nums.reshape(3, 3), where)
    if nums.size == 16:  # e.g. ScanNet's 4x4 intrinsic files
        return _spec_from_matrix(nums.reshape(4, 4)[:3, :3], where)
    if nums.size == 4:
        return CameraSpec(*map(float, nums), where=where)
    if nums.size == 6:
        w, h, fx, fy, cx, cy = nums
        return CameraSpec(float(fx), float(fy), float(cx), float(cy), int(w), int(h), where)
    raise ScanError(f"intrinsics file {path} has {nums.size} numbers; expected a 3x3 matrix, "
                    "'fx fy cx cy' or 'width height fx fy cx cy'")


_DIST_LIST_KEYS = ("distortion", "dist_coeffs", "distortion_coefficients", "coeffs", "D")
_DIST_NAMED = ("k1", "k2", "p1", "p2", "k3")


def parse_distortion(d: dict[str, Any], where: str) -> tuple[float, float, float, float, float] | None:
    """OpenCV (k1, k2, p1, p2[, k3]) from a list under a usual key or from named k1..k3/p1/p2 entries."""
    try:
        key = next((k for k in _DIST_LIST_KEYS if k in d), None)
        if key is not None:
            c = [float(v) for v in np.asarray(d[key], dtype=np.float64).reshape(-1)]
            if len(c) not in (4, 5, 8, 12, 14) or any(abs(v) > 1e-12 for v in c[5:]):
                raise ScanError(f"{where}: {key} must be OpenCV's k1 k2 p1 p2 [k3] (the rational and thin-prism "
                                f"terms are not supported); got {len(c)} numbers")
        elif any(k in d for k in _DIST_NAMED):
            c = [float(d.get(k, 0.0) or 0.0) for k in _DIST_NAMED]
        else:
            return None
    except (TypeError, ValueError) as exc:
        raise ScanError(f"{where}: a lens distortion coefficient is not a number ({exc})") from None
    c = (c + [0.0] * 5)[:5]
    if not all(math.isfinite(v) for v in c):
        raise ScanError(f"{where}: lens distortion coefficients must be finite (got {c})")
    return None if all(abs(v) < 1e-12 for v in c) else (c[0], c[1], c[2], c[3], c[4])


def distort(x: np.ndarray, y: np.ndarray, dist: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV's forward lens model (k1, k2, p1, p2, k3) on normalised image coordinates."""
    k1, k2, p1, p2, k3 = dist
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    return (x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y)


def undistort_maps(intr: Intrinsics, dist: tuple[float, ...]) -> np.ndarray:
    """For every pixel of the undistorted image (same intrinsics), where to sample the distorted one: (2, H, W).

    The forward OpenCV model is explicit (undistorted -> distorted), so undistortion is a remap. OpenCV itself
    is not a dependency; scipy's map_coordinates does the sampling.
    """
    v, u = np.mgrid[0:intr.height, 0:intr.width].astype(np.float64)
    xd, yd = distort((u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, dist)
    return np.stack([yd * intr.fy + intr.cy, xd * intr.fx + intr.cx])


def remap(image: np.ndarray, maps: np.ndarray, depth: bool) -> np.ndarray:
    """Sample ``image`` at ``maps`` (rows, cols); outside the image: 0.

    Colour: bilinear. Depth: inverse depth is bilinear (exact for a plane) where the four neighbours are valid,
    within 15 % of each other and coplanar in inverse depth (one surface), else the nearest reading, so no
    depth is invented between an object and what is behind it.
    """
    from scipy.ndimage import map_coordinates

    if not depth:
        chans = [map_coordinates(image[..., c].astype(np.float32), maps, order=1, mode="constant", cval=0.0)
                 for c in range(image.shape[2])]
        return np.clip(np.round(np.stack(chans, axis=-1)), 0, 255).astype(image.dtype)
    near = map_coordinates(image, maps, order=0, mode="constant", cval=0.0)
    h, w = image.shape
    r0, c0 = np.floor(maps[0]).astype(int), np.floor(maps[1]).astype(int)
    fr, fc = maps[0] - r0, maps[1] - c0
    rr, cc = np.clip(r0, 0, h - 2), np.clip(c0, 0, w - 2)
    d00, d01, d10, d11 = image[rr, cc], image[rr, cc + 1], image[rr + 1, cc], image[rr + 1, cc + 1]
    lo = np.minimum(np.minimum(d00, d01), np.minimum(d10, d11))
    hi = np.maximum(np.maximum(d00, d01), np.maximum(d10, d11))
    with np.errstate(divide="ignore", invalid="ignore"):
        i00, i01, i10, i11 = 1 / d00, 1 / d01, 1 / d10, 1 / d11
        inv = (1 - fr) * ((1 - fc) * i00 + fc * i01) + fr * ((1 - fc) * i10 + fc * i11)
        planar = np.abs(i00 + i11 - i01 - i10) <= 0.01 * (i00 + i11)
        lin = 1 / inv
    inside = (r0 >= 0) & (c0 >= 0) & (r0 + 1 < h) & (c0 + 1 < w)
    smooth = inside & (lo > 0) & (hi <= 1.15 * lo) & planar
    return np.where(smooth, lin, near).astype(image.dtype)


@dataclass
class ColorRegistration:
    """Colour from a second camera, resampled onto the depth pixels (what RealSense's ``align`` does).

    Every depth pixel is back-projected, moved into the colour camera by ``depth_to_color``, projected with
    the colour camera's intrinsics (and lens distortion, whose forward model is explicit) and its colour
    sampled bilinearly. Surfaces the colour camera cannot see from its offset (parallax occlusion) keep the
    colour of whatever occludes them, as with the sensor SDKs; pixels without depth or outside the colour
    image are black.
    """

    intr: Intrinsics  # colour camera at the colour images' own size
    dist: tuple[float, ...] | None
    depth_to_color: np.ndarray  # (4, 4)

    def __call__(self, rgb: np.ndarray, depth: np.ndarray, intr_d: Intrinsics) -> np.ndarray:
        pts, idx = backproject(depth, intr_d, self.depth_to_color)  # in colour-camera coordinates
        front = pts[:, 2] > 0
        x, y = pts[front, 0] / pts[front, 2], pts[front, 1] / pts[front, 2]
        if self.dist is not None:
            x, y = distort(x, y, self.dist)
        maps = np.full((2, depth.size), -10.0)  # no depth or behind the colour camera: sampled outside, black
        maps[:, idx[front]] = np.stack([y * self.intr.fy + self.intr.cy, x * self.intr.fx + self.intr.cx])
        return remap(rgb, maps.reshape(2, *depth.shape), depth=False)


def read_rigid(path: Path, what: str) -> np.ndarray:
    """A 4x4 (or 3x4) rigid transform from a text file of numbers or a JSON matrix; one-line errors."""
    path = Path(path)
    require_file(path, what)
    if path.suffix.lower() == ".json":
        try:
            d = json.loads(read_text(path, what))
            if isinstance(d, dict):
                d = next((d[k] for k in ("transform", "matrix", "T", "extrinsics") if k in d), d)
            nums = np.asarray(d, dtype=np.float64).reshape(-1)
        except (json.JSONDecodeError, TypeError, ValueError) as exc:
            raise ScanError(f"{what} {path} is not a JSON 4x4 matrix ({exc})") from None
    else:
        nums = read_numbers(path, what)
    if nums.size not in (12, 16):
        raise ScanError(f"{what} {path} has {nums.size} numbers; expected a 4x4 (or 3x4) matrix")
    T = np.eye(4)
    T[:3] = nums.reshape(-1, 4)[:3]
    return rigid_pose(T, f"{what} {path}", ImportLog())


def resolve_intrinsics(spec: CameraSpec, width: int, height: int, log: ImportLog) -> Intrinsics:
    """Intrinsics for ``width`` x ``height`` depth images, scaling ``spec`` when it was for another size."""
    where = spec.where
    vals = (spec.fx, spec.fy, spec.cx, spec.cy)
    if not all(math.isfinite(v) for v in vals) or spec.fx <= 0 or spec.fy <= 0:
        raise ScanError(f"{where}: fx, fy, cx, cy must be finite with fx, fy > 0 (got {vals})")
    if "skew" in spec.extra:
        log.warn(f"{where}: skew {spec.extra['skew']:g} ignored (the scan format has no skew)")
    w0, h0 = spec.width or width, spec.height or height
    intr = Intrinsics(int(w0), int(h0), spec.fx, spec.fy, spec.cx, spec.cy)
    if (w0, h0) != (width, height):
        if w0 * height != width * h0:
            raise ScanError(f"{where}: intrinsics are for {w0}x{h0} images but the depth images are "
                            f"{width}x{height} (a different aspect ratio); pass the right --intrinsics")
        log.warn(f"{where}: intrinsics for {w0}x{h0} scaled to the {width}x{height} depth images")
        intr = intr.scaled(width, height)
    if not (0 < intr.cx < width and 0 < intr.cy < height):
        raise ScanError(f"{where}: principal point ({intr.cx:g}, {intr.cy:g}) lies outside the "
                        f"{width}x{height} image; are these intrinsics for this camera?")
    return intr


# ----------------------------------------------------------------------------- images


def image_size(path: Path, what: str) -> tuple[int, int]:
    """(width, height) from the file header, without decoding the pixels."""
    require_file(path, what)
    if path.suffix.lower() == ".npy":
        try:
            arr = np.load(path, mmap_mode="r")
        except (OSError, ValueError) as exc:
            raise ScanError(f"cannot read {what} {path}: {exc}") from None
        if arr.ndim != 2:
            raise ScanError(f"{what} {path} must be a 2-D array (got shape {arr.shape})")
        return int(arr.shape[1]), int(arr.shape[0])
    try:
        with Image.open(path) as im:
            return im.size
    except OSError as exc:
        raise ScanError(f"cannot read {what} {path}: {exc}") from None


def read_color(path: Path, size: tuple[int, int]) -> np.ndarray:
    """8-bit RGB of ``path``, resized to ``size`` (width, height) when it differs (aspect checked earlier)."""
    try:
        with Image.open(path) as im:
            im = im.convert("RGB")
            if im.size != size:
                im = im.resize(size, Image.Resampling.BILINEAR)
            return np.asarray(im)
    except OSError as exc:
        raise ScanError(f"cannot read colour image {path}: {exc}") from None


def read_depth_raw(path: Path) -> np.ndarray:
    """Depth image as stored: an integer array (uint16 PNG) or a float array (TIFF, .npy)."""
    try:
        if path.suffix.lower() == ".npy":
            arr = np.load(path)
        else:
            with Image.open(path) as im:
                if im.mode in ("RGB", "RGBA", "P", "L", "LA", "1", "CMYK", "YCbCr"):
                    raise ScanError(f"depth image {path} is {im.mode} (8-bit); depth must be a single-channel "
                                    "16-bit PNG, a float TIFF or a .npy array")
                arr = np.asarray(im)
    except (OSError, ValueError) as exc:
        raise ScanError(f"cannot read depth image {path}: {exc}") from None
    if arr.ndim != 2 or not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
        raise ScanError(f"depth image {path} must be single-channel numbers (got {arr.dtype}, shape {arr.shape})")
    return arr


def depth_metres(raw: np.ndarray, scale: float, invalid: int | None = None) -> np.ndarray:
    d = raw.astype(np.float64)
    d[~np.isfinite(d) | (d < 0)] = 0.0
    if invalid is not None and np.issubdtype(raw.dtype, np.integer):
        d[raw == invalid] = 0.0  # e.g. 7-Scenes marks missing depth with 65535
    return (d / scale).astype(np.float32)


def check_depth_scale(depth_m: np.ndarray, where: str, scale: float) -> float | None:
    """Raise when the median depth is implausible for an RGB-D camera; return it (None if no readings)."""
    valid = depth_m[depth_m > 0]
    if valid.size == 0:
        return None
    med = float(np.median(valid))
    if med > MAX_MEDIAN_DEPTH or med < MIN_MEDIAN_DEPTH:
        raise ScanError(f"{where}: median depth is {med:.4g} m at depth scale {scale:g} units per metre, "
                        f"which is implausible for an RGB-D camera; pass the right --depth-scale "
                        f"(TUM uses 5000, most others 1000 = millimetres)")
    return med


def _is_float_depth(path: Path) -> bool:
    if path.suffix.lower() == ".npy":
        return bool(np.issubdtype(np.load(path, mmap_mode="r").dtype, np.floating))
    with Image.open(path) as im:
        return im.mode == "F"


# ----------------------------------------------------------------------------- writing


class _Loader:
    """Decodes one frame at a time for write_scan, keeping only the latest in memory."""

    def __init__(self, sources: list[FrameSource], size: tuple[int, int], scale: float, invalid: int | None,
                 maps: np.ndarray | None = None, registration: ColorRegistration | None = None,
                 intr: Intrinsics | None = None):
        self.sources, self.size, self.scale, self.invalid = sources, size, scale, invalid
        self.maps = maps  # undistortion remap (2, H, W), or None
        self.registration, self.intr = registration, intr
        self._cached: tuple[int, np.ndarray, np.ndarray] | None = None
        self._bar = None
        if os.environ.get("DREAM2REAL_QUIET", "") not in ("1", "true") and len(sources) > 20:
            from tqdm.auto import tqdm

            self._bar = tqdm(total=len(sources), desc="importing", file=sys.stderr, leave=False)

    def get(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        if self._cached is None or self._cached[0] != i:
            src = self.sources[i]
            reg = self.registration
            rgb = read_color(src.color, (reg.intr.width, reg.intr.height) if reg else self.size)
            raw = read_depth_raw(src.depth)
            if (raw.shape[1], raw.shape[0]) != self.size:  # the header check ran already; belt and braces
                raise ScanError(f"depth image {src.depth} is {raw.shape[1]}x{raw.shape[0]}, "
                                f"expected {self.size[0]}x{self.size[1]}")
            depth = depth_metres(raw, self.scale, self.invalid)
            if self.maps is not None:
                depth = remap(depth, self.maps, depth=True)
                if reg is None:
                    rgb = remap(rgb, self.maps, depth=False)
            if reg is not None:
                rgb = reg(rgb, depth, self.intr)
            self._cached = (i, rgb, depth)
            if self._bar is not None:
                self._bar.update(1)
        return self._cached[1], self._cached[2]

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


class _LazyFrame(Frame):
    """A Frame whose images are decoded on first use, so long sequences need not fit in memory."""

    def __init__(self, loader: _Loader, index: int, pose: np.ndarray) -> None:
        # Frame's dataclass __init__ is deliberately not called: rgb/depth are properties here.
        self._loader, self._index = loader, index
        self.pose = pose
        self.mask = None

    @property
    def rgb(self) -> np.ndarray:  # type: ignore[override]
        return self._loader.get(self._index)[0]

    @property
    def depth(self) -> np.ndarray:  # type: ignore[override]
        return self._loader.get(self._index)[1]


def _registration(cfg: ImportConfig, sources: list[FrameSource]) -> ColorRegistration:
    spec = read_intrinsics(cfg.color_intrinsics)
    w, h = image_size(sources[0].color, "colour image")
    intr = resolve_intrinsics(spec, w, h, ImportLog())
    for s in sources:
        if image_size(s.color, "colour image") != (w, h):
            raise ScanError(f"colour image {s.color} is not {w}x{h} like {sources[0].color}; all frames must come "
                            "from one colour camera at one resolution")
    return ColorRegistration(intr, spec.distortion, read_rigid(cfg.depth_to_color, "depth-to-colour transform"))


def check_sizes(sources: list[FrameSource], log: ImportLog, registered: bool = False) -> tuple[int, int]:
    """All depth images one size; colour the same size or the same aspect ratio (then resized).

    With ``registered`` colour comes from its own camera (any size) and is resampled onto the depth pixels."""
    size = image_size(sources[0].depth, "depth image")
    resized = 0
    for s in sources:
        dsize = image_size(s.depth, "depth image")
        if dsize != size:
            raise ScanError(f"depth image {s.depth} is {dsize[0]}x{dsize[1]} but {sources[0].depth} is "
                            f"{size[0]}x{size[1]}; all frames must come from one camera at one resolution")
        csize = image_size(s.color, "colour image")
        if csize != size and not registered:
            if csize[0] * size[1] != size[0] * csize[1]:
                raise ScanError(f"colour image {s.color} is {csize[0]}x{csize[1]} but its depth image {s.depth} "
                                f"is {size[0]}x{size[1]} (a different aspect ratio); register colour to depth first or "
                                "pass --color-intrinsics and --depth-to-color")
            resized += 1
    if resized:
        log.warn(f"{resized} colour image(s) resized to the {size[0]}x{size[1]} depth resolution "
                 f"(e.g. {sources[0].color.name})")
    return size


def views_agree(depth_a: np.ndarray, pose_a: np.ndarray, depth_b: np.ndarray, pose_b: np.ndarray,
                intr: Intrinsics) -> tuple[float, float] | None:
    """How well view a's depth, moved into view b by the poses, lands on view b's depth.

    Returns (fraction of the overlapping points within 2 cm / 3 %, overlap fraction), or None
    when too few of a's points fall inside b's image to tell.
    """
    pts, _ = backproject(depth_a, intr, pose_a, stride=2)
    if len(pts) == 0:
        return None
    uv, z = project(pts, intr, pose_b)
    u, v = np.round(uv[:, 0]), np.round(uv[:, 1])
    inside = (z > 0) & (u >= 0) & (u < intr.width) & (v >= 0) & (v < intr.height)
    zb = np.zeros_like(z)
    zb[inside] = depth_b[v[inside].astype(int), u[inside].astype(int)]
    overlap = inside & (zb > 0)
    if overlap.mean() < 0.2:
        return None
    close = np.abs(z[overlap] - zb[overlap]) < np.maximum(0.02, 0.03 * zb[overlap])
    return float(close.mean()), float(overlap.mean())


def write_imported(out: Path, sources: list[FrameSource], spec: CameraSpec, cfg: ImportConfig, log: ImportLog,
                   *, fmt: str, src: Path, default_scale: float, float_scale: float = 1.0,
                   invalid_depth: int | None = None) -> Path:
    """Check ``sources`` (sizes, intrinsics, depth scale, poses) then write them as a scan, all or nothing.

    ``default_scale`` is the format's depth units per metre for integer images, ``float_scale``
    for float images (1: metres); ``cfg.depth_scale`` overrides both.
    """
    if not sources:
        raise ScanError(f"{src}: no frames to import")
    registration = None
    if cfg.color_intrinsics is not None:
        registration = _registration(cfg, sources)
    size = check_sizes(sources, log, registered=registration is not None)
    intr = resolve_intrinsics(spec, size[0], size[1], log)
    maps = None
    if spec.distortion is not None:
        # the scan format is pinhole: resample every frame as the same camera without its lens distortion
        maps = undistort_maps(intr, spec.distortion)
        log.warn(f"{spec.where}: lens distortion (k1 k2 p1 p2 k3 = "
                 f"{' '.join(f'{c:g}' for c in spec.distortion)}) removed from every frame")
    float_depth = _is_float_depth(sources[0].depth)
    scale = cfg.depth_scale or (float_scale if float_depth else default_scale)
    # Keep integer depth in the source's own units (lossless); store float depth as millimetres.
    out_scale = 1000.0 if float_depth else scale
    # Decode a few frames up front: a wrong scale must fail before anything is written.
    picks = sorted({0, 1, len(sources) // 2, len(sources) - 1} & set(range(len(sources))))
    depths = {}
    for i in picks:
        depths[i] = depth_metres(read_depth_raw(sources[i].depth), scale, invalid_depth)
        if maps is not None and depths[i].shape == maps.shape[1:]:
            depths[i] = remap(depths[i], maps, depth=True)
    medians = [check_depth_scale(depths[i], str(sources[i].depth), scale) for i in picks]
    if all(m is None for m in medians):
        raise ScanError(f"depth images {sources[0].depth} (and the other sampled frames) have no valid "
                        "readings (all zero)")
    if len(sources) > 1 and depths[0].shape == depths[1].shape:
        # Neighbouring frames see mostly the same surfaces; if their depths do not meet, the poses are
        # in another axis convention, direction (world-to-camera) or scale than the format says.
        agree = views_agree(depths[0], sources[0].pose, depths[1], sources[1].pose, intr)
        if agree is not None and agree[0] < 0.5:
            log.warn(f"frames {sources[0].depth.name} and {sources[1].depth.name} do not agree: only "
                     f"{agree[0]:.0%} of their overlapping depth matches; the poses may use another camera "
                     "convention or scale than the format expects, or --depth-scale is wrong")
    log.flush_pose_notes()
    loader = _Loader(sources, size, scale, invalid_depth, maps, registration, intr)
    frames = [_LazyFrame(loader, i, s.pose) for i, s in enumerate(sources)]
    # The warnings list is shared, so camera.json (written last) also records any raised while writing.
    meta = {"import": {"format": fmt, "source": str(Path(src).resolve()), "source_depth_scale": scale,
                       "frames": len(sources), "warnings": log.messages,
                       "color_registered": registration is not None, "undistorted": maps is not None}}
    try:
        write_scan(out, frames, intr, overwrite=cfg.overwrite, depth_scale=out_scale, extra_meta=meta)
    finally:
        loader.close()
    return Path(out)


def write_arrays(out: Path, frames: list[Frame], intr: Intrinsics, cfg: ImportConfig, log: ImportLog, *,
                 fmt: str, src: str, depth_scale: float) -> Path:
    """Write frames already in memory (live capture) with the same checks."""
    for i, f in enumerate(frames):
        if i in (0, len(frames) - 1):
            check_depth_scale(f.depth, f"{src} frame {i}", depth_scale)
    meta = {"import": {"format": fmt, "source": src, "source_depth_scale": depth_scale,
                       "frames": len(frames), "warnings": log.messages}}
    return write_scan(out, frames, intr, overwrite=cfg.overwrite, depth_scale=depth_scale, extra_meta=meta)


# ----------------------------------------------------------------------------- pairing colour with depth

_COLOR_TOKENS = ("colour", "color", "rgb", "image", "img")
_DEPTH_TOKENS = ("depth",)


def _pair_key(stem: str) -> str:
    """'000000-color' -> '000000', 'rgb_0001' -> '0001', 'frame-000000.depth' -> 'frame-000000'."""
    key = re.sub(r"(?i)(colour|color|rgb|images?|img|depth)", "", stem)
    return re.sub(r"^[-_.\s]+|[-_.\s]+$", "", key) or stem


def _is_kind(name: str, tokens: tuple[str, ...]) -> bool:
    n = name.lower()
    return any(t in n for t in tokens)


def _images(folder: Path, exts: tuple[str, ...]) -> list[Path]:
    return [p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in exts and not p.name.startswith(".")]


def find_pairs(root: Path, log: ImportLog) -> list[tuple[Path, Path]]:
    """Pair colour with depth images in ``root``.

    Accepted layouts: ``color/`` (or colour, rgb, image(s)) + ``depth/``
    sub-folders; or files named ``*-color.*`` / ``*-depth.*`` (or rgb_*,
    depth_*, ...) side by side. Files pair by name with the colour/depth word
    removed; sub-folders whose names do not match pair by sorted order when
    their counts agree.
    """
    subdirs = [p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")]
    depth_dirs = [p for p in subdirs if _is_kind(p.name, _DEPTH_TOKENS)]
    color_dirs = [p for p in subdirs if _is_kind(p.name, _COLOR_TOKENS) and p not in depth_dirs]
    if depth_dirs and color_dirs:
        if len(depth_dirs) > 1 or len(color_dirs) > 1:
            names = ", ".join(sorted(p.name for p in depth_dirs + color_dirs))
            raise UserError(f"{root}: several colour/depth sub-folders ({names}); point SRC at a folder with "
                            "one colour and one depth folder")
        colors, depths = _images(color_dirs[0], COLOR_EXTS), _images(depth_dirs[0], DEPTH_EXTS)
        where = f"{color_dirs[0]} and {depth_dirs[0]}"
        return _pair(colors, depths, where, log, allow_order=True)
    files = _images(root, COLOR_EXTS + DEPTH_EXTS)
    depths = [p for p in files if _is_kind(p.stem, _DEPTH_TOKENS) and p.suffix.lower() in DEPTH_EXTS]
    colors = [p for p in files if p not in depths and _is_kind(p.stem, _COLOR_TOKENS)
              and p.suffix.lower() in COLOR_EXTS]
    if not depths or not colors:
        raise ScanError(f"{root}: found no colour + depth images (expected color/ + depth/ folders, or files "
                        f"named like 000000-color.png and 000000-depth.png)")
    return _pair(colors, depths, str(root), log, allow_order=False)


def _pair(colors: list[Path], depths: list[Path], where: str, log: ImportLog,
          allow_order: bool) -> list[tuple[Path, Path]]:
    if not colors or not depths:
        raise ScanError(f"{where}: {len(colors)} colour and {len(depths)} depth images; need both")
    cmap: dict[str, Path] = {}
    dmap: dict[str, Path] = {}
    for m, files in ((cmap, colors), (dmap, depths)):
        for p in files:
            k = _pair_key(p.stem)
            if k in m:
                raise ScanError(f"{where}: {m[k].name} and {p.name} are both frame {k!r}; keep one")
            m[k] = p
    if set(cmap) == set(dmap):
        keys = sorted(cmap, key=natural_key)
        return [(cmap[k], dmap[k]) for k in keys]
    if allow_order and len(colors) == len(depths) and not set(cmap) & set(dmap):
        log.warn(f"{where}: file names do not match; paired colour and depth images by sorted order")
        return list(zip(sorted(colors, key=lambda p: natural_key(p.name)),
                        sorted(depths, key=lambda p: natural_key(p.name)), strict=True))
    lone_c = sorted(set(cmap) - set(dmap), key=natural_key)
    lone_d = sorted(set(dmap) - set(cmap), key=natural_key)
    if lone_c:
        raise ScanError(f"colour image {cmap[lone_c[0]]} has no matching depth image "
                        f"({len(colors)} colour vs {len(depths)} depth images in {where})")
    raise ScanError(f"depth image {dmap[lone_d[0]]} has no matching colour image "
                    f"({len(colors)} colour vs {len(depths)} depth images in {where})")
