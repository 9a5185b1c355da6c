"""Path and text-file helpers shared by the importers: checks, reading numbers, frame selection."""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dream2real.errors import ScanError, UserError
from dream2real.scan.importers.options import ImportConfig
from dream2real.utils.io import check_output_dir


def require_dir(src: Path, what: str) -> Path:
    src = Path(src)
    if not src.exists():
        raise UserError(f"{what} {src} does not exist")
    if not src.is_dir():
        raise UserError(f"{what} {src} is not a folder")
    return src


def require_file(path: Path, what: str) -> Path:
    path = Path(path)
    if not path.is_file():
        raise ScanError(f"missing {what}: {path}")
    return path


def begin(out: Path, cfg: ImportConfig) -> None:
    """Checks every importer makes before reading anything: fail fast on a bad --out."""
    check_output_dir(Path(out), cfg.overwrite)


def natural_key(s: str) -> list[Any]:
    """Sort key that orders 'frame-9' before 'frame-10'."""
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", s)]


def select(items: Sequence[Any], cfg: ImportConfig, what: str) -> list[Any]:
    """Apply --start, --stride and --max-frames."""
    picked = list(items[cfg.start::cfg.stride])
    if cfg.max_frames is not None:
        picked = picked[: cfg.max_frames]
    if not picked:
        raise UserError(f"--start {cfg.start} is past the last of the {len(items)} frames in {what}")
    return picked


def read_text(path: Path, what: str) -> str:
    require_file(path, what)
    try:
        return path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ScanError(f"cannot read {what} {path}: {exc}") from None


def read_numbers(path: Path, what: str) -> np.ndarray:
    """All numbers of a whitespace / comma separated text file, as a flat array."""
    text = read_text(path, what)
    toks = [t for t in re.split(r"[\s,;\[\]]+", text) if t]
    try:
        return np.array([float(t) for t in toks], dtype=np.float64)
    except ValueError as exc:
        raise ScanError(f"{what} {path} is not a list of numbers ({exc})") from None
