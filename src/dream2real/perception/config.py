"""Perception configuration and the warnings perception reports."""

from __future__ import annotations

import sys
import warnings
from dataclasses import asdict, dataclass, field
from typing import Any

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
class PerceptionConfig:
    """How a SceneModel is built. Every field is plain data so it can be cached and compared."""

    segmenter: str = "geometric"  # geometric | sam | oracle (privileged)
    labels: str = "auto"  # auto (clip if weights load, else basic) | clip | llm | oracle (privileged) | basic
    voxel_size: float = 0.004  # TSDF voxel (metres); the paper used 0.002
    erode_px: int = 2  # masks are eroded by this many pixels before fusion (at 640 px width; scaled)
    views: int = 0  # use at most this many views (0 = all), spread evenly over the scan
    one_view: bool = False  # D2R-One-View: everything from the first view only
    # segmentation
    min_height: float = 0.004  # points closer than this to a support plane are support (metres)
    min_object_px: int = 80  # segments smaller than this (at 640x480; scaled) are dropped
    max_object_size: float = 0.45  # larger segments are scene structure (shelves, walls), not objects
    colour_split: float = 0.22  # RGB distance (0-1) that, with a crease, separates touching objects
    # association
    assign_dist: float = 0.0  # 3D distance linking a pixel to an object's points (0 = 2.5 voxels, >= 8 mm)
    # labels
    clip_model: str = DEFAULT_CLIP_MODEL  # local folder or hub id (read from the local hub cache only)
    sam_model: str = DEFAULT_SAM_MODEL
    vocabulary: list[str] = field(default_factory=lambda: list(DEFAULT_VOCABULARY))
    colours: list[str] = field(default_factory=lambda: list(DEFAULT_COLOURS))
    materials: list[str] = field(default_factory=lambda: list(DEFAULT_MATERIALS))
    label_views: str = "all"  # all | first (first-view-only labels, the D2R-One-View ablation)
    label_max_views: int = 8
    llm_model: str = ""  # model name for the llm labeler (empty: the client's default)
    device: str = "cpu"

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def cache_key(self) -> dict[str, Any]:
        """The fields that change the built model (device does not)."""
        d = self.to_dict()
        d.pop("device", None)
        return d

    @property
    def assign_distance(self) -> float:
        return self.assign_dist if self.assign_dist > 0 else max(2.5 * self.voxel_size, 0.008)
