"""A realistic RGB-D sensor for simulated scans: depth noise, quantisation, dropout and pose error.

PyBullet's renderer gives exact depth and the scanner knows the exact camera pose; a real
active-stereo camera (RealSense D400-type) and a real arm do not. :class:`SensorConfig`
describes the difference; the default (and the ``ideal`` preset) changes nothing.

The depth model, applied to a rendered frame (``0`` = no reading, as the renderer writes it):

1. noise: ``z + N(0, (noise_coeff * z**2)**2)``; stereo depth error grows with the square of the range;
2. quantisation in disparity: ``d = fx * baseline / z`` is rounded to a multiple of ``disparity_step``
   pixels, so depth takes discrete levels spaced ``z**2 * disparity_step / (fx * baseline)`` apart;
3. dropout (the reading is lost, depth 0), with probabilities combined as independent causes:
   ``edge_dropout`` on the pixels either side of a depth jump over :data:`EDGE_JUMP_M` (half of it one
   pixel further out; a jump is a second difference of depth, so a grazing but smooth surface is not one),
   ``dark_dropout`` on dark pixels (luminance under :data:`DARK_LUMINANCE`) and ``shiny_dropout`` on
   specular highlights (value over :data:`SHINY_VALUE`, saturation under :data:`SHINY_SATURATION`).

:func:`perturb_pose` gives the pose a scan *records* (what the robot believes): the true pose moved by
``N(0, pose_error_mm)`` along each world axis and rotated about its own centre by a rotation vector
with ``N(0, pose_error_deg)`` components. The frame is rendered from the true pose.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from dream2real.errors import UserError

DEPTH_MODES = ("ideal", "realistic")
PRESETS = ("ideal", "realistic")
EDGE_JUMP_M = 0.015  # a depth discontinuity: a second difference of depth over this (metres)
DARK_LUMINANCE = 0.12  # Rec. 601 luma in [0, 1]
SHINY_VALUE = 0.94  # HSV value in [0, 1]
SHINY_SATURATION = 0.10  # HSV saturation in [0, 1]


@dataclass
class SensorConfig:
    depth: str = "ideal"  # "ideal": exact rendered depth; "realistic": apply the depth model below
    noise_coeff: float = 0.0  # depth noise sigma = noise_coeff * z^2 (1/m)
    disparity_step: float = 0.0  # disparity quantum (px); 0 = no quantisation
    baseline_m: float = 0.05  # stereo baseline used for the disparity quantisation
    edge_dropout: float = 0.0  # probability of losing depth within 1 px of a depth discontinuity
    dark_dropout: float = 0.0  # probability of losing depth on dark pixels
    shiny_dropout: float = 0.0  # probability of losing depth on specular highlights
    pose_error_mm: float = 0.0  # std of the recorded camera position error, per world axis
    pose_error_deg: float = 0.0  # std of the recorded rotation error, per rotation-vector component

    def __post_init__(self) -> None:
        if self.depth not in DEPTH_MODES:
            raise UserError(f"sensor depth model must be one of {', '.join(DEPTH_MODES)}, got {self.depth!r}")
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "depth":
                continue
            if not np.isfinite(v) or v < 0:
                raise UserError(f"sensor {f.name} must be a non-negative number, got {v!r}")
            if f.name.endswith("_dropout") and v > 1:
                raise UserError(f"sensor {f.name} is a probability and must be in [0, 1], got {v!r}")
        if self.baseline_m <= 0:
            raise UserError(f"sensor baseline_m must be positive, got {self.baseline_m!r}")

    @classmethod
    def preset(cls, name: str) -> SensorConfig:
        """``ideal`` (exact depth and poses) or ``realistic`` (RealSense D435-like depth, 3 mm / 0.3 deg poses)."""
        if name == "ideal":
            return cls()
        if name == "realistic":
            return cls(depth="realistic", noise_coeff=0.002, disparity_step=0.08, baseline_m=0.05,
                       edge_dropout=0.6, dark_dropout=0.5, shiny_dropout=0.3, pose_error_mm=3.0, pose_error_deg=0.3)
        raise UserError(f"unknown sensor {name!r}; choose one of: {', '.join(PRESETS)}")

    def with_pose_error(self, mm: float | None = None, deg: float | None = None) -> SensorConfig:
        """A copy with the pose error overridden where given."""
        return replace(self, pose_error_mm=self.pose_error_mm if mm is None else float(mm),
                       pose_error_deg=self.pose_error_deg if deg is None else float(deg))

    @property
    def ideal_depth(self) -> bool:
        return self.depth == "ideal"

    @property
    def ideal_pose(self) -> bool:
        return self.pose_error_mm == 0 and self.pose_error_deg == 0


def _edge_rings(depth: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Valid pixels next to a depth jump over EDGE_JUMP_M, and those one pixel further out.

    A jump is a second difference of depth (along a row, a column or a diagonal) over the threshold, so a
    surface seen at a grazing angle, whose depth changes fast but smoothly, is not an edge. Holes are not jumps.
    """
    from scipy import ndimage

    d = depth.astype(np.float64)
    pad_d, pad_v = np.pad(d, 1, mode="edge"), np.pad(valid, 1)  # no second difference across the border
    h, w = d.shape

    def shifted(a: np.ndarray, dy: int, dx: int) -> np.ndarray:
        return a[1 + dy:1 + dy + h, 1 + dx:1 + dx + w]

    ring1 = np.zeros(d.shape, bool)
    for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
        fwd, bwd = shifted(pad_d, dy, dx), shifted(pad_d, -dy, -dx)
        ok = shifted(pad_v, dy, dx) & shifted(pad_v, -dy, -dx)
        ring1 |= ok & (np.abs(fwd + bwd - 2 * d) > EDGE_JUMP_M)
    ring1 &= valid
    # a jump between two pixels flags both of them; the second ring is the next pixel out, on both sides
    ring2 = valid & ndimage.binary_dilation(ring1, structure=np.ones((3, 3), bool)) & ~ring1
    return ring1, ring2


