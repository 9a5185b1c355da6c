"""Reading and writing scans.

Layout (compatible with the published Dream2Real data, plus interop files)::

    SCAN/
      images/rgb_0000.png      8-bit RGB
      depth/depth_0000.png     uint16, value / depth_scale = metres, 0 = no reading
      poses.txt                one flattened row-major 4x4 camera-to-world matrix per row
      camera.json              width, height, fx, fy, cx, cy, depth_scale, convention
      transforms.json          nerfstudio / Instant-NGP (OpenGL camera axes)
      masks/mask_0000.png      optional, uint8 instance ids (0 = none), simulated scans only
      scene.json               optional ground truth, simulated scans only (privileged)
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from dream2real.errors import ScanError
from dream2real.scan.camera import CV_TO_GL, Intrinsics
from dream2real.utils.io import atomic_output_dir, read_json, write_json

CONVENTION = "opencv"  # x right, y down, z forward; poses are camera-to-world
DEFAULT_DEPTH_SCALE = 1000.0  # millimetres


@dataclass
class Frame:
    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 metres, 0 = no reading
    pose: np.ndarray  # (4, 4) camera-to-world
    mask: np.ndarray | None = None  # (H, W) uint8 instance ids


def rgb_name(i: int) -> str:
    return f"images/rgb_{i:04d}.png"


def depth_name(i: int) -> str:
    return f"depth/depth_{i:04d}.png"


def mask_name(i: int) -> str:
    return f"masks/mask_{i:04d}.png"


def check_pose(T: np.ndarray, where: str, tol: float = 1e-3) -> None:
    """Raise ScanError unless T is a finite rigid transform."""
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ScanError(f"{where}: pose is not a finite 4x4 matrix")
    if not np.allclose(T[3], [0, 0, 0, 1], atol=tol):
        raise ScanError(f"{where}: pose's last row is {T[3].round(4).tolist()}, expected [0, 0, 0, 1]")
    R = T[:3, :3]
    err = np.abs(R.T @ R - np.eye(3)).max()
    if err > tol:
        raise ScanError(f"{where}: pose rotation is not orthonormal (error {err:.2g}); poses must be rigid")
    if np.linalg.det(R) < 0:
        raise ScanError(f"{where}: pose rotation is a reflection (determinant -1), not a rotation: one axis is "
                        "flipped (a left-handed frame?); poses must be proper rigid transforms")


@dataclass
class Scan:
    """A validated scan on disk. Images are read lazily, poses and intrinsics eagerly."""

    root: Path
    intrinsics: Intrinsics
    poses: np.ndarray  # (N, 4, 4)
    depth_scale: float = DEFAULT_DEPTH_SCALE
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def num_views(self) -> int:
        return len(self.poses)

    @property
    def has_masks(self) -> bool:
        return (self.root / mask_name(0)).is_file()

    @property
    def has_ground_truth(self) -> bool:
        return (self.root / "scene.json").is_file()

    def rgb(self, i: int) -> np.ndarray:
        return _read_image(self.root / rgb_name(i), "RGB")

    def depth(self, i: int) -> np.ndarray:
        raw = _read_depth(self.root / depth_name(i))
        return raw.astype(np.float32) / np.float32(self.depth_scale)

    def mask(self, i: int) -> np.ndarray:
        """Ground-truth instance mask (privileged: evaluation and oracle back-ends only)."""
        path = self.root / mask_name(i)
        if not path.is_file():
            raise ScanError(f"{path} not found: this scan has no ground-truth masks (only simulated scans do)")
        return np.asarray(Image.open(path))

    def frame(self, i: int, with_mask: bool = False) -> Frame:
        return Frame(self.rgb(i), self.depth(i), self.poses[i].copy(),
                     self.mask(i) if with_mask and self.has_masks else None)

    def ground_truth(self) -> dict[str, Any]:
        """The simulator's scene.json (privileged: evaluation and oracle back-ends only)."""
        return read_json(self.root / "scene.json", "ground-truth scene file", ScanError)


def _read_image(path: Path, mode: str) -> np.ndarray:
    if not path.is_file():
        raise ScanError(f"missing image {path}")
    try:
        with Image.open(path) as im:
            return np.asarray(im.convert(mode))
    except OSError as exc:
        raise ScanError(f"cannot read image {path}: {exc}") from None


