"""Typed configuration of the imagination stage and the paper's grid presets."""

from __future__ import annotations

import re
from dataclasses import dataclass, field, fields, replace
from typing import Any

from dream2real.errors import UserError

ORIENTATIONS = ("none", "yaw4", "yaw8", "axis24")
VISUAL_MODELS = ("mesh", "points", "one_view", "nerf")  # see dream2real.visual.points


@dataclass(frozen=True)
class GridPreset:
    shape: tuple[int, int, int]  # positions along world x, y and heights
    orientations: str
    note: str = ""


# The paper's grids. Shelf: 60 positions along the shelf's length (world y in our shelf scene),
# 16 along its depth (world x), 36 heights, times the 24 axis-aligned orientations = 829,440 poses.
GRID_PRESETS: dict[str, GridPreset] = {
    "default": GridPreset((60, 60, 5), "yaw8", "a quick tabletop grid, 8 yaws"),
    "shopping": GridPreset((100, 100, 7), "yaw8", "paper: 100x100x7 = 70,000 positions x 8 yaws"),
    "pool": GridPreset((150, 150, 5), "none", "paper: 150x150x5 = 112,500 poses"),
    "shelf": GridPreset((16, 60, 36), "axis24", "paper: 60x16x36 positions x 24 orientations = 829,440"),
}


def parse_grid(text: str) -> tuple[tuple[int, int, int], str | None]:
    """``shopping`` | ``pool`` | ``shelf`` | ``default`` | ``NXxNYxNZ`` -> (shape, orientations or None)."""
    key = text.strip().lower()
    if key in GRID_PRESETS:
        p = GRID_PRESETS[key]
        return p.shape, p.orientations
    m = re.fullmatch(r"(\d+)x(\d+)(?:x(\d+))?", key)
    if not m:
        raise UserError(f"--grid {text!r} is not a preset ({', '.join(GRID_PRESETS)}) or NXxNYxNZ like 60x60x5")
    shape = (int(m.group(1)), int(m.group(2)), int(m.group(3) or 1))
    if min(shape) < 1 or shape[0] * shape[1] * shape[2] > 50_000_000:
        raise UserError(f"--grid {text!r}: each size must be >= 1 and the grid at most 50 million positions")
    return shape, None


@dataclass
class ImagineConfig:
    """Everything that chooses how goal poses are imagined and scored.

    Ablations of the paper: ``scorer="random"`` (Physics-Only), ``show_distractors`` (D2R-Distract),
    ``use_norm=False`` (D2R-No-Norm), ``vis_prior`` (D2R-Vis-Prior), ``visual_model="one_view"``
    (D2R-One-View), ``smoothing=False`` (D2R-No-Smooth).
    """

    grid: tuple[int, int, int] = (60, 60, 5)  # positions along x, y and heights
    # "none" (keep the scanned orientation) | "yaw4" / "yaw8" (tabletop: turns about the world z) |
    # "axis24" (6-DoF: the 24 ways of aligning the object's principal axes with the world's)
    orientations: str = "none"
    # x-y rectangle [xmin, ymin, xmax, ymax] (optionally + [zmin, zmax] of the object's lowest point);
    # None: model.config["workspace"] if present, else the support surfaces' bounds around the objects
    workspace: tuple[float, ...] | None = None
    scorer: str = "auto"  # auto | clip | relations | random
    smoothing: bool = True
    smooth_sigma: float = 0.7
    smooth_size: int = 3
    coarse_to_fine: bool = True
    c2f_stride: int = 0  # coarse stride in grid cells; 0 = choose from the budget
    c2f_modes: int = 6  # modes refined per level
    c2f_fraction: float = 0.04  # aim to score at most this fraction of the dense grid
    render_size: int = 0  # 0 = the scorer's input size (224 for ViT-B/32, 336 for ViT-L/14-336)
    views: tuple[int, ...] = (0,)  # scan camera indices rendered (several = scores averaged)
    show_distractors: bool = False
    use_norm: bool = True
    vis_prior: bool = False
    # what candidates are rendered from: "mesh" (TSDF mesh sampled densely; the most faithful model that
    # needs no training) | "points" (fused coloured points) | "one_view" (first view's points only) |
    # "nerf" (voxel-nerf fields baked to points; trained on first use, ~1 min per object, cached in the scan)
    visual_model: str = "mesh"
    seed: int = 0
    clip_model: str | None = None  # HF name or local folder; None = ViT-L/14-336 on GPU, ViT-B/32 on CPU
    device: str = "auto"
    batch_size: int = 32
    top_k: int = 8
    goal_candidates: int = 32  # best poses listed in result.json for execution to choose a reachable one from
    # physical validity
    voxel_size: float = 0.004  # occupancy lattice for the FFT checks (adapted to divide the grid spacing)
    collision_tolerance: float = 0.002  # allowed penetration (TSDF surfaces are noisy)
    support_gap: float = 0.02  # "supported": something within this distance below the lowest points
    support_band: float = 0.01  # the object's points within this height of its lowest point
    stability_shift: float = 0.01  # still supported when shifted this far in +-x and +-y
    height_clearance: float = 0.003  # lowest height of the grid above the support plane
    # more heights than grid[2] where needed to keep them at most this far apart (0: off). Under support_gap, every
    # floor (a bowl's, a box's) has a height within reach above it, and settle then lowers the goal onto it
    max_height_step: float = 0.016
    settle: bool = True  # lower the chosen pose (within one height step) while it stays valid
    max_voxels: int = 4_000_000  # cap on the background lattice (memory); the voxel grows to fit

    def __post_init__(self) -> None:
        self.grid = tuple(int(g) for g in self.grid)  # type: ignore[assignment]
        self.views = tuple(int(v) for v in self.views)
        if len(self.grid) != 3 or min(self.grid) < 1:
            raise UserError(f"grid must be three sizes >= 1 (x, y, heights), got {self.grid}")
        if self.orientations not in ORIENTATIONS:
            raise UserError(f"orientations must be one of {', '.join(ORIENTATIONS)}, got {self.orientations!r}")
        if self.visual_model not in VISUAL_MODELS:
            raise UserError(f"visual model must be one of {', '.join(VISUAL_MODELS)}, got {self.visual_model!r}")
        if self.workspace is not None and len(self.workspace) not in (4, 6):
            raise UserError("workspace must be [xmin, ymin, xmax, ymax] or [xmin, ymin, xmax, ymax, zmin, zmax]")
        if not self.views:
            raise UserError("at least one camera view must be rendered")
        if self.smooth_size < 1 or self.smooth_size % 2 == 0 or self.smooth_sigma <= 0:
            raise UserError("smoothing kernel size must be odd and >= 1 and sigma > 0")
        if self.render_size and not 16 <= self.render_size <= 2048:
            raise UserError("render size must be between 16 and 2048 pixels")
        if self.batch_size < 1 or self.top_k < 1 or self.goal_candidates < 1:
            raise UserError("batch size, top-k and the number of goal candidates must be >= 1")
        if self.max_height_step < 0:
            raise UserError(f"max_height_step must be >= 0 (0: off), got {self.max_height_step}")

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> ImagineConfig:
        shape, ori = parse_grid(name)
        return cls(grid=shape, orientations=ori or overrides.pop("orientations", "none"), **overrides)

    def replace(self, **changes: Any) -> ImagineConfig:
        return replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return {f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v) for f in fields(self)}


@dataclass
class Timings:
    """Seconds per stage, in the order they ran."""

    stages: dict[str, float] = field(default_factory=dict)

    def add(self, name: str, seconds: float) -> None:
        self.stages[name] = self.stages.get(name, 0.0) + float(seconds)
