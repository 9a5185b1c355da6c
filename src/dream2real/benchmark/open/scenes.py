"""EVALUATION CODE: seeded generation of tabletop scenes for the open benchmark.

A scene is drawn from the asset catalogue (``dream2real.sim.catalogue``): a random subset of
kinds with sizes and colours varied within each kind's plausible ranges, every object
(receptacles included) at a random position and yaw, sometimes in clutter (objects may touch),
sometimes with furniture with levels (a shelf or cabinet of random proportions, at a random
place, its open side toward the robot) with objects standing on its levels, sometimes with a
pattern of identical objects with one place left empty, and some objects lying on their side or
upside down (so that orientation goals mean something). The scan trajectory is chosen from the
scene's extent. The result is an ordinary scene mapping (``dream2real.sim.scene`` format) that is
written as a YAML file, so a failing episode can be re-run from its file alone.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from dream2real.errors import SceneError
from dream2real.sim.catalogue import Kind, kind, kinds

TABLE_AREA = (-0.26, -0.32, 0.26, 0.32)  # x-y where table objects may stand (robot base at x = -0.5)
PATTERN_KINDS = ("ball", "can", "block", "cup", "apple", "orange", "lemon", "tomato")
GHOST = "__empty place__"
PATTERNS = ("line", "triangle", "square_outline", "grid", "circle", "x")


@dataclass(frozen=True)
class SceneOptions:
    """How scenes are drawn (probabilities per scene, counts per scene)."""

    furniture_p: float = 0.3
    pattern_p: float = 0.45
    clutter_p: float = 0.3  # objects may touch (margin 0) instead of being spread apart
    duplicate_p: float = 0.7  # at least one kind appears twice (colour, size or place tell them apart)
    lying_p: float = 0.3  # one movable object lies on its side, or stands upside down
    min_objects: int = 4
    max_objects: int = 7
    max_containers: int = 2


def _choose(rng: np.random.Generator, items: list[Kind]) -> Kind:
    return items[int(rng.integers(len(items)))]


def _colour(rng: np.random.Generator, k: Kind, avoid: set[str] = frozenset()) -> str:
    free = [c for c in k.colours if c not in avoid]
    return str(rng.choice(free or list(k.colours)))


def _obj(name: str, k: Kind, colour: str, shape: dict[str, Any], **kw: Any) -> dict[str, Any]:
    return {"name": name, "description": k.description(colour), "shape": shape, "position": [0.0, 0.0],
            "mass": k.mass, "fixed": k.container or "furniture" in k.roles, "shuffle": "pose",
            "tags": [k.noun] + (["furniture"] if "furniture" in k.roles else []), **kw}


def _label(k: Kind, colour: str) -> str:
    """The object's name in the scene file: 'red mug'; the noun alone when the kind has one colour."""
    return f"{colour} {k.noun}" if len(k.colours) > 1 else k.noun


def _unique_name(base: str, used: set[str]) -> str:
    name, i = base, 2
    while name in used:
        name, i = f"{base} {i}", i + 1
    used.add(name)
    return name


def pattern_points(kind_name: str, rng: np.random.Generator, size: float) -> tuple[dict[str, Any], np.ndarray]:
    """A pattern template (as benchmark.success.pattern_template reads it) and its x-y points."""
    from dream2real.benchmark.success import pattern_template

    gap = size + float(rng.uniform(0.015, 0.035))
    if kind_name == "line":
        t = {"kind": "line", "n": int(rng.integers(3, 5)), "spacing": round(gap, 4)}
    elif kind_name == "triangle":
        t = {"kind": "triangle", "side": 3, "spacing": round(gap, 4)}
    elif kind_name == "square_outline":
        t = {"kind": "square_outline", "side": 3, "spacing": round(gap, 4)}
    elif kind_name == "grid":
        t = {"kind": "grid", "rows": int(rng.integers(2, 4)), "cols": 3, "spacing": round(gap, 4)}
    elif kind_name == "circle":
        n = int(rng.integers(5, 8))
        t = {"kind": "circle", "n": n, "radius": round(gap / (2 * np.sin(np.pi / n)), 4)}
    else:
        t = {"kind": "x", "arm": 3, "spacing": round(gap, 4)}
    pts = pattern_template(t)
    return t, pts - pts.mean(0)


