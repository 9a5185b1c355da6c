"""nerfstudio / Instant-NGP ``transforms.json`` with depth images.

``transform_matrix`` is camera-to-world in OpenGL camera axes (x right, y up,
z backward); ours are OpenCV's, so each pose is multiplied on the right by
diag(1, -1, -1, 1). Intrinsics (fl_x, fl_y, cx, cy, w, h, or camera_angle_x)
may be global or per frame; they must describe one camera. nerfstudio and
Instant-NGP put pixel centres at +0.5 (COLMAP's convention) while OpenCV puts
them at integers, hence cx, cy - 0.5. Depth comes from ``depth_file_path``
(or Instant-NGP's ``depth_path``) with ``depth_unit_scale_factor`` (or
``integer_depth_scale``) metres per unit, 0.001 when absent.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from dream2real.errors import ScanError, UserError
from dream2real.scan.camera import CV_TO_GL
from dream2real.scan.importers import IMPORTERS
from dream2real.scan.importers.files import begin, select
from dream2real.scan.importers.images import image_size
from dream2real.scan.importers.intrinsics import read_intrinsics
from dream2real.scan.importers.lens import parse_distortion
from dream2real.scan.importers.options import CameraSpec, FrameSource, ImportConfig, ImportLog
from dream2real.scan.importers.poses import rigid_pose
from dream2real.scan.importers.writer import write_imported
from dream2real.utils.io import read_json

PINHOLE_MODELS = {None, "OPENCV", "PINHOLE", "SIMPLE_PINHOLE", "RADIAL", "SIMPLE_RADIAL"}
DISTORTION_KEYS = ("k1", "k2", "k3", "k4", "p1", "p2")


def _intrinsics(d: dict[str, Any], img_size: tuple[int, int], where: str) -> tuple[float, ...]:
    """(w, h, fx, fy, cx, cy) in OpenCV pixel convention from a transforms.json dict (global or frame)."""
    try:
        w = float(d.get("w", img_size[0]))
        h = float(d.get("h", img_size[1]))
        if "fl_x" in d:
            fx = float(d["fl_x"])
            fy = float(d.get("fl_y", fx))
        elif "camera_angle_x" in d:  # Blender / Instant-NGP: horizontal field of view in radians
            fx = 0.5 * w / math.tan(0.5 * float(d["camera_angle_x"]))
            fy = 0.5 * h / math.tan(0.5 * float(d["camera_angle_y"])) if "camera_angle_y" in d else fx
        else:
            raise ScanError(f"{where}: no focal length (fl_x or camera_angle_x)")
        cx = float(d.get("cx", w / 2.0)) - 0.5
        cy = float(d.get("cy", h / 2.0)) - 0.5
    except (TypeError, ValueError) as exc:
        raise ScanError(f"{where}: intrinsics are not numbers ({exc})") from None
    return (w, h, fx, fy, cx, cy)


def _resolve(base: Path, rel: str, exts: tuple[str, ...]) -> Path:
    p = base / rel
    if p.is_file() or p.suffix:
        return p
    for ext in exts:  # Blender synthetic scenes omit the extension
        if p.with_suffix(ext).is_file():
            return p.with_suffix(ext)
    return p


@IMPORTERS.register("nerfstudio")
def import_nerfstudio(src: Path, out: Path, cfg: ImportConfig) -> Path:
    """Import a nerfstudio / Instant-NGP dataset (a transforms.json or its folder)."""
    begin(out, cfg)
    log = ImportLog()
    src = Path(src)
    path = src / "transforms.json" if src.is_dir() else src
    if not path.exists():
        raise UserError(f"{path} does not exist; pass a transforms.json or the folder holding it")
    if cfg.poses is not None:
        raise UserError("--poses is not used by the nerfstudio importer (poses are in transforms.json)")
    meta = read_json(path, "nerfstudio transforms file")
    if not isinstance(meta, dict) or not isinstance(meta.get("frames"), list) or not meta["frames"]:
        raise ScanError(f"{path} has no 'frames' list")
    base = path.parent
    model = meta.get("camera_model")
    if model not in PINHOLE_MODELS:
        raise ScanError(f"{path}: camera_model {model!r} is not a pinhole camera; undistort the images first")

    sources: list[FrameSource] = []
    cams: list[tuple[float, ...]] = []
    dists: list[tuple[float, ...] | None] = []
    depth_keys = ("depth_file_path", "depth_path")
    for k, fr in enumerate(meta["frames"]):
        where = f"{path} frame {k}"
        if not isinstance(fr, dict) or "file_path" not in fr or "transform_matrix" not in fr:
            raise ScanError(f"{where} lacks file_path or transform_matrix")
        where = f"{path} frame {k} ({fr['file_path']})"
        dkey = next((key for key in depth_keys if key in fr), None)
        if dkey is None:
            raise ScanError(f"{where} has no depth_file_path; dream2real needs a depth image for every frame")
        color = _resolve(base, str(fr["file_path"]), (".png", ".jpg", ".jpeg"))
        depth = _resolve(base, str(fr[dkey]), (".png", ".tif", ".tiff", ".npy"))
        T_gl = rigid_pose(fr["transform_matrix"], where, log)
        sources.append(FrameSource(color, depth, T_gl @ CV_TO_GL))  # OpenGL -> OpenCV camera axes
        merged = {**meta, **fr}
        if abs(float(merged.get("k4", 0.0) or 0.0)) > 1e-12:
            raise ScanError(f"{where}: k4 is a fisheye / rational coefficient; a pinhole camera_model uses "
                            "k1 k2 k3 p1 p2 only: undistort the images first")
        dists.append(parse_distortion({k: merged[k] for k in DISTORTION_KEYS if k in merged}, where))
        needs_size = "w" not in merged or "h" not in merged
        size = image_size(color, "colour image") if needs_size else (0, 0)
        cams.append(_intrinsics(merged, size, where))
    ref = cams[0]
    for k, c in enumerate(cams):
        if not np.allclose(c, ref, rtol=1e-6, atol=1e-6):
            raise ScanError(f"{path}: frame {k} has intrinsics {c[2:]} but frame 0 has {ref[2:]}; "
                            "a dream2real scan has one camera")
    if any(dc != dists[0] for dc in dists):
        raise ScanError(f"{path}: frames have different lens distortion coefficients; a dream2real scan has "
                        "one camera")
    if cfg.intrinsics is not None:
        spec = read_intrinsics(cfg.intrinsics)
    else:
        w, h, fx, fy, cx, cy = ref
        spec = CameraSpec(fx, fy, cx, cy, int(round(w)), int(round(h)), where=str(path), distortion=dists[0])
    sources = select(sources, cfg, str(path))
    for s in sources:
        for p, what in ((s.color, "colour image"), (s.depth, "depth image")):
            if not p.is_file():
                raise ScanError(f"missing {what} {p} (listed in {path})")
    unit_key = next((k for k in ("depth_unit_scale_factor", "integer_depth_scale") if k in meta), None)
    unit = meta[unit_key] if unit_key else 1e-3
    try:
        unit = float(unit)
    except (TypeError, ValueError):
        raise ScanError(f"{path}: depth_unit_scale_factor {unit!r} is not a number") from None
    if not (math.isfinite(unit) and unit > 0):
        raise ScanError(f"{path}: depth_unit_scale_factor must be positive (got {unit})")
    # Units per metre, rounded so 1 / 0.0002 stays exactly 5000.
    default_scale = float(f"{1.0 / unit:.9g}")
    # nerfstudio multiplies float (.npy) depth by the factor too, but only a stated one means "not metres".
    return write_imported(out, sources, spec, cfg, log, fmt="nerfstudio", src=path, default_scale=default_scale,
                          float_scale=default_scale if unit_key else 1.0)
