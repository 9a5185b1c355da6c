"""Camera intrinsics files: finding, reading (JSON or numbers) and fitting them to the depth images."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from dream2real.errors import ScanError
from dream2real.scan.camera import Intrinsics
from dream2real.scan.importers.files import read_numbers, read_text, require_file
from dream2real.scan.importers.lens import parse_distortion
from dream2real.scan.importers.options import CameraSpec, ImportLog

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
