"""Pairing colour with depth images in a folder, by file name or by sorted order."""

from __future__ import annotations

import re
from pathlib import Path

from dream2real.errors import ScanError, UserError
from dream2real.scan.importers.files import natural_key
from dream2real.scan.importers.options import ImportLog

COLOR_EXTS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")
DEPTH_EXTS = (".png", ".tif", ".tiff", ".npy")

_COLOR_TOKENS = ("colour", "color", "rgb", "image", "img")
_DEPTH_TOKENS = ("depth",)


def _pair_key(stem: str) -> str:
    """'000000-color' -> '000000', 'rgb_0001' -> '0001', 'frame-000000.depth' -> 'frame-000000'.

    A name that is only the kind word ('color', 'rgb', 'image', 'depth') is the empty key: one capture
    saved as color.png + depth.png is a pair.
    """
    key = re.sub(r"(?i)(colour|color|rgb|images?|img|depth)", "", stem)
    return re.sub(r"^[-_.\s]+|[-_.\s]+$", "", key)


def _is_kind(name: str, tokens: tuple[str, ...]) -> bool:
    n = name.lower()
    return any(t in n for t in tokens)


def _images(folder: Path, exts: tuple[str, ...]) -> list[Path]:
    return [p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in exts and not p.name.startswith(".")]


def find_pairs(root: Path, log: ImportLog) -> list[tuple[Path, Path]]:
    """Pair colour with depth images in ``root``.

    Accepted layouts: ``color/`` (or colour, rgb, image(s)) + ``depth/``
    sub-folders; or files named ``*-color.*`` / ``*-depth.*`` (or rgb_*,
    depth_*, ...) side by side. Files pair by name with the colour/depth word
    removed; sub-folders whose names do not match pair by sorted order when
    their counts agree.
    """
    subdirs = [p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")]
    depth_dirs = [p for p in subdirs if _is_kind(p.name, _DEPTH_TOKENS)]
    color_dirs = [p for p in subdirs if _is_kind(p.name, _COLOR_TOKENS) and p not in depth_dirs]
    if depth_dirs and color_dirs:
        if len(depth_dirs) > 1 or len(color_dirs) > 1:
            names = ", ".join(sorted(p.name for p in depth_dirs + color_dirs))
            raise UserError(f"{root}: several colour/depth sub-folders ({names}); point SRC at a folder with "
                            "one colour and one depth folder")
        colors, depths = _images(color_dirs[0], COLOR_EXTS), _images(depth_dirs[0], DEPTH_EXTS)
        where = f"{color_dirs[0]} and {depth_dirs[0]}"
        return _pair(colors, depths, where, log, allow_order=True)
    files = _images(root, COLOR_EXTS + DEPTH_EXTS)
    depths = [p for p in files if _is_kind(p.stem, _DEPTH_TOKENS) and p.suffix.lower() in DEPTH_EXTS]
    colors = [p for p in files if p not in depths and _is_kind(p.stem, _COLOR_TOKENS)
              and p.suffix.lower() in COLOR_EXTS]
    if not depths or not colors:
        raise ScanError(f"{root}: found no colour + depth images (expected color/ + depth/ folders, or files "
                        f"named like 000000-color.png and 000000-depth.png)")
    return _pair(colors, depths, str(root), log, allow_order=False)


def _pair(colors: list[Path], depths: list[Path], where: str, log: ImportLog,
          allow_order: bool) -> list[tuple[Path, Path]]:
    if not colors or not depths:
        raise ScanError(f"{where}: {len(colors)} colour and {len(depths)} depth images; need both")
    cmap: dict[str, Path] = {}
    dmap: dict[str, Path] = {}
    for m, files in ((cmap, colors), (dmap, depths)):
        for p in files:
            k = _pair_key(p.stem)
            if k in m:
                frame = f"frame {k!r}" if k else "the one unnumbered frame"
                raise ScanError(f"{where}: {m[k].name} and {p.name} are both {frame}; keep one")
            m[k] = p
    if set(cmap) == set(dmap):
        keys = sorted(cmap, key=natural_key)
        return [(cmap[k], dmap[k]) for k in keys]
    if allow_order and len(colors) == len(depths) and not set(cmap) & set(dmap):
        log.warn(f"{where}: file names do not match; paired colour and depth images by sorted order")
        return list(zip(sorted(colors, key=lambda p: natural_key(p.name)),
                        sorted(depths, key=lambda p: natural_key(p.name)), strict=True))
    lone_c = sorted(set(cmap) - set(dmap), key=natural_key)
    lone_d = sorted(set(dmap) - set(cmap), key=natural_key)
    seen = f"colour: {_names(colors)}; depth: {_names(depths)}"
    if lone_c:
        raise ScanError(f"colour image {cmap[lone_c[0]].name} in {where} has no depth image of the same name "
                        f"with 'depth' for the colour word (saw {seen})")
    raise ScanError(f"depth image {dmap[lone_d[0]].name} in {where} has no colour image of the same name "
                    f"with a colour word for 'depth' (saw {seen})")


def _names(files: list[Path], most: int = 6) -> str:
    names = sorted((p.name for p in files), key=natural_key)
    return ", ".join(names[:most]) + (f" and {len(names) - most} more" if len(names) > most else "")
