"""Image I/O: sizes from headers, colour and raw depth reading, depth in metres and its scale check."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from dream2real.errors import ScanError
from dream2real.scan.importers.files import require_file

# Plausible median depth for a tabletop / room RGB-D camera, in metres; outside
# it the depth scale is almost surely wrong.
MIN_MEDIAN_DEPTH = 0.05
MAX_MEDIAN_DEPTH = 20.0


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
