"""Open3D / Redwood trajectory ``.log`` files with a folder of colour and depth images.

A .log file is a list of blocks: a metadata line "id id n" (the first number
is the frame index) followed by the 4 rows of a 4x4 camera-to-world matrix
in OpenCV axes (Open3D's pinhole convention). Images come in ``color/`` (or
``rgb/``, ``image/``) + ``depth/`` sub-folders, or as ``*-color.*`` /
``*-depth.*`` pairs, sorted by name; frame index i is the i-th pair. Depth is
uint16 millimetres (Open3D's default) unless --depth-scale says otherwise.
Intrinsics: an Open3D ``intrinsic.json`` (or another file that
:func:`~dream2real.scan.importers.intrinsics.read_intrinsics` reads) next to the
images, else Open3D's PrimeSense default (525, 525, 319.5, 239.5 at 640x480).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dream2real.errors import ScanError, UserError
from dream2real.scan.importers import IMPORTERS
from dream2real.scan.importers.files import begin, read_text, require_dir, select
from dream2real.scan.importers.intrinsics import find_intrinsics_file, read_intrinsics
from dream2real.scan.importers.options import CameraSpec, FrameSource, ImportConfig, ImportLog
from dream2real.scan.importers.pairing import find_pairs
from dream2real.scan.importers.poses import rigid_pose
from dream2real.scan.importers.writer import write_imported

PRIMESENSE_DEFAULT = CameraSpec(525.0, 525.0, 319.5, 239.5, 640, 480, where="Open3D PrimeSense default intrinsics")


def read_log(path: Path, log: ImportLog) -> list[tuple[int, np.ndarray]]:
    """(frame index, camera-to-world pose) per block of a .log trajectory."""
    text = read_text(path, "trajectory file")
    lines = [(ln, s.strip()) for ln, s in enumerate(text.splitlines(), 1) if s.strip()]
    if not lines:
        raise ScanError(f"trajectory file {path} is empty")
    if len(lines) % 5:
        raise ScanError(f"{path}: {len(lines)} non-empty lines is not a multiple of 5 "
                        f"(each pose is an 'id id n' line + 4 matrix rows); truncated near line {lines[-1][0]}?")
    out = []
    for b in range(0, len(lines), 5):
        ln, head = lines[b]
        try:
            frame_id = int(head.split()[0])
            if len(head.split()) != 3:
                raise ValueError
        except (ValueError, IndexError):
            raise ScanError(f"{path} line {ln}: expected the metadata line 'id id n', got {head[:60]!r}") from None
        try:
            rows = [[float(x) for x in lines[b + r][1].split()] for r in range(1, 5)]
        except ValueError:
            raise ScanError(f"{path} lines {ln + 1}-{ln + 4}: the pose rows are not numbers") from None
        if any(len(r) != 4 for r in rows):
            raise ScanError(f"{path} lines {ln + 1}-{ln + 4}: a pose needs 4 rows of 4 numbers")
        out.append((frame_id, rigid_pose(rows, f"{path} line {ln} (frame {frame_id})", log)))
    return out


@IMPORTERS.register("redwood")
def import_redwood(src: Path, out: Path, cfg: ImportConfig) -> Path:
    """Import an Open3D / Redwood .log trajectory with its colour and depth images."""
    begin(out, cfg)
    log = ImportLog()
    src = Path(src)
    if src.is_file() and src.suffix == ".log":
        root, log_path = src.parent, src
    else:
        root = require_dir(src, "Redwood / Open3D folder")
        log_path = cfg.poses
        if log_path is None:
            logs = sorted(root.glob("*.log"))
            if len(logs) != 1:
                found = ", ".join(p.name for p in logs) if logs else "none"
                raise UserError(f"{root}: expected one trajectory .log file (found {found}); "
                                "pass the .log as SRC or with --poses")
            log_path = logs[0]
    entries = read_log(Path(log_path), log)
    pairs = find_pairs(root, log)
    seen: set[int] = set()
    sources = []
    for frame_id, T in entries:
        if not 0 <= frame_id < len(pairs):
            raise ScanError(f"{log_path}: frame id {frame_id} but only {len(pairs)} colour/depth pairs in {root}; "
                            "the trajectory does not match the images")
        if frame_id in seen:
            raise ScanError(f"{log_path}: frame id {frame_id} appears twice")
        seen.add(frame_id)
        color, depth = pairs[frame_id]
        sources.append(FrameSource(color, depth, T))
    if len(entries) != len(pairs):
        log.warn(f"{log_path}: {len(entries)} poses for {len(pairs)} colour/depth pairs; "
                 "importing only the frames with poses")
    sources = select(sources, cfg, str(log_path))
    path = cfg.intrinsics or find_intrinsics_file(root)
    if path is not None:
        spec = read_intrinsics(path)
    else:
        spec = PRIMESENSE_DEFAULT
        log.warn(f"{root}: no intrinsics file; using Open3D's PrimeSense default (525, 525, 319.5, 239.5)")
    return write_imported(out, sources, spec, cfg, log, fmt="redwood", src=root, default_scale=1000.0)