def _read_depth(path: Path) -> np.ndarray:
    if not path.is_file():
        raise ScanError(f"missing depth image {path}")
    try:
        with Image.open(path) as im:
            arr = np.asarray(im)
    except OSError as exc:
        raise ScanError(f"cannot read depth image {path}: {exc}") from None
    if arr.ndim != 2 or arr.dtype not in (np.uint16, np.int32, np.uint32):
        raise ScanError(
            f"depth image {path} must be a single-channel 16-bit PNG of depth units "
            f"(got {arr.dtype} with shape {arr.shape})"
        )
    return arr


def _pose_rows(path: Path) -> np.ndarray:
    """poses.txt as (N, 16) floats; the first bad line is named (in the file's terms, not numpy's)."""
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise ScanError(f"cannot read {path} as text ({type(exc).__name__})") from None
    rows = []
    for k, line in enumerate(lines, 1):
        text = line.split("#", 1)[0].strip()
        if not text:
            continue
        parts = text.replace(",", " ").split()
        if len(parts) != 16:
            raise ScanError(f"{path} line {k}: {len(parts)} numbers, expected 16 (a flattened 4x4 camera-to-world "
                            "matrix per line)")
        try:
            vals = [float(v) for v in parts]
        except ValueError:
            word = next(v for v in parts if not _is_number(v))
            raise ScanError(f"{path} line {k}: {word[:20]!r} is not a number") from None
        rows.append(vals)
    if not rows:
        raise ScanError(f"{path} has no poses (one flattened 4x4 camera-to-world matrix per line)")
    return np.asarray(rows, np.float64)


