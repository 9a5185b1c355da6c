"""Scene definitions as data: typed specs parsed from YAML or JSON files.

A scene file lists the objects on the table (procedural shape, pose, name,
description) and how to scan it. The benchmark scenes live in
``dream2real/sim/scenes/*.yaml``; users can pass a path to their own file.
"""

from __future__ import annotations

import copy
import json
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from dream2real.errors import SceneError


@dataclass
class ScanSpec:
    """Hemispherical scanning trajectory around ``center`` (world frame, metres / degrees)."""

    center: tuple[float, float, float] = (0.0, 0.0, 0.05)
    radius: float = 0.55
    first_view: str = "top"  # "top": straight down; "front": from the robot's side, low elevation
    first_elevation_deg: float = 90.0
    elevations_deg: tuple[float, ...] = (70.0, 55.0, 40.0)
    azimuth_center_deg: float = 180.0  # the robot stands at -x, so 180 deg faces it
    azimuth_span_deg: float = 160.0


@dataclass
class ObjectSpec:
    name: str
    description: str
    shape: dict[str, Any]
    position: tuple[float, ...]  # (x, y) resting on ``support_z``, or (x, y, z) explicit
    orientation_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)  # roll, pitch, yaw (xyz, extrinsic)
    support_z: float = 0.0
    fixed: bool = False  # static body (receptacles, furniture)
    mass: float = 0.1
    group: str | None = None  # objects in a group are shuffled rigidly together
    shuffle: str = "position"  # none | position | pose (position + yaw about the vertical)
    tags: tuple[str, ...] = ()


@dataclass
class SceneSpec:
    name: str
    description: str
    objects: list[ObjectSpec]
    scan: ScanSpec = field(default_factory=ScanSpec)
    # x-y rectangle [xmin, ymin, xmax, ymax] where shuffled objects may be placed
    workspace: tuple[float, float, float, float] = (-0.25, -0.3, 0.25, 0.3)
    source: str = ""

    def object(self, name: str) -> ObjectSpec:
        for o in self.objects:
            if o.name == name:
                return o
        raise SceneError(f"scene {self.name!r} has no object {name!r}; objects: "
                         + ", ".join(o.name for o in self.objects))

    def copy(self) -> SceneSpec:
        return copy.deepcopy(self)


_OBJECT_KEYS = {f for f in ObjectSpec.__dataclass_fields__} | {"orientation"}
_SCENE_KEYS = {"name", "description", "objects", "scan", "workspace"}


def _vec(value: Any, n: tuple[int, ...], where: str) -> tuple[float, ...]:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise SceneError(f"{where} must be a list of numbers, got {value!r}") from None
    if arr.size not in n or not np.all(np.isfinite(arr)):
        raise SceneError(f"{where} must have {' or '.join(map(str, n))} finite numbers, got {value!r}")
    return tuple(float(x) for x in arr)


