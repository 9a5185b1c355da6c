"""The on-disk scan format: RGB-D frames, intrinsics, camera poses (see docs/SCAN_FORMAT.md)."""

from dream2real.scan.camera import Intrinsics, backproject, project
from dream2real.scan.format import Frame, Scan, load_scan, write_scan

__all__ = ["Intrinsics", "backproject", "project", "Frame", "Scan", "load_scan", "write_scan"]