def generate_scene(seed: int, options: SceneOptions | None = None) -> tuple[dict[str, Any], dict[str, Any]]:
    """(a scene mapping, what was drawn) for ``seed``, deterministic. Objects are placed; none is shuffled again."""
    from dream2real.sim.scene import parse_scene
    from dream2real.sim.shuffle import shuffle_scene

    o = options or SceneOptions()
    rng = np.random.default_rng([seed, 15])
    used: set[str] = set()
    objects: list[dict[str, Any]] = []
    movables = [k for k in kinds("movable") if "ball" not in k.roles or rng.random() < 0.3]
    containers = kinds("container")
    furniture = kinds("furniture")
    notes: list[str] = []

    # furniture first: it stays where it is put (shuffle none), open side toward the robot (-x)
    shelf_levels: list[tuple[float, tuple[float, float, float, float]]] = []
    fur_pose: tuple[np.ndarray, float] | None = None
    if furniture and rng.random() < o.furniture_p:
        fk = _choose(rng, furniture)
        shape = fk.sample(rng, _colour(rng, fk))
        from dream2real.sim.assets import generate

        ext = generate(shape).mesh.extents
        yaw = float(rng.uniform(-15, 15))
        y_room = max(0.0, (TABLE_AREA[3] - TABLE_AREA[1]) / 2 - ext[1] / 2 - 0.02)
        xy = np.array([float(rng.uniform(0.2, 0.3)), float(rng.uniform(-y_room, y_room) * 0.6)])
        fname = _unique_name(fk.noun, used)
        objects.append(_obj(fname, fk, fk.colours[0], shape, shuffle="none", orientation=[0, 0, round(yaw, 2)],
                            position=[round(float(xy[0]), 4), round(float(xy[1]), 4)]))
        shelf_levels = fk.levels(shape) if fk.levels else []
        fur_pose = (xy, yaw)
        notes.append(f"{fk.noun} with {len(shelf_levels)} levels")

    # a pattern of identical objects with one place empty, and the spare object elsewhere
    pattern: dict[str, Any] | None = None
    pkinds = [kind(t) for t in PATTERN_KINDS if _has(t)]
    if pkinds and fur_pose is None and rng.random() < o.pattern_p:
        pk = _choose(rng, pkinds)
        colour = _colour(rng, pk)
        shape = pk.sample(rng, colour)
        from dream2real.sim.assets import generate

        ext = generate(shape).mesh.extents
        pname = str(rng.choice(PATTERNS))
        template, pts = pattern_points(pname, rng, float(max(ext[0], ext[1])))
        missing = int(rng.integers(len(pts))) if pname != "line" else len(pts) - 1
        tag = f"pattern {pk.plural}"
        for i, pt in enumerate(pts):
            # the empty place is a member too while the group is placed (so nothing else lands there)
            name = GHOST if i == missing else _unique_name(_label(pk, colour), used)
            objects.append(_obj(name, pk, colour, dict(shape),
                                position=[round(float(pt[0]), 4), round(float(pt[1]), 4)], group="pattern",
                                tags=[pk.noun, tag]))
        spare = _obj(_unique_name(_label(pk, colour), used), pk, colour, dict(shape), tags=[pk.noun, "spare"])
        objects.append(spare)
        pattern = {"template": template, "tag": tag, "kind": pname, "noun": pk.noun, "plural": pk.plural,
                   "spare": spare["name"], "missing": missing}
        notes.append(f"{pname} of {pk.plural}")

    # table objects
    n = int(rng.integers(o.min_objects, o.max_objects + 1)) - (2 if pattern else 0)
    picked: list[Kind] = []
    n_cont = int(rng.integers(0, o.max_containers + 1))
    for _ in range(min(n_cont, max(0, n - 2))):
        picked.append(_choose(rng, containers))
    while len(picked) < n:
        picked.append(_choose(rng, movables))
    if rng.random() < o.duplicate_p and picked:
        dup = [k for k in picked if k.movable] or picked
        picked[int(rng.integers(len(picked)))] = _choose(rng, dup)  # may repeat a kind already there
        picked.append(_choose(rng, dup))
    colours_of: dict[str, set[str]] = {}
    for k in picked:
        taken = colours_of.setdefault(k.type, set())
        c = _colour(rng, k, taken if rng.random() < 0.75 else set())
        taken.add(c)
        shape = k.sample(rng, c)
        objects.append(_obj(_unique_name(_label(k, c), used), k, c, shape))

    # objects on the furniture's levels
    if fur_pose is not None and shelf_levels:
        from dream2real.sim.assets import generate

        xy, yaw = fur_pose
        fk_obj = objects[0]
        fext = generate(fk_obj["shape"]).mesh.extents
        base = 0.0
        for li, (top, (x0, y0, x1, y1)) in enumerate(shelf_levels):
            above = [t for t, _ in shelf_levels if t > top + 1e-6]
            clearance = (min(above) - 0.02 if above else fext[2] - 0.02) - top
            count = int(rng.integers(0, 3))
            cands = [k for k in movables if _height(k, rng) < clearance - 0.03]
            for _ in range(count):
                if not cands:
                    break
                k = _choose(rng, cands)
                c = _colour(rng, k)
                shape = k.sample(rng, c)
                e = generate(shape).mesh.extents
                if e[2] > clearance - 0.02 or e[0] > (x1 - x0) - 0.02 or e[1] > (y1 - y0) - 0.02:
                    continue  # does not fit under the board above, or on the level
                lx = float(rng.uniform(x0 + e[0] / 2 + 0.01, max(x0 + e[0] / 2 + 0.011, x1 - e[0] / 2 - 0.01)))
                ly = float(rng.uniform(y0 + e[1] / 2 + 0.01, max(y0 + e[1] / 2 + 0.011, y1 - e[1] / 2 - 0.01)))
                R = Rotation.from_euler("z", yaw, degrees=True).as_matrix()[:2, :2]
                w = xy + R @ np.array([lx, ly])
                objects.append(_obj(_unique_name(_label(k, c), used), k, c, shape,
                                    position=[round(float(w[0]), 4), round(float(w[1]), 4)],
                                    support_z=round(base + top, 4), shuffle="none",
                                    orientation=[0, 0, round(yaw + float(rng.uniform(-20, 20)), 2)]))
                objects[-1]["tags"] = [*objects[-1]["tags"], f"level {li}"]

    # some movable object lies on its side or stands upside down
    table_movables = [od for od in objects if od["shuffle"] == "pose" and not od["fixed"] and od.get("group") is None]
    if table_movables and rng.random() < o.lying_p:
        od = table_movables[int(rng.integers(len(table_movables)))]
        k = kind(od["shape"]["type"])
        if "on_side" in k.rotations:
            od["orientation"] = [90.0, 0.0, 0.0]
        elif "upside_down" in k.rotations:
            od["orientation"] = [180.0, 0.0, 0.0]

    clutter = rng.random() < o.clutter_p
    margin = 0.004 if clutter else float(rng.uniform(0.03, 0.05))
    data = {"name": f"open-{seed:04d}", "description": "generated scene: " + ", ".join(notes or ["tabletop"])
            + (", cluttered" if clutter else ""), "workspace": list(TABLE_AREA), "objects": objects}
    place_seed = int(rng.integers(2**31))
    while True:
        try:
            placed = shuffle_scene(parse_scene(data, f"open-{seed:04d}"), seed=place_seed, margin=margin,
                                   max_restarts=40, tries_per_object=150)
            break
        except SceneError:
            # too much for the table: drop the last loose table object and try again (deterministic)
            loose = [i for i, od in enumerate(objects) if od["shuffle"] == "pose" and od.get("group") is None]
            if not loose:
                raise
            objects.pop(loose[-1])
            data["objects"] = objects
    out_objects = []
    for od, ps in zip(objects, placed.objects, strict=True):
        od = dict(od)
        od["position"] = [round(float(v), 4) for v in ps.position]
        od["orientation"] = [round(float(v), 3) for v in ps.orientation_deg]
        od["shuffle"] = "none"  # the scene is already drawn: the benchmark must not move anything before the scan
        out_objects.append(od)
    data["objects"] = _drop_overlaps([od for od in out_objects if od["name"] != GHOST])
    data["scan"] = scan_for(placed, furniture=fur_pose is not None)
    info = {"seed": seed, "clutter": clutter, "margin": round(margin, 4), "pattern": pattern,
            "furniture": objects[0]["name"] if fur_pose is not None else None}
    return data, info


