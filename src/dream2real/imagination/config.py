"""Typed configuration of the imagination stage and the paper's grid presets."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

from dream2real.errors import UserError
from dream2real.utils import config as config_tree
from dream2real.utils.config import opt, sub

ORIENTATIONS = ("auto", "none", "yaw4", "yaw8", "axis24")
VISUAL_MODELS = ("mesh", "points", "one_view", "nerf")  # see dream2real.visual.points


@dataclass(frozen=True)
class GridPreset:
    shape: tuple[int, int, int]  # positions along world x, y and heights
    orientations: str
    note: str = ""


# The paper's grids. Shelf: 60 positions along the shelf's length (world y in our shelf scene),
# 16 along its depth (world x), 36 heights, times the 24 axis-aligned orientations = 829,440 poses.
GRID_PRESETS: dict[str, GridPreset] = {
    "default": GridPreset((60, 60, 5), "auto", "a quick tabletop grid: 8 yaws, or the rotations the goal asks for"),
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
class ClipScorerConfig:
    """The CLIP scorer's own options (the paper's scorer; see docs/IMAGINATION.md)."""

    model: str | None = opt(None, "CLIP name or local folder (default ViT-L/14-336 on a GPU, ViT-B/32 on a CPU)",
                            flag="--clip-model")
    batch_size: int = opt(32, "renders per forward pass", flag="--batch-size")
    device: str = opt("auto", "torch device: auto | cpu | cuda | cuda:N", flag="--device")
    # reduced precision where the ranking of the scores holds (benchmarks/clip_path_bench.py --precision measures
    # it): int8 quantises the linear layers' weights (CPU, about 1.5x the renders per second of fp32 on 2 cores);
    # fp16 / bf16 halve the weights on a GPU
    precision: str = opt("fp32", "fp32 | int8 (CPU) | fp16 | bf16 (GPU)", flag="--clip-precision",
                         choices=("fp32", "int8", "fp16", "bf16"))

    def __post_init__(self) -> None:
        if self.batch_size < 1:
            raise UserError(f"the CLIP batch size must be >= 1, got {self.batch_size}")
        if self.precision not in ("fp32", "int8", "fp16", "bf16"):
            raise UserError(f"unknown CLIP precision {self.precision!r}; choose fp32, int8, fp16 or bf16")


@dataclass
class RenderConfig:
    """How candidate arrangements are rendered for an image scorer."""

    size: int = opt(0, "render size in pixels (0: the scorer's input size, 224 for ViT-B/32, 336 for ViT-L/14-336)",
                    flag="--render-size")
    views: tuple[int, ...] = opt((0,), "scan camera indices rendered (several: scores averaged)", flag="--views",
                                 metavar="I[,J...]")
    # "mesh" (TSDF mesh sampled densely; the most faithful model that needs no training) | "points" (fused
    # coloured points) | "one_view" (first view's points only: D2R-One-View) | "nerf" (voxel-nerf fields baked to
    # points; trained on first use, ~1 min per object, cached in the scan)
    visual_model: str = opt("mesh", "what candidates are rendered from", flag="--visual-model",
                            choices=VISUAL_MODELS)
    show_distractors: bool = opt(False, "D2R-Distract ablation: distractors are shown", flag="--show-distractors")

    def __post_init__(self) -> None:
        self.views = tuple(int(v) for v in self.views)
        if not self.views:
            raise UserError("at least one camera view must be rendered")
        if self.visual_model not in VISUAL_MODELS:
            raise UserError(f"visual model must be one of {', '.join(VISUAL_MODELS)}, got {self.visual_model!r}")
        if self.size and not 16 <= self.size <= 2048:
            raise UserError("render size must be between 16 and 2048 pixels")


@dataclass
class SearchConfig:
    """Which candidates are scored (coarse-to-fine) and how the score grid is smoothed."""

    coarse_to_fine: bool = opt(True, "coarse-to-fine search; --dense scores every valid pose", flag="--dense",
                               sets=False)
    stride: int = opt(0, "coarse stride in grid cells (0: chosen from the budget)")
    modes: int = opt(6, "modes refined per level")
    fraction: float = opt(0.04, "aim to score at most this fraction of the dense grid")
    # an image scorer pays a render and a network pass per pose (about 23 a second for ViT-B/32 on a 2-core CPU):
    # its search scores at most about this many poses (orientations taken together at the coarse level)
    image_budget: int = opt(900, "most poses an image scorer (clip) scores (0: the fraction rule of the "
                                 "offline scorers)")
    smoothing: bool = opt(True, "D2R-No-Smooth ablation: the score grid is not smoothed", flag="--no-smooth")
    smooth_sigma: float = opt(0.7, "Gaussian sigma in grid cells (the paper's 3x3, 0.7)")
    smooth_size: int = opt(3, "smoothing kernel size in grid cells (odd)")
    # a geometric scorer can score any position: the best grid pose is moved to the best valid one within
    # half a grid cell (a 1 cm grid otherwise leaves up to 7 mm of error where a goal is precise)
    refine: int = opt(9, "sub-cell positions tried per axis around the best pose (0 or 1: off)")

    def __post_init__(self) -> None:
        if self.smooth_size < 1 or self.smooth_size % 2 == 0 or self.smooth_sigma <= 0:
            raise UserError("smoothing kernel size must be odd and >= 1 and sigma > 0")
        if self.stride < 0 or self.modes < 1 or not 0 < self.fraction <= 1:
            raise UserError("search stride must be >= 0, modes >= 1 and fraction in (0, 1]")
        if self.image_budget < 0 or 0 < self.image_budget < 64:
            raise UserError(f"the image scorer's search budget must be 0 (off) or at least 64 poses, "
                            f"not {self.image_budget}")


@dataclass
class ValidityConfig:
    """Physical validity of a pose: no collision, supported, stable (the paper's three checks)."""

    voxel_size: float = opt(0.004, "occupancy lattice of the FFT checks, metres (adapted to divide the grid spacing)")
    collision_tolerance: float = opt(0.002, "allowed penetration, metres (TSDF surfaces are noisy)")
    support_gap: float = opt(0.02, "supported: something within this distance below the lowest points, metres")
    support_band: float = opt(0.01, "the object's points within this height of its lowest point, metres")
    stability_shift: float = opt(0.01, "still supported when shifted this far in +-x and +-y, metres")
    height_clearance: float = opt(0.003, "lowest height of the grid above the support plane, metres")
    # more heights than grid[2] where needed to keep them at most this far apart (0: off). Under support_gap, every
    # floor (a bowl's, a box's) has a height within reach above it, and settle then lowers the goal onto it
    max_height_step: float = opt(0.016, "largest gap between grid heights, metres (0: off)")
    settle: bool = opt(True, "lower the chosen pose (within one height step) while it stays valid")
    balance: bool = opt(True, "goals whose centre of mass is not over what they rest on are passed over (they would "
                              "tip over when let go)")
    max_voxels: int = opt(4_000_000, "cap on the background lattice (memory); the voxel grows to fit")

    def __post_init__(self) -> None:
        if self.max_height_step < 0:
            raise UserError(f"max_height_step must be >= 0 (0: off), got {self.max_height_step}")
        if self.voxel_size <= 0 or self.max_voxels < 1:
            raise UserError("the validity voxel size must be > 0 and max_voxels >= 1")


@dataclass
class ImagineConfig:
    """Everything that chooses how goal poses are imagined and scored, as a tree of small sections.

    Ablations of the paper: ``scorer="random"`` (Physics-Only), ``render.show_distractors`` (D2R-Distract),
    ``use_norm=False`` (D2R-No-Norm), ``vis_prior`` (D2R-Vis-Prior), ``render.visual_model="one_view"``
    (D2R-One-View), ``search.smoothing=False`` (D2R-No-Smooth).
    """

    grid: tuple[int, int, int] = opt((60, 60, 5), "positions along x, y and heights")
    # "auto" (from the TaskSpec: the rotations that achieve the orientation it asks for, else 8 yaws) |
    # "none" (keep the scanned orientation) | "yaw4" / "yaw8" (tabletop: turns about the world z) |
    # "axis24" (6-DoF: the 24 ways of aligning the object's principal axes with the world's)
    orientations: str = opt("auto", "candidate orientations", flag="--orientations", choices=ORIENTATIONS)
    # x-y rectangle [xmin, ymin, xmax, ymax] (optionally + [zmin, zmax] of the object's lowest point);
    # None: model.config["workspace"] if present, else the support surfaces' bounds around the objects
    workspace: tuple[float, ...] | None = opt(None, "candidate region xmin,ymin,xmax,ymax[,zmin,zmax] (default: the "
                                                    "support surfaces around the objects)", flag="--workspace",
                                              metavar="XMIN,YMIN,XMAX,YMAX[,ZMIN,ZMAX]")
    scorer: str = opt("auto", "auto | clip | relations | random", flag="--scorer")
    use_norm: bool = opt(True, "D2R-No-Norm ablation: no normalising caption", flag="--no-norm")
    vis_prior: bool = opt(False, "D2R-Vis-Prior ablation: the normalising caption is the goal", flag="--vis-prior")
    seed: int = opt(0, "random seed (the random scorer, tie breaks)", flag="--seed")
    top_k: int = opt(8, "best poses shown in topk.png", flag="--top-k")
    goal_candidates: int = opt(32, "best poses listed in result.json for execution to choose a reachable one from")
    clip: ClipScorerConfig = sub(ClipScorerConfig)
    render: RenderConfig = sub(RenderConfig)
    search: SearchConfig = sub(SearchConfig)
    validity: ValidityConfig = sub(ValidityConfig)

    def __post_init__(self) -> None:
        self.grid = tuple(int(g) for g in self.grid)  # type: ignore[assignment]
        if len(self.grid) != 3 or min(self.grid) < 1:
            raise UserError(f"grid must be three sizes >= 1 (x, y, heights), got {self.grid}")
        if self.orientations not in ORIENTATIONS:
            raise UserError(f"orientations must be one of {', '.join(ORIENTATIONS)}, got {self.orientations!r}")
        if self.workspace is not None:
            self.workspace = tuple(float(v) for v in self.workspace)
            if len(self.workspace) not in (4, 6):
                raise UserError("workspace must be [xmin, ymin, xmax, ymax] or [xmin, ymin, xmax, ymax, zmin, zmax]")
        if self.top_k < 1 or self.goal_candidates < 1:
            raise UserError("top-k and the number of goal candidates must be >= 1")

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> ImagineConfig:
        """A grid preset with dotted-path overrides (``{"render.show_distractors": True}``)."""
        shape, ori = parse_grid(name)
        ori = ori or overrides.pop("orientations", "auto")
        return config_tree.apply(cls(grid=shape, orientations=ori), overrides)

    def replace(self, **changes: Any) -> ImagineConfig:
        """A copy with dotted-path changes: ``cfg.replace(scorer="random", **{"search.smoothing": False})``."""
        return config_tree.apply(self, changes)

    def to_dict(self) -> dict[str, Any]:
        return config_tree.to_dict(self)


@dataclass
class Timings:
    """Seconds per stage, in the order they ran."""

    stages: dict[str, float] = field(default_factory=dict)

    def add(self, name: str, seconds: float) -> None:
        self.stages[name] = self.stages.get(name, 0.0) + float(seconds)
