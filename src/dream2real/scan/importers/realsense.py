"""Live capture from an Intel RealSense camera (``pip install dream2real[realsense]``).

Captures ``--max-frames`` frames (1 by default) from a fixed camera, depth
aligned to colour by librealsense, and writes a fixed-camera scan: identity
poses, the colour stream's intrinsics, the device's own depth scale. SRC is
a device serial number, or ``-`` for the first camera found.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from dream2real.errors import UserError
from dream2real.scan.camera import Intrinsics
from dream2real.scan.format import Frame
from dream2real.scan.importers import IMPORTERS
from dream2real.scan.importers.files import begin
from dream2real.scan.importers.options import ImportConfig, ImportLog
from dream2real.scan.importers.writer import write_arrays

ANY_DEVICE = ("", "-", ".", "any")


def _rs() -> Any:
    try:
        import pyrealsense2 as rs  # lazy: an optional extra, and it needs librealsense's USB stack
    except ImportError:
        raise UserError("pyrealsense2 is not installed; pip install dream2real[realsense]") from None
    return rs


@IMPORTERS.register("realsense")
def import_realsense(src: Path, out: Path, cfg: ImportConfig) -> Path:
    """Capture a fixed-camera scan from a connected RealSense camera."""
    begin(out, cfg)
    log = ImportLog()
    rs = _rs()
    serial = str(src) if src is not None and str(src) not in ANY_DEVICE else None
    ctx = rs.context()
    serials = [d.get_info(rs.camera_info.serial_number) for d in ctx.query_devices()]
    if not serials:
        raise UserError("no Intel RealSense camera found; connect one to a USB 3 port "
                        "(`rs-enumerate-devices` lists what librealsense sees) and retry")
    if serial is not None and serial not in serials:
        raise UserError(f"no RealSense camera with serial number {serial}; connected: {', '.join(serials)}")
    w, h = cfg.capture_size
    n = cfg.max_frames or 1
    config = rs.config()
    if serial is not None:
        config.enable_device(serial)
    config.enable_stream(rs.stream.depth, w, h, rs.format.z16, cfg.capture_fps)
    config.enable_stream(rs.stream.color, w, h, rs.format.rgb8, cfg.capture_fps)
    pipeline = rs.pipeline(ctx)
    try:
        profile = pipeline.start(config)
    except RuntimeError as exc:
        raise UserError(f"cannot start the RealSense streams at {w}x{h} @ {cfg.capture_fps} fps: {exc}; "
                        "try another --size") from None
    frames: list[Frame] = []
    try:
        units = float(profile.get_device().first_depth_sensor().get_depth_scale())  # metres per unit
        align = rs.align(rs.stream.color)  # depth re-projected into the colour camera
        for _ in range(cfg.warmup_frames):  # let auto-exposure settle
            pipeline.wait_for_frames()
        tries = 0
        while len(frames) < n:
            tries += 1
            if tries > 10 * n + 10:
                raise UserError("the RealSense camera keeps returning incomplete frames; check the USB link")
            fs = align.process(pipeline.wait_for_frames())
            depth, color = fs.get_depth_frame(), fs.get_color_frame()
            if not depth or not color:
                continue
            d = np.asanyarray(depth.get_data()).astype(np.float32) * np.float32(units)
            frames.append(Frame(np.asanyarray(color.get_data()).copy(), d, np.eye(4)))
        ri = profile.get_stream(rs.stream.color).as_video_stream_profile().get_intrinsics()
    except RuntimeError as exc:
        raise UserError(f"RealSense capture failed: {exc}") from None
    finally:
        pipeline.stop()
    if any(abs(c) > 1e-6 for c in getattr(ri, "coeffs", [])):
        log.warn("the colour camera reports lens distortion; it is ignored (small on D400 cameras)")
    intr = Intrinsics(int(ri.width), int(ri.height), float(ri.fx), float(ri.fy), float(ri.ppx), float(ri.ppy))
    scale = float(f"{1.0 / units:.9g}")  # units per metre, 1000 on most models
    return write_arrays(out, frames, intr, cfg, log, fmt="realsense", src=f"realsense:{serial or serials[0]}",
                        depth_scale=scale)