def _drop_overlaps(objects: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Objects put on furniture levels were not placed by rejection sampling: drop any that overlap."""
    from dream2real.sim.scene import parse_scene
    from dream2real.sim.shuffle import footprints_overlap

    while True:
        pairs = footprints_overlap(parse_scene({"name": "check", "objects": objects}))
        loose = [b for a, b in pairs if b != a]
        if not pairs:
            return objects
        drop = next((n for n in loose if not _is_fixed(objects, n)), pairs[0][1])
        objects = [od for od in objects if od["name"] != drop]


def _is_fixed(objects: list[dict[str, Any]], name: str) -> bool:
    return any(od["name"] == name and od["fixed"] for od in objects)


def _has(type_name: str) -> bool:
    try:
        kind(type_name)
        return True
    except KeyError:
        return False


def _height(k: Kind, rng: np.random.Generator) -> float:
    from dream2real.sim.assets import generate

    return float(generate(k.sample(np.random.default_rng(0), k.colours[0])).mesh.extents[2]) * 1.1


def scan_for(scene: Any, furniture: bool, vfov_deg: float = 45.0) -> dict[str, Any]:
    """A scan trajectory that sees the whole scene: aimed at the centre of its objects' bounding sphere, from
    far enough that the sphere fits the camera's vertical field of view (the benchmark's cameras: 45 degrees)."""
    from dream2real.sim.assets import generate

    corners = []
    for o in scene.objects:
        ext = generate(o.shape).mesh.extents
        c = np.array([*o.position[:2], o.support_z + ext[2] / 2])
        half = np.array([max(ext[0], ext[1]) / 2] * 2 + [ext[2] / 2])
        corners += [c - half, c + half]
    lo, hi = np.min(corners, axis=0), np.max(corners, axis=0)
    centre = (lo + hi) / 2
    reach = float(np.linalg.norm(hi - lo) / 2)  # the bounding sphere of the objects' boxes
    # 0.75: a bounding sphere overstates a flat tabletop scene; the frame still holds every object
    radius = round(float(np.clip(reach / np.sin(np.deg2rad(vfov_deg / 2)) * 0.75, 0.5, 1.1)), 3)
    target = [round(float(centre[0]), 3), round(float(centre[1]), 3), round(float(centre[2]), 3)]
    if furniture:
        return {"center": target, "radius": radius, "first_view": "front", "first_elevation_deg": 30,
                "elevations_deg": [15, 35, 55], "azimuth_center_deg": 180, "azimuth_span_deg": 120}
    return {"center": target, "radius": radius, "first_view": "top", "elevations_deg": [70, 55, 40],
            "azimuth_center_deg": 180, "azimuth_span_deg": 160}
