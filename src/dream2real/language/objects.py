"""The scene's objects as the language stage sees them: id, name, description, rough geometry.

The perception stage writes ``SCAN/scene_model/objects.json``; this module only
reads it, so the language stage never depends on perception's internals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dream2real.errors import UserError
from dream2real.utils.io import read_json


@dataclass(frozen=True)
class ObjectInfo:
    id: int
    name: str
    description: str
    centroid: tuple[float, float, float] | None = None  # world frame, metres
    size: tuple[float, float, float] | None = None  # axis-aligned extent, metres
    # surfaces it offers to stand on, lowest first: (height, covered by a higher one (a shelf board, not the
    # top), x-y bounds (xmin, ymin, xmax, ymax))
    levels: tuple[tuple[float, bool, tuple[float, float, float, float]], ...] = ()
    base: float | None = None  # world z of its lowest point (the solid's, unseen underside included)
    # what perception measured (perception/describe.py), for grounding nouns through the lexicon when the name
    # is only a description; label_source "basic" says the name is one
    shape: str | None = None
    colours: tuple[str, ...] = ()
    extent: float | None = None  # largest extent, metres
    label_source: str = ""
    # the levels of the whole piece of furniture those levels belong to, where it has more (a piece of a
    # shelf named as "the shelf"); same form
    furniture_levels: tuple[tuple[float, bool, tuple[float, float, float, float]], ...] = ()
    # extents along its principal axes, largest first (metres): its size whichever way it lies
    dims: tuple[float, float, float] | None = None

    @property
    def described(self) -> bool:
        """The name says how the object looks, not what it is (weight-free labels): nouns go through the
        lexicon."""
        return self.label_source == "basic" and self.shape is not None

    @property
    def bottom(self) -> float | None:
        if self.base is not None:
            return self.base
        return None if self.centroid is None or self.size is None else self.centroid[2] - self.size[2] / 2

    def to_dict(self) -> dict[str, Any]:
        return {"id": self.id, "name": self.name, "description": self.description,
                "centroid": list(self.centroid) if self.centroid is not None else None,
                "size": list(self.size) if self.size is not None else None,
                "levels": [{"z": z, "covered": c, "bounds": list(b)} for z, c, b in self.levels], "base": self.base,
                **({"furniture_levels": [{"z": z, "covered": c, "bounds": list(b)}
                                         for z, c, b in self.furniture_levels]} if self.furniture_levels else {}),
                **({"shape": self.shape, "colours": list(self.colours), "extent": self.extent}
                   if self.shape is not None else {}),
                **({"dims": list(self.dims)} if self.dims is not None else {}),
                **({"label_source": self.label_source} if self.label_source else {})}


def _vec3(value: Any, what: str) -> tuple[float, float, float] | None:
    if value is None:
        return None
    try:
        vec = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise UserError(f"{what} must be a list of 3 numbers, got {value!r}") from None
    if len(vec) != 3 or not all(math.isfinite(v) for v in vec):
        raise UserError(f"{what} must be a list of 3 finite numbers, got {value!r}")
    return vec  # type: ignore[return-value]


def _float(value: Any, what: str) -> float | None:
    if value is None:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise UserError(f"{what} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise UserError(f"{what} must be finite, got {value!r}")
    return v


def _levels(value: Any, at: str) -> tuple[tuple[float, bool, tuple[float, float, float, float]], ...]:
    if not value:
        return ()
    try:
        out = tuple((float(v["z"]), bool(v.get("covered", False)),
                     tuple(float(b) for b in (v.get("bounds") or (-1e9, -1e9, 1e9, 1e9))))
                    for v in value)
    except (TypeError, KeyError, ValueError):
        raise UserError(f'{at}: "levels" must be a list of {{"z": height, "covered": bool}}') from None
    return tuple(sorted(out))


def objects_from_data(data: Any, where: str = "objects") -> list[ObjectInfo]:
    """Validate a decoded ``objects.json`` (a list, or ``{"objects": [...]}``)."""
    if isinstance(data, dict) and "objects" in data:
        data = data["objects"]
    if not isinstance(data, list):
        raise UserError(f"{where} must be a JSON list of objects (or {{\"objects\": [...]}})")
    if not data:
        raise UserError(f"{where} lists no objects; the scene model found nothing to rearrange")
    out: list[ObjectInfo] = []
    seen: set[int] = set()
    for i, entry in enumerate(data):
        at = f"{where}: object {i + 1}"
        if not isinstance(entry, dict):
            raise UserError(f"{at} is not a JSON object")
        raw_id, name = entry.get("id"), entry.get("name")
        if isinstance(raw_id, bool) or not isinstance(raw_id, (int, str)) or not str(raw_id).lstrip("-").isdigit():
            raise UserError(f"{at} needs an integer \"id\" (got {raw_id!r})")
        obj_id = int(raw_id)
        if obj_id in seen:
            raise UserError(f"{at}: id {obj_id} is used twice; ids must be unique")
        seen.add(obj_id)
        if not isinstance(name, str) or not name.strip():
            raise UserError(f"{at} needs a non-empty \"name\"")
        desc = entry.get("description") or ""
        if not isinstance(desc, str):
            raise UserError(f"{at}: \"description\" must be a string")
        shape, colours = entry.get("shape"), entry.get("colours") or []
        if shape is not None and not isinstance(shape, str):
            raise UserError(f"{at}: \"shape\" must be a string")
        if not isinstance(colours, list) or not all(isinstance(c, str) for c in colours):
            raise UserError(f"{at}: \"colours\" must be a list of colour words")
        source = entry.get("label_source") or ""
        out.append(ObjectInfo(obj_id, name.strip(), desc.strip() or name.strip(),
                              _vec3(entry.get("centroid"), f"{at} centroid"),
                              _vec3(entry.get("size"), f"{at} size"), _levels(entry.get("levels"), at),
                              _float(entry.get("base"), f"{at} base"), shape, tuple(colours),
                              _float(entry.get("extent"), f"{at} extent"), str(source),
                              _levels(entry.get("furniture_levels"), at), _vec3(entry.get("dims"), f"{at} dims")))
    names = [o.name.lower() for o in out]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise UserError(f"{where}: object names must be unique (repeated: {', '.join(dupes)}); "
                        "number repeats, e.g. \"red ball 2\"")
    return out


def load_objects(path: str | Path) -> list[ObjectInfo]:
    """Read an ``objects.json``; a missing or corrupt file raises a one-line UserError."""
    path = Path(path)
    return objects_from_data(read_json(path, "object list"), str(path))
