"""Perception configuration and the warnings perception reports."""

from __future__ import annotations

import sys
import warnings
from dataclasses import dataclass
from typing import Any

from dream2real.errors import UserError
from dream2real.utils import config as config_tree
from dream2real.utils.config import opt, sub

DEFAULT_CLIP_MODEL = "openai/clip-vit-base-patch32"
DEFAULT_SAM_MODEL = "facebook/sam-vit-base"

# Everyday tabletop object names the clip labeler chooses from (configurable).
DEFAULT_VOCABULARY: tuple[str, ...] = (
    "apple", "orange", "banana", "lemon", "pear", "bowl", "plate", "mug", "cup", "glass", "bottle",
    "can", "box", "cookie box", "cereal box", "metal box", "basket", "wicker basket", "book", "plant",
    "potted plant", "toy duck", "rubber duck", "toy brick", "block", "ball", "pool ball", "sponge",
    "jar", "drill", "mustard bottle", "tin", "spoon", "fork", "knife", "scissors", "tray", "shoe",
    "phone", "remote control", "teddy bear", "vase", "pan", "pot", "kettle", "toy",
)
DEFAULT_COLOURS: tuple[str, ...] = (
    "red", "orange", "yellow", "green", "teal", "blue", "purple", "pink", "brown", "black", "white", "grey",
)
DEFAULT_MATERIALS: tuple[str, ...] = ("metal", "wicker", "wooden", "plastic", "glass", "ceramic", "cardboard",
                                      "rubber")


class PerceptionWarning(UserWarning):
    """Something in the scan is doubtful but perception could go on (holes, border cuts, bad poses)."""


def warn(msg: str, notes: list[str] | None = None) -> None:
    """Report a doubtful input: a Python warning (tests can catch it) and a line on stderr."""
    if notes is not None:
        notes.append(msg)
    warnings.warn(msg, PerceptionWarning, stacklevel=2)
    print(f"warning: {msg}", file=sys.stderr)


@dataclass
class ClipLabelsConfig:
    """The CLIP labeller: vocabularies it chooses names, colours and materials from."""

    model: str = opt(DEFAULT_CLIP_MODEL, "CLIP model folder or hub id for labels (read from the local cache only)",
                     flag="--label-clip-model")
    vocabulary: list[str] = opt(help="object names to choose from", factory=lambda: list(DEFAULT_VOCABULARY))
    colours: list[str] = opt(help="colour words to choose from", factory=lambda: list(DEFAULT_COLOURS))
    materials: list[str] = opt(help="material words to choose from", factory=lambda: list(DEFAULT_MATERIALS))
    views: str = opt("all", "all | first (first-view-only labels, the D2R-One-View ablation)")
    max_views: int = opt(8, "views cropped per object")


@dataclass
class SamConfig:
    model: str = opt(DEFAULT_SAM_MODEL, "Segment Anything model folder or hub id", flag="--sam-model")


@dataclass
class LlmLabelsConfig:
    model: str = opt("", "model name for the llm labeller (empty: the client's default)")


@dataclass
class PerceptionConfig:
    """How a SceneModel is built. Every field is plain data so it can be cached and compared."""

    segmenter: str = opt("geometric", "first-view segmentation: geometric (no weights) | sam | oracle (privileged)",
                         flag="--segmenter")
    labels: str = opt("auto", "object names: auto (clip if its weights load, else basic) | clip | llm | basic | "
                              "oracle (privileged: simulated scans only)", flag="--labels")
    voxel_size: float = opt(0.004, "TSDF voxel in metres (the paper used 0.002)", flag="--voxel-size")
    erode_px: int = opt(2, "masks are eroded by this many pixels before fusion (at 640 px width; scaled)")
    views: int = opt(0, "use at most this many views (0: all), spread evenly over the scan", flag="--max-views")
    one_view: bool = opt(False, "D2R-One-View: perceive from the first view only", flag="--one-view")
    # segmentation
    # 1.2 mm: cutlery lying flat stands 3-4 mm (2.5 x this) above the table; on a noisy sensor the measured
    # noise (3 sigma, growing with range) sets the threshold instead
    min_height: float = opt(0.0012, "points closer than this to a support plane are support (metres), at least")
    min_object_px: int = opt(80, "segments smaller than this (at 640x480; scaled) are dropped")
    max_object_size: float = opt(0.45, "larger segments are scene structure (shelves, walls), not objects")
    colour_split: float = opt(0.22, "RGB distance (0-1) that, with a crease, separates touching objects")
    # association
    assign_dist: float = opt(0.0, "3D distance linking a pixel to an object's points (0: 2.5 voxels, >= 8 mm)")
    device: str = opt("cpu", "torch device of the learned back-ends")
    clip: ClipLabelsConfig = sub(ClipLabelsConfig)
    sam: SamConfig = sub(SamConfig)
    llm: LlmLabelsConfig = sub(LlmLabelsConfig)

    def __post_init__(self) -> None:
        if not 0 < self.voxel_size <= 0.05:
            raise UserError(f"perception voxel size must be in (0, 0.05] metres, e.g. 0.004; got {self.voxel_size}")
        if self.views < 0:
            raise UserError(f"perception views must be >= 0 (0: all), got {self.views}")

    def to_dict(self) -> dict[str, Any]:
        return config_tree.to_dict(self)

    def cache_key(self) -> dict[str, Any]:
        """The fields that change the built model (device does not)."""
        d = self.to_dict()
        d.pop("device", None)
        return d

    def describe_changes(self, other: PerceptionConfig) -> str:
        """``key=value`` for each option of ``self`` that differs from ``other`` (for messages)."""
        mine, theirs = config_tree.flatten(self), config_tree.flatten(other)
        diff = [f"{k}={mine[k]}" for k in mine if k != "device" and mine[k] != theirs.get(k)]
        return ", ".join(diff) or "the same options"

    @property
    def assign_distance(self) -> float:
        return self.assign_dist if self.assign_dist > 0 else max(2.5 * self.voxel_size, 0.008)
