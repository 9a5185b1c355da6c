"""Writing an import as a scan: size, intrinsics, depth-scale and pose checks, then lazy frames to write_scan.

Every importer turns its source into a list of :class:`FrameSource` (colour
path, depth path, camera-to-world pose in OpenCV axes) plus a
:class:`CameraSpec`, then calls :func:`write_imported`, which checks
everything it can before writing (image sizes, intrinsics, depth scale) and
writes the scan through :func:`dream2real.scan.format.write_scan`, so a failure
part-way leaves nothing behind.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dream2real.errors import ScanError
from dream2real.scan.camera import Intrinsics, backproject, project
from dream2real.scan.format import Frame, write_scan
from dream2real.scan.importers.images import (
    _is_float_depth,
    check_depth_scale,
    depth_metres,
    image_size,
    read_color,
    read_depth_raw,
)
from dream2real.scan.importers.intrinsics import read_intrinsics, resolve_intrinsics
from dream2real.scan.importers.lens import ColorRegistration, remap, undistort_maps
from dream2real.scan.importers.options import CameraSpec, FrameSource, ImportConfig, ImportLog
from dream2real.scan.importers.poses import read_rigid
from dream2real.utils.progress import counter


class _Loader:
    """Decodes one frame at a time for write_scan, keeping only the latest in memory."""

    def __init__(self, sources: list[FrameSource], size: tuple[int, int], scale: float, invalid: int | None,
                 maps: np.ndarray | None = None, registration: ColorRegistration | None = None,
                 intr: Intrinsics | None = None):
        self.sources, self.size, self.scale, self.invalid = sources, size, scale, invalid
        self.maps = maps  # undistortion remap (2, H, W), or None
        self.registration, self.intr = registration, intr
        self._cached: tuple[int, np.ndarray, np.ndarray] | None = None
        self._bar = counter(len(sources), "importing") if len(sources) > 20 else None

    def get(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        if self._cached is None or self._cached[0] != i:
            src = self.sources[i]
            reg = self.registration
            rgb = read_color(src.color, (reg.intr.width, reg.intr.height) if reg else self.size)
            raw = read_depth_raw(src.depth)
            if (raw.shape[1], raw.shape[0]) != self.size:  # the header check ran already; belt and braces
                raise ScanError(f"depth image {src.depth} is {raw.shape[1]}x{raw.shape[0]}, "
                                f"expected {self.size[0]}x{self.size[1]}")
            depth = depth_metres(raw, self.scale, self.invalid)
            if self.maps is not None:
                depth = remap(depth, self.maps, depth=True)
                if reg is None:
                    rgb = remap(rgb, self.maps, depth=False)
            if reg is not None:
                rgb = reg(rgb, depth, self.intr)
            self._cached = (i, rgb, depth)
            if self._bar is not None:
                self._bar.update(1)
        return self._cached[1], self._cached[2]

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


class _LazyFrame(Frame):
    """A Frame whose images are decoded on first use, so long sequences need not fit in memory."""

    def __init__(self, loader: _Loader, index: int, pose: np.ndarray) -> None:
        # Frame's dataclass __init__ is deliberately not called: rgb/depth are properties here.
        self._loader, self._index = loader, index
        self.pose = pose
        self.mask = None

    @property
    def rgb(self) -> np.ndarray:  # type: ignore[override]
        return self._loader.get(self._index)[0]

    @property
    def depth(self) -> np.ndarray:  # type: ignore[override]
        return self._loader.get(self._index)[1]


def _registration(cfg: ImportConfig, sources: list[FrameSource]) -> ColorRegistration:
    spec = read_intrinsics(cfg.color_intrinsics)
    w, h = image_size(sources[0].color, "colour image")
    intr = resolve_intrinsics(spec, w, h, ImportLog())
    for s in sources:
        if image_size(s.color, "colour image") != (w, h):
            raise ScanError(f"colour image {s.color} is not {w}x{h} like {sources[0].color}; all frames must come "
                            "from one colour camera at one resolution")
    return ColorRegistration(intr, spec.distortion, read_rigid(cfg.depth_to_color, "depth-to-colour transform"))


def check_sizes(sources: list[FrameSource], log: ImportLog, registered: bool = False) -> tuple[int, int]:
    """All depth images one size; colour the same size or the same aspect ratio (then resized).

    With ``registered`` colour comes from its own camera (any size) and is resampled onto the depth pixels."""
    size = image_size(sources[0].depth, "depth image")
    resized = 0
    for s in sources:
        dsize = image_size(s.depth, "depth image")
        if dsize != size:
            raise ScanError(f"depth image {s.depth} is {dsize[0]}x{dsize[1]} but {sources[0].depth} is "
                            f"{size[0]}x{size[1]}; all frames must come from one camera at one resolution")
        csize = image_size(s.color, "colour image")
        if csize != size and not registered:
            if csize[0] * size[1] != size[0] * csize[1]:
                raise ScanError(f"colour image {s.color} is {csize[0]}x{csize[1]} but its depth image {s.depth} "
                                f"is {size[0]}x{size[1]} (a different aspect ratio); register colour to depth first or "
                                "pass --color-intrinsics and --depth-to-color")
            resized += 1
    if resized:
        log.warn(f"{resized} colour image(s) resized to the {size[0]}x{size[1]} depth resolution "
                 f"(e.g. {sources[0].color.name})")
    return size


def views_agree(depth_a: np.ndarray, pose_a: np.ndarray, depth_b: np.ndarray, pose_b: np.ndarray,
                intr: Intrinsics) -> tuple[float, float] | None:
    """How well view a's depth, moved into view b by the poses, lands on view b's depth.

    Returns (fraction of the overlapping points within 2 cm / 3 %, overlap fraction), or None
    when too few of a's points fall inside b's image to tell.
    """
    pts, _ = backproject(depth_a, intr, pose_a, stride=2)
    if len(pts) == 0:
        return None
    uv, z = project(pts, intr, pose_b)
    u, v = np.round(uv[:, 0]), np.round(uv[:, 1])
    inside = (z > 0) & (u >= 0) & (u < intr.width) & (v >= 0) & (v < intr.height)
    zb = np.zeros_like(z)
    zb[inside] = depth_b[v[inside].astype(int), u[inside].astype(int)]
    overlap = inside & (zb > 0)
    if overlap.mean() < 0.2:
        return None
    close = np.abs(z[overlap] - zb[overlap]) < np.maximum(0.02, 0.03 * zb[overlap])
    return float(close.mean()), float(overlap.mean())


def write_imported(out: Path, sources: list[FrameSource], spec: CameraSpec, cfg: ImportConfig, log: ImportLog,
                   *, fmt: str, src: Path, default_scale: float, float_scale: float = 1.0,
                   invalid_depth: int | None = None) -> Path:
    """Check ``sources`` (sizes, intrinsics, depth scale, poses) then write them as a scan, all or nothing.

    ``default_scale`` is the format's depth units per metre for integer images, ``float_scale``
    for float images (1: metres); ``cfg.depth_scale`` overrides both.
    """
    if not sources:
        raise ScanError(f"{src}: no frames to import")
    registration = None
    if cfg.color_intrinsics is not None:
        registration = _registration(cfg, sources)
    size = check_sizes(sources, log, registered=registration is not None)
    intr = resolve_intrinsics(spec, size[0], size[1], log)
    maps = None
    if spec.distortion is not None:
        # the scan format is pinhole: resample every frame as the same camera without its lens distortion
        maps = undistort_maps(intr, spec.distortion)
        log.warn(f"{spec.where}: lens distortion (k1 k2 p1 p2 k3 = "
                 f"{' '.join(f'{c:g}' for c in spec.distortion)}) removed from every frame")
    float_depth = _is_float_depth(sources[0].depth)
    scale = cfg.depth_scale or (float_scale if float_depth else default_scale)
    # Keep integer depth in the source's own units (lossless); store float depth as millimetres.
    out_scale = 1000.0 if float_depth else scale
    # Decode a few frames up front: a wrong scale must fail before anything is written.
    picks = sorted({0, 1, len(sources) // 2, len(sources) - 1} & set(range(len(sources))))
    depths = {}
    for i in picks:
        depths[i] = depth_metres(read_depth_raw(sources[i].depth), scale, invalid_depth)
        if maps is not None and depths[i].shape == maps.shape[1:]:
            depths[i] = remap(depths[i], maps, depth=True)
    medians = [check_depth_scale(depths[i], str(sources[i].depth), scale) for i in picks]
    if all(m is None for m in medians):
        raise ScanError(f"depth images {sources[0].depth} (and the other sampled frames) have no valid "
                        "readings (all zero)")
    if len(sources) > 1 and depths[0].shape == depths[1].shape:
        # Neighbouring frames see mostly the same surfaces; if their depths do not meet, the poses are
        # in another axis convention, direction (world-to-camera) or scale than the format says.
        agree = views_agree(depths[0], sources[0].pose, depths[1], sources[1].pose, intr)
        if agree is not None and agree[0] < 0.5:
            log.warn(f"frames {sources[0].depth.name} and {sources[1].depth.name} do not agree: only "
                     f"{agree[0]:.0%} of their overlapping depth matches; the poses may use another camera "
                     "convention or scale than the format expects, or --depth-scale is wrong")
    log.flush_pose_notes()
    loader = _Loader(sources, size, scale, invalid_depth, maps, registration, intr)
    frames = [_LazyFrame(loader, i, s.pose) for i, s in enumerate(sources)]
    # The warnings list is shared, so camera.json (written last) also records any raised while writing.
    meta = {"import": {"format": fmt, "source": str(Path(src).resolve()), "source_depth_scale": scale,
                       "frames": len(sources), "warnings": log.messages,
                       "color_registered": registration is not None, "undistorted": maps is not None}}
    try:
        write_scan(out, frames, intr, overwrite=cfg.overwrite, depth_scale=out_scale, extra_meta=meta)
    finally:
        loader.close()
    return Path(out)


def write_arrays(out: Path, frames: list[Frame], intr: Intrinsics, cfg: ImportConfig, log: ImportLog, *,
                 fmt: str, src: str, depth_scale: float) -> Path:
    """Write frames already in memory (live capture) with the same checks."""
    for i, f in enumerate(frames):
        if i in (0, len(frames) - 1):
            check_depth_scale(f.depth, f"{src} frame {i}", depth_scale)
    meta = {"import": {"format": fmt, "source": src, "source_depth_scale": depth_scale,
                       "frames": len(frames), "warnings": log.messages}}
    return write_scan(out, frames, intr, overwrite=cfg.overwrite, depth_scale=depth_scale, extra_meta=meta)
