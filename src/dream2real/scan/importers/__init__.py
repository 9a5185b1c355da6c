"""Importers from real RGB-D capture formats into the dream2real scan format.

Each importer is registered by name in :data:`IMPORTERS` and called as
``importer(src, out, cfg) -> out``; it reads ``src``, checks it (frame counts,
depth scale, rigid poses, image sizes), converts poses to camera-to-world in
OpenCV axes and writes ``out`` atomically. Problems raise a one-line
:class:`~dream2real.errors.ScanError` / :class:`~dream2real.errors.UserError`
naming the offending file; fix-ups raise :class:`ScanImportWarning` and are
recorded in ``camera.json`` under ``import.warnings``.

=========== ==========================================================
name        source
=========== ==========================================================
tum         TUM RGB-D: rgb.txt, depth.txt, groundtruth.txt
7scenes     7-Scenes / 3DMatch: frame-XXXXXX.{color,depth,pose}.*
nerfstudio  nerfstudio / Instant-NGP transforms.json with depth
redwood     Open3D / Redwood trajectory .log + colour/depth images
folder      colour + depth images + one intrinsics file, no poses
realsense   live Intel RealSense capture (``pip install dream2real[realsense]``)
=========== ==========================================================
"""

from __future__ import annotations

from pathlib import Path

from dream2real.registry import Registry

IMPORTERS: Registry[Path] = Registry("scan importer")

# Importing the modules registers them (they need IMPORTERS, hence after it).
from dream2real.scan.importers import (  # noqa: E402, F401
    folder,
    nerfstudio,
    realsense,
    redwood,
    sevenscenes,
    tum,
)
from dream2real.scan.importers.options import ImportConfig, ScanImportWarning  # noqa: E402


def import_scan(fmt: str, src: str | Path, out: str | Path, cfg: ImportConfig | None = None) -> Path:
    """Import ``src`` (in format ``fmt``) as a scan folder ``out``; returns ``out``."""
    return IMPORTERS.get(fmt)(Path(src), Path(out), cfg or ImportConfig())


__all__ = ["IMPORTERS", "ImportConfig", "ScanImportWarning", "import_scan"]
