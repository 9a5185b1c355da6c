"""A plain folder of colour + depth images with one intrinsics file and no poses.

One frame, or several frames from a fixed camera: every frame gets the
identity pose (camera at the world origin, OpenCV axes). Accepted layouts
are those of :func:`~dream2real.scan.importers.pairing.find_pairs`
(``000000-color.png`` + ``000000-depth.png``, ``rgb_0000`` + ``depth_0000``,
or ``color/`` + ``depth/`` sub-folders). Intrinsics come from ``--intrinsics``
or the first of ``camera_params.json``, ``camera.json``, ``intrinsics.json``,
``camera-intrinsics.txt``, ``K.txt``... in the folder. Depth is uint16
millimetres unless --depth-scale says otherwise.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dream2real.errors import ScanError, UserError
from dream2real.scan.importers import IMPORTERS
from dream2real.scan.importers.files import begin, require_dir, select
from dream2real.scan.importers.images import depth_metres, read_depth_raw
from dream2real.scan.importers.intrinsics import INTRINSICS_NAMES, find_intrinsics_file, read_intrinsics
from dream2real.scan.importers.options import FrameSource, ImportConfig, ImportLog
from dream2real.scan.importers.pairing import find_pairs
from dream2real.scan.importers.writer import write_imported


def _check_fixed_camera(sources: list[FrameSource], scale: float, log: ImportLog) -> None:
    """Warn when frames meant to share one pose clearly show different views or scenes."""
    ref = depth_metres(read_depth_raw(sources[0].depth), scale)
    step = max(1, len(sources) // 8)  # a handful of frames is enough to tell
    for s in sources[1::step]:
        d = depth_metres(read_depth_raw(s.depth), scale)
        if d.shape != ref.shape:
            return  # the size check names the file
        both = (d > 0) & (ref > 0)
        if both.sum() < 0.1 * d.size:
            continue
        differs = np.abs(d[both] - ref[both]) > 0.05 * ref[both]  # relative, so any depth unit works
        if differs.mean() > 0.25:
            log.warn(f"{s.depth.name} differs from {sources[0].depth.name} in {differs.mean():.0%} of pixels, "
                     "but a folder import gives all frames one camera pose; for separate scenes import "
                     "one frame each (--start K --max-frames 1)")
            return


@IMPORTERS.register("folder")
def import_folder(src: Path, out: Path, cfg: ImportConfig) -> Path:
    """Import colour + depth images from a fixed camera (identity pose)."""
    begin(out, cfg)
    log = ImportLog()
    src = require_dir(src, "image folder")
    if cfg.poses is not None:
        raise UserError("--poses is not used by the folder importer (every frame has the identity pose)")
    if (src / "poses.txt").is_file() and (src / "camera.json").is_file():
        raise UserError(f"{src} is already a dream2real scan (camera.json + poses.txt); use it as it is")
    pairs = select(find_pairs(src, log), cfg, str(src))
    path = cfg.intrinsics or find_intrinsics_file(src)
    if path is None:
        raise ScanError(f"{src}: no intrinsics file (looked for {', '.join(INTRINSICS_NAMES[:4])}, ...); "
                        "pass --intrinsics FILE")
    spec = read_intrinsics(path)
    sources = [FrameSource(c, d, np.eye(4)) for c, d in pairs]
    if len(sources) > 1:
        _check_fixed_camera(sources, cfg.depth_scale or 1000.0, log)
    return write_imported(out, sources, spec, cfg, log, fmt="folder", src=src, default_scale=1000.0)
