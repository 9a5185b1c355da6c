"""Names a user gives to the objects of a perceived scan (``dream2real name``), kept across rebuilds.

Without learned labels perception names objects by how they look ("teal cup with a handle"). A user who
knows the scene can say what they are: ``dream2real name SCAN 3="green mug" 5=bowl``. The names are kept in
``SCAN/names.json`` (the scan's, not a cache's, so rebuilding the scene model keeps them) with each object's
centroid when it was named, and applied to every scene model of the scan when it is loaded or built: to the
object with that id if it is still where it was, else to the object now nearest that place, else reported
as lost. Named objects have ``label_source`` "user" and keep perception's description.
"""

from __future__ import annotations

import json
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from dream2real.errors import UserError

if TYPE_CHECKING:
    from dream2real.perception.model import SceneModel

NAMES_FILE = "names.json"
MATCH_DIST = 0.03  # metres: a rebuilt object this close to where a named one was is that object
MAX_NAME = 60


@dataclass(frozen=True)
class UserName:
    id: int  # the object's id when it was named
    name: str
    centroid: tuple[float, float, float]  # where it was then (the model's frame)


def _clip(text: str, n: int = 40) -> str:
    return text if len(text) <= n else text[: n - 3] + "..."


def check_name(name: str) -> str:
    """The name as it will be stored, or a UserError saying what is wrong with it."""
    clean = " ".join(name.split())
    if not clean:
        raise UserError("a name cannot be empty; to remove a name, give the id alone with --clear ID")
    if len(clean) > MAX_NAME:
        raise UserError(f"name {_clip(clean)!r} is {len(clean)} characters; keep names to {MAX_NAME}")
    if not re.search(r"[A-Za-z]", clean):
        raise UserError(f"name {clean!r} has no letters; say what the object is, e.g. \"green mug\"")
    if not clean.isprintable():
        raise UserError(f"name {_clip(clean)!r} has control characters")
    return clean


def read_names(scan_root: Path) -> list[UserName]:
    """The scan's user names ([] when none were given); a corrupt file is a one-line error."""
    path = Path(scan_root) / NAMES_FILE
    if not path.is_file():
        return []
    try:
        data = json.loads(path.read_text())
        return [UserName(int(e["id"]), check_name(str(e["name"])),
                         tuple(float(c) for c in e["centroid"]))  # type: ignore[arg-type]
                for e in data["names"]]
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
        raise UserError(f"{path} is corrupt ({type(exc).__name__}); fix it or delete it and name the objects "
                        "again with `dream2real name`") from None


def write_names(scan_root: Path, names: list[UserName]) -> None:
    from dream2real.utils.io import replace_file

    path = Path(scan_root) / NAMES_FILE
    if not names:
        path.unlink(missing_ok=True)
        return
    data = {"names": [{"id": n.id, "name": n.name, "centroid": [round(c, 4) for c in n.centroid]}
                      for n in sorted(names, key=lambda n: n.id)]}
    replace_file(path, (json.dumps(data, indent=2) + "\n").encode())


def _perceived(o) -> tuple[str, str, str, float]:
    """The object's name, description, source and confidence as perception gave them (before any user name)."""
    p = o.extra.get("perceived")
    if p:
        return p["name"], p["description"], p["source"], float(p["confidence"])
    return o.name, o.description, o.label_source, float(o.label_confidence)


def apply_names(model: SceneModel, names: list[UserName], warn: bool = True) -> list[str]:
    """Give the model's objects their user names (in memory); returns the names that match no object."""
    objs = [o for o in model.objects if len(o.points)]
    for o in model.objects:  # back to perception's names first, so a name taken back or moved is undone
        if "perceived" in o.extra:
            o.name, o.description, o.label_source, o.label_confidence = _perceived(o)
            del o.extra["perceived"]
    lost, taken = [], set()
    for n in names:
        c = np.asarray(n.centroid)
        same = [o for o in objs if o.id == n.id and np.linalg.norm(o.centroid - c) <= MATCH_DIST]
        if not same:
            near = sorted(objs, key=lambda o: float(np.linalg.norm(o.centroid - c)))
            same = [o for o in near[:1] if np.linalg.norm(o.centroid - c) <= MATCH_DIST]
        if not same or same[0].id in taken:
            lost.append(n.name)
            continue
        o = same[0]
        taken.add(o.id)
        name, desc, source, conf = _perceived(o)
        o.extra["perceived"] = {"name": name, "description": desc, "source": source, "confidence": conf}
        o.name, o.label_source, o.label_confidence = n.name, "user", 1.0
    if lost and warn:
        print(f"warning: {len(lost)} name(s) given with `dream2real name` match no object of this scene model "
              f"(it was rebuilt and they moved): {', '.join(repr(x) for x in lost)}; name them again",
              file=sys.stderr)
    _check_unique(model)
    return lost


def _check_unique(model: SceneModel) -> None:
    seen: dict[str, int] = {}
    for o in model.objects:
        key = o.name.lower()
        if key in seen:
            raise UserError(f"two objects would be called {o.name!r} (ids {seen[key]} and {o.id}); names must be "
                            "unique: name one of them differently")
        seen[key] = o.id


def parse_assignments(items: list[str]) -> dict[int, str]:
    """``["3=green mug", "5=bowl"]`` -> {3: "green mug", 5: "bowl"}."""
    out: dict[int, str] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip().isdigit():
            raise UserError(f"cannot read {_clip(item)!r}: give ID=NAME, e.g. 3=\"green mug\" (ids are shown by "
                            "`dream2real perceive` and in overview.png)")
        oid = int(key)
        if oid in out:
            raise UserError(f"object {oid} is named twice")
        out[oid] = check_name(value)
    return out


def name_objects(scan_root: Path, model: SceneModel, assign: dict[int, str], clear: list[int]) -> list[UserName]:
    """Set (and clear) user names of ``model``'s objects, store them with the scan, and return all of them."""
    ids = {o.id: o for o in model.objects}
    for oid in [*assign, *clear]:
        if oid not in ids:
            have = ", ".join(str(i) for i in sorted(ids)) or "none"
            raise UserError(f"the scene model has no object {oid} (ids: {have}); see overview.png")
    current = {n.id: n for n in read_names(scan_root)}
    for oid in clear:
        current.pop(oid, None)
    for oid, name in assign.items():
        c = ids[oid].centroid
        current[oid] = UserName(oid, name, (float(c[0]), float(c[1]), float(c[2])))
    names = list(current.values())
    apply_names(model, names, warn=False)  # validates uniqueness before anything is written
    write_names(scan_root, names)
    return names
