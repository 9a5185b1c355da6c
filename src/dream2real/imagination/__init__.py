"""Imagination: SceneModel + TaskSpec -> goal pose.

Candidate poses (grid x orientations) -> physical validity (FFT correlations of occupancy
lattices) -> renders of the relevant objects (batched point splatting) -> scores (``SCORERS``:
clip, relations, random, auto) -> smoothing -> coarse-to-fine search -> best pose, heatmap,
renders. See docs/IMAGINATION.md.
"""

from __future__ import annotations

from dream2real.imagination.config import GRID_PRESETS, ImagineConfig, parse_grid
from dream2real.imagination.output import write_run
from dream2real.imagination.pipeline import ImagineResult, NoValidPoseError, imagine
from dream2real.imagination.scorers import SCORERS

__all__ = ["GRID_PRESETS", "SCORERS", "ImagineConfig", "ImagineResult", "NoValidPoseError", "imagine",
           "parse_grid", "write_run"]
