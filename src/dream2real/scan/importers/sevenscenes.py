"""Microsoft 7-Scenes and 3DMatch-style RGB-D sequences.

Layout: ``frame-XXXXXX.color.png|jpg``, ``frame-XXXXXX.depth.png`` (uint16
millimetres; 7-Scenes marks missing depth with 65535) and
``frame-XXXXXX.pose.txt`` (a 4x4 camera-to-world matrix) in one sequence
folder, or in ``seq-NN`` sub-folders of a scene folder (imported in order; they
share the scene's world frame). 3DMatch puts a 3x3 ``camera-intrinsics.txt``
in the scene folder. 7-Scenes ships none: its depth camera is taken as
fx = fy = 585, cx = 320, cy = 240 at 640x480, and its colour is NOT
registered to depth (a few pixels off), so colour on the geometry is
approximate; pass ``--intrinsics`` to override.
"""

from __future__ import annotations

from pathlib import Path

from dream2real.errors import ScanError
from dream2real.scan.importers import IMPORTERS
from dream2real.scan.importers.files import begin, natural_key, read_numbers, require_dir, select
from dream2real.scan.importers.intrinsics import read_intrinsics
from dream2real.scan.importers.options import CameraSpec, FrameSource, ImportConfig, ImportLog
from dream2real.scan.importers.poses import rigid_pose
from dream2real.scan.importers.writer import write_imported

SEVEN_SCENES_DEPTH = CameraSpec(585.0, 585.0, 320.0, 240.0, 640, 480, where="7-Scenes default depth intrinsics")
INVALID_DEPTH = 65535


def _sequences(src: Path) -> list[Path]:
    if any(src.glob("frame-*.pose.txt")):
        return [src]
    seqs = sorted((p for p in src.iterdir() if p.is_dir() and any(p.glob("frame-*.pose.txt"))),
                  key=lambda p: natural_key(p.name))
    if not seqs:
        raise ScanError(f"{src}: no frame-XXXXXX.pose.txt files here or in its seq-* folders; "
                        "is this a 7-Scenes / 3DMatch sequence?")
    return seqs


def _frames(seq: Path, log: ImportLog) -> list[FrameSource]:
    out = []
    poses = sorted(seq.glob("frame-*.pose.txt"), key=lambda p: natural_key(p.name))
    stems = {p.name[: -len(".pose.txt")] for p in poses}
    # Every depth image needs a pose: a mismatch means a truncated copy of the data.
    for d in sorted(seq.glob("frame-*.depth.png"), key=lambda p: natural_key(p.name)):
        if d.name[: -len(".depth.png")] not in stems:
            raise ScanError(f"depth image {d} has no pose file {d.name.replace('.depth.png', '.pose.txt')}")
    for p in poses:
        stem = p.name[: -len(".pose.txt")]
        color = next((seq / f"{stem}.color{ext}" for ext in (".png", ".jpg", ".jpeg")
                      if (seq / f"{stem}.color{ext}").is_file()), None)
        if color is None:
            raise ScanError(f"missing colour image {seq / (stem + '.color.png')} (pose {p.name} has no image)")
        depth = seq / f"{stem}.depth.png"
        if not depth.is_file():
            raise ScanError(f"missing depth image {depth} (pose {p.name} has no depth)")
        nums = read_numbers(p, "pose file")
        if nums.size != 16:
            raise ScanError(f"pose file {p} has {nums.size} numbers; expected a 4x4 matrix")
        out.append(FrameSource(color, depth, rigid_pose(nums.reshape(4, 4), f"pose file {p}", log)))
    return out


@IMPORTERS.register("7scenes")
def import_7scenes(src: Path, out: Path, cfg: ImportConfig) -> Path:
    """Import a 7-Scenes / 3DMatch sequence folder, or a scene folder of seq-* sequences."""
    begin(out, cfg)
    log = ImportLog()
    src = require_dir(src, "7-Scenes / 3DMatch folder")
    if cfg.poses is not None:
        raise ScanError("--poses is not used by the 7scenes importer (poses are the frame-*.pose.txt files)")
    seqs = _sequences(src)
    sources = [f for seq in seqs for f in _frames(seq, log)]
    sources = select(sources, cfg, str(src))
    path = cfg.intrinsics
    if path is None:
        path = next((d / "camera-intrinsics.txt" for d in (src, src.parent)
                     if (d / "camera-intrinsics.txt").is_file()), None)
    if path is not None:
        spec = read_intrinsics(path)
    else:
        spec = SEVEN_SCENES_DEPTH
        if cfg.color_intrinsics is None:
            log.warn("no camera-intrinsics.txt: using 7-Scenes' depth intrinsics (585, 585, 320, 240); its colour "
                     "is not registered to depth, so colours sit a few pixels off the geometry (pass "
                     "--color-intrinsics and --depth-to-color to register it)")
    return write_imported(out, sources, spec, cfg, log, fmt="7scenes", src=src, default_scale=1000.0,
                          invalid_depth=INVALID_DEPTH)
