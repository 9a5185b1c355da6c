"""Imagination: SceneModel + TaskSpec -> goal pose.

Candidate poses (grid x orientations) -> physical validity (FFT correlations of occupancy
lattices) -> renders of the relevant objects (batched point splatting) -> scores (``SCORERS``:
clip, relations, random, auto) -> smoothing -> coarse-to-fine search -> best pose, heatmap,
renders. See docs/IMAGINATION.md.
"""

from __future__ import annotations

import importlib
from typing import Any

from dream2real.imagination.config import GRID_PRESETS, ImagineConfig, parse_grid

# the rest loads on first use (torch, scipy): the config tree imports ImagineConfig for every command's --help
_LAZY = {"write_run": "output", "ImagineResult": "pipeline", "NoValidPoseError": "pipeline", "imagine": "pipeline",
         "SCORERS": "scorers"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["GRID_PRESETS", "SCORERS", "ImagineConfig", "ImagineResult", "NoValidPoseError", "imagine",
           "parse_grid", "write_run"]