def dropout_probability(depth: np.ndarray, rgb: np.ndarray, cfg: SensorConfig) -> np.ndarray:
    """Per-pixel probability (float64, HxW) that the sensor loses the reading."""
    valid = depth > 0
    keep = np.ones(depth.shape, np.float64)
    if cfg.edge_dropout > 0:
        ring1, ring2 = _edge_rings(depth, valid)
        keep *= np.where(ring1, 1 - cfg.edge_dropout, np.where(ring2, 1 - cfg.edge_dropout / 2, 1.0))
    if cfg.dark_dropout > 0 or cfg.shiny_dropout > 0:
        c = rgb[..., :3].astype(np.float64) / 255.0
        luma = c @ np.array([0.299, 0.587, 0.114])
        vmax, vmin = c.max(axis=-1), c.min(axis=-1)
        sat = np.where(vmax > 0, (vmax - vmin) / np.maximum(vmax, 1e-12), 0.0)
        keep *= np.where(luma < DARK_LUMINANCE, 1 - cfg.dark_dropout, 1.0)
        keep *= np.where((vmax > SHINY_VALUE) & (sat < SHINY_SATURATION), 1 - cfg.shiny_dropout, 1.0)
    return np.where(valid, 1.0 - keep, 0.0)


def apply_depth_model(depth: np.ndarray, rgb: np.ndarray, fx: float, cfg: SensorConfig,
                      rng: np.random.Generator) -> np.ndarray:
    """The depth a realistic sensor would report for a rendered ``depth`` (metres, 0 = no reading).

    Returns a new array of the same dtype; 0 still means no reading. The ideal model returns an exact copy
    and draws nothing from ``rng``.
    """
    if cfg.ideal_depth:
        return depth.copy()
    z = depth.astype(np.float64)
    valid = z > 0
    # draw both fields whatever the settings, so one setting does not shift another's random numbers
    gauss = rng.standard_normal(z.shape)
    u = rng.random(z.shape)
    out = z + gauss * (cfg.noise_coeff * z * z)
    out = np.maximum(out, 0.5 * z)  # a (rare) many-sigma draw must not flip or zero the reading
    if cfg.disparity_step > 0:
        fb = float(fx) * cfg.baseline_m
        disp = fb / np.where(valid, out, 1.0)
        disp_q = np.maximum(np.round(disp / cfg.disparity_step), 1.0) * cfg.disparity_step
        out = fb / disp_q
    out[u < dropout_probability(depth, rgb, cfg)] = 0.0
    out[~valid] = 0.0
    return out.astype(depth.dtype)


def perturb_pose(T: np.ndarray, cfg: SensorConfig, rng: np.random.Generator) -> np.ndarray:
    """The camera-to-world pose the robot records for a true pose ``T``: a small rigid error.

    Translation: ``N(0, pose_error_mm)`` per world axis; rotation: about the camera centre, a rotation
    vector with ``N(0, pose_error_deg)`` components. Zero error returns an exact copy and draws nothing.
    """
    T = np.asarray(T, float)
    if cfg.ideal_pose:
        return T.copy()
    from scipy.spatial.transform import Rotation

    dt = rng.normal(0.0, cfg.pose_error_mm / 1000.0, 3)
    dr = Rotation.from_rotvec(np.deg2rad(rng.normal(0.0, cfg.pose_error_deg, 3))).as_matrix()
    out = np.eye(4)
    out[:3, :3] = T[:3, :3] @ dr
    out[:3, 3] = T[:3, 3] + dt
    return out
