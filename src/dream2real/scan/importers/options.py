"""Import options and bookkeeping: ImportConfig, ImportLog, the warning class, FrameSource, CameraSpec."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dream2real.errors import UserError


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