def _is_number(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False


def load_scan(root: str | Path, check_images: bool = True) -> Scan:
    """Load and validate a scan folder; raise :class:`ScanError` with a one-line reason."""
    root = Path(root)
    if root.is_file():
        raise ScanError(f"{root} is a file, not a scan folder; give the folder that holds camera.json and poses.txt")
    if not root.is_dir():
        raise ScanError(f"scan folder {root} does not exist; create one with `dream2real scan` or `dream2real import`")
    cam = read_json(root / "camera.json", "camera file", ScanError)
    try:
        intr = Intrinsics(int(cam["width"]), int(cam["height"]), float(cam["fx"]), float(cam["fy"]),
                          float(cam["cx"]), float(cam["cy"]))
        depth_scale = float(cam.get("depth_scale", DEFAULT_DEPTH_SCALE))
    except (KeyError, TypeError, ValueError) as exc:
        raise ScanError(f"{root / 'camera.json'} lacks a valid field {exc}; it needs width, height, fx, fy, cx, cy") \
            from None
    if cam.get("convention", CONVENTION) != CONVENTION:
        raise ScanError(f"{root / 'camera.json'}: convention {cam['convention']!r} is not supported; "
                        f"use {CONVENTION!r} (import other formats with `dream2real import`)")
    values = {"fx": intr.fx, "fy": intr.fy, "cx": intr.cx, "cy": intr.cy, "depth_scale": depth_scale}
    bad = [k for k, v in values.items() if not np.isfinite(v)]
    if bad:
        raise ScanError(f"{root / 'camera.json'}: {', '.join(bad)} must be finite numbers (got "
                        f"{', '.join(str(values[k]) for k in bad)})")
    if depth_scale <= 0 or intr.width <= 0 or intr.height <= 0 or intr.fx <= 0 or intr.fy <= 0:
        raise ScanError(f"{root / 'camera.json'}: width, height, fx, fy and depth_scale must be positive")

    poses_path = root / "poses.txt"
    if not poses_path.is_file():
        raise ScanError(f"missing {poses_path} (one flattened 4x4 camera-to-world matrix per row)")
    rows = _pose_rows(poses_path)
    poses = rows.reshape(-1, 4, 4)
    for i, T in enumerate(poses):
        check_pose(T, f"{poses_path} row {i + 1}")

    n = len(poses)
    n_rgb = len(list((root / "images").glob("rgb_*.png")))
    n_depth = len(list((root / "depth").glob("depth_*.png")))
    if n_rgb != n or n_depth != n:
        raise ScanError(f"{root}: {n} poses but {n_rgb} RGB and {n_depth} depth images; every view needs all three")
    scan = Scan(root, intr, poses, depth_scale, meta=cam)
    if check_images:
        for i in range(n):
            rgb_size = _image_size(root / rgb_name(i))
            depth = _read_depth(root / depth_name(i))
            if rgb_size != (intr.width, intr.height) or depth.shape != (intr.height, intr.width):
                raise ScanError(
                    f"view {i}: RGB is {rgb_size[0]}x{rgb_size[1]} and depth {depth.shape[1]}x{depth.shape[0]}, "
                    f"but camera.json says {intr.width}x{intr.height}"
                )
    return scan


def _image_size(path: Path) -> tuple[int, int]:
    """The image's size, after decoding all of it (a truncated file fails here, not in the middle of perceive)."""
    if not path.is_file():
        raise ScanError(f"missing image {path}")
    try:
        with Image.open(path) as im:
            im.load()
            return im.size
    except (OSError, SyntaxError, ValueError) as exc:
        raise ScanError(f"cannot read image {path}: {exc}") from None


def transforms_json(intr: Intrinsics, poses: np.ndarray, depth_scale: float) -> dict[str, Any]:
    """nerfstudio / Instant-NGP camera file. Their camera axes are OpenGL's."""
    return {
        "camera_model": "OPENCV",
        "w": intr.width, "h": intr.height,
        # nerfstudio and Instant-NGP put pixel centres at +0.5, OpenCV at integers
        "fl_x": intr.fx, "fl_y": intr.fy, "cx": intr.cx + 0.5, "cy": intr.cy + 0.5,
        "k1": 0.0, "k2": 0.0, "p1": 0.0, "p2": 0.0,
        # nerfstudio multiplies depth PNG values by this to get metres
        "depth_unit_scale_factor": 1.0 / depth_scale,
        "frames": [
            {"file_path": rgb_name(i), "depth_file_path": depth_name(i),
             "transform_matrix": (T @ CV_TO_GL).tolist()}
            for i, T in enumerate(poses)
        ],
    }


def write_scan(out: str | Path, frames: list[Frame], intr: Intrinsics, *, overwrite: bool = False,
               depth_scale: float = DEFAULT_DEPTH_SCALE, scene: dict[str, Any] | None = None,
               extra_meta: dict[str, Any] | None = None) -> Path:
    """Write ``frames`` as a scan folder, atomically (all or nothing)."""
    if not frames:
        raise ScanError("no frames to write")
    out = Path(out)
    with atomic_output_dir(out, overwrite) as tmp:
        for sub in ("images", "depth"):
            (tmp / sub).mkdir()
        if any(f.mask is not None for f in frames):
            (tmp / "masks").mkdir()
        for i, f in enumerate(frames):
            if f.rgb.shape[:2] != (intr.height, intr.width) or f.depth.shape != (intr.height, intr.width):
                raise ScanError(f"frame {i} is not {intr.width}x{intr.height}")
            check_pose(np.asarray(f.pose, float), f"frame {i}")
            Image.fromarray(np.ascontiguousarray(f.rgb[..., :3], dtype=np.uint8)).save(tmp / rgb_name(i))
            d = np.nan_to_num(np.asarray(f.depth, np.float64), nan=0.0, posinf=0.0, neginf=0.0)
            raw = np.clip(np.round(d * depth_scale), 0, 65535).astype(np.uint16)
            Image.fromarray(raw).save(tmp / depth_name(i))
            if f.mask is not None:
                Image.fromarray(f.mask.astype(np.uint8)).save(tmp / mask_name(i))
        poses = np.stack([np.asarray(f.pose, float) for f in frames])
        np.savetxt(tmp / "poses.txt", poses.reshape(len(frames), 16), fmt="%.9f")
        write_json(tmp / "camera.json", {**intr.to_dict(), "depth_scale": depth_scale, "convention": CONVENTION,
                                         "pose": "camera_to_world", **(extra_meta or {})})
        write_json(tmp / "transforms.json", transforms_json(intr, poses, depth_scale))
        if scene is not None:
            (tmp / "scene.json").write_text(json.dumps(scene, indent=2) + "\n")
    return out