def parse_scene(data: Any, source: str = "<dict>") -> SceneSpec:
    """Validate a scene mapping; raise SceneError naming the file and the bad key."""
    from dream2real.sim.assets import GENERATORS

    if not isinstance(data, dict):
        raise SceneError(f"{source}: a scene file must be a mapping with 'name' and 'objects'")
    unknown = set(data) - _SCENE_KEYS
    if unknown:
        raise SceneError(f"{source}: unknown key(s) {sorted(unknown)}; allowed: {sorted(_SCENE_KEYS)}")
    if not isinstance(data.get("objects"), list) or not data["objects"]:
        raise SceneError(f"{source}: 'objects' must be a non-empty list")
    objects: list[ObjectSpec] = []
    for i, od in enumerate(data["objects"]):
        where = f"{source}: objects[{i}]"
        if not isinstance(od, dict):
            raise SceneError(f"{where} must be a mapping")
        bad = set(od) - _OBJECT_KEYS
        if bad:
            raise SceneError(f"{where}: unknown key(s) {sorted(bad)}")
        for key in ("name", "description", "shape", "position"):
            if key not in od:
                raise SceneError(f"{where}: missing {key!r}")
        shape = od["shape"]
        if not isinstance(shape, dict) or shape.get("type") not in GENERATORS:
            raise SceneError(f"{where} ({od['name']}): shape needs a 'type' out of {', '.join(sorted(GENERATORS))}")
        shuffle = od.get("shuffle", "position")
        if shuffle not in ("none", "position", "pose"):
            raise SceneError(f"{where}: shuffle must be none, position or pose")
        objects.append(ObjectSpec(
            name=str(od["name"]), description=str(od["description"]), shape=dict(shape),
            position=_vec(od["position"], (2, 3), f"{where}.position"),
            orientation_deg=_vec(od.get("orientation", od.get("orientation_deg", [0, 0, 0])), (3,),
                                 f"{where}.orientation"),
            support_z=float(od.get("support_z", 0.0)), fixed=bool(od.get("fixed", False)),
            mass=float(od.get("mass", 0.1)), group=od.get("group"), shuffle=shuffle,
            tags=tuple(od.get("tags", ())),
        ))
    names = [o.name for o in objects]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise SceneError(f"{source}: object names must be unique; repeated: {', '.join(dupes)}")
    scan = ScanSpec()
    if "scan" in data:
        sd = data["scan"]
        if not isinstance(sd, dict):
            raise SceneError(f"{source}: 'scan' must be a mapping")
        bad = set(sd) - set(ScanSpec.__dataclass_fields__)
        if bad:
            raise SceneError(f"{source}: unknown scan key(s) {sorted(bad)}")
        kw: dict[str, Any] = dict(sd)
        if "center" in kw:
            kw["center"] = _vec(kw["center"], (3,), f"{source}: scan.center")
        if "elevations_deg" in kw:
            kw["elevations_deg"] = tuple(float(e) for e in kw["elevations_deg"])
        if kw.get("first_view", "top") not in ("top", "front"):
            raise SceneError(f"{source}: scan.first_view must be 'top' or 'front'")
        scan = ScanSpec(**kw)
    workspace = _vec(data.get("workspace", [-0.25, -0.3, 0.25, 0.3]), (4,), f"{source}: workspace")
    return SceneSpec(str(data.get("name", Path(source).stem)), str(data.get("description", "")), objects, scan,
                     workspace, source)


def builtin_scenes() -> list[str]:
    files = resources.files("dream2real.sim").joinpath("scenes")
    return sorted(p.name[:-5] for p in files.iterdir() if p.name.endswith(".yaml"))


def load_scene(name_or_path: str | Path) -> SceneSpec:
    """Load a built-in scene by name, or a scene file by path (.yaml, .yml or .json)."""
    text, source = None, str(name_or_path)
    if str(name_or_path) in builtin_scenes():
        res = resources.files("dream2real.sim").joinpath("scenes").joinpath(f"{name_or_path}.yaml")
        text, source = res.read_text(), f"{name_or_path}.yaml"
    else:
        path = Path(name_or_path)
        if not path.is_file():
            if path.suffix or "/" in str(name_or_path):
                raise SceneError(f"scene file {path} not found")
            raise SceneError(f"unknown scene {str(name_or_path)!r}; built-in scenes: {', '.join(builtin_scenes())}"
                             " (or give the path of a .yaml/.json scene file)")
        try:
            text = path.read_text()
        except (OSError, UnicodeDecodeError) as exc:
            raise SceneError(f"cannot read scene file {path}: {exc}") from None
    try:
        data = json.loads(text) if source.endswith(".json") else yaml.safe_load(text)
    except (yaml.YAMLError, json.JSONDecodeError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        mark = getattr(exc, "problem_mark", None)
        loc = f" at line {mark.line + 1}" if mark is not None else ""
        raise SceneError(f"scene file {source} is not valid YAML/JSON{loc}: {msg}") from None
    return parse_scene(data, source)


def scene_from_ground_truth(gt: dict[str, Any]) -> SceneSpec:
    """Rebuild the simulated world of a scan from its ``scene.json`` (the simulator's own record).

    Used to re-create the world that a simulated scan was taken of, e.g. to execute
    a plan in it; not a perception shortcut.
    """
    from scipy.spatial.transform import Rotation

    objs = []
    for o in gt["objects"]:
        euler = Rotation.from_quat(o["quaternion"]).as_euler("xyz", degrees=True)
        objs.append(ObjectSpec(name=o["name"], description=o["description"], shape=dict(o["shape"]),
                               position=tuple(float(x) for x in o["position"]),
                               orientation_deg=tuple(float(a) for a in euler), fixed=bool(o.get("fixed", False)),
                               group=o.get("group"), tags=tuple(o.get("tags", ()))))
    try:
        base = load_scene(gt["scene"]) if gt.get("scene") in builtin_scenes() else None
    except SceneError:
        base = None
    return SceneSpec(gt.get("scene", "scan"), base.description if base else "", objs,
                     base.scan if base else ScanSpec(), tuple(gt.get("workspace", (-0.25, -0.3, 0.25, 0.3))),
                     source="scene.json")
