"""Seeded re-sampling of object poses for the benchmark's repeats.

Objects are placed by rejection sampling of their x-y footprints (convex hulls of
the rotated meshes, via shapely) inside the scene's workspace, so shuffled
objects never overlap each other or the objects that stay put. Objects sharing a
``group`` move rigidly together (e.g. the pool pattern, the row of bottles).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation
from shapely import affinity
from shapely.geometry import Polygon

from dream2real.errors import SceneError
from dream2real.sim.assets import generate
from dream2real.sim.scene import ObjectSpec, SceneSpec

SAME_LEVEL = 0.05  # objects whose supports differ by more than this cannot collide in x-y
SUPPORT_TAGS = {"support", "furniture"}  # things other objects may stand on (shelf, pool table)


def _conflict(level_a: float, support_a: bool, level_b: float, support_b: bool) -> bool:
    """Whether two overlapping footprints are a collision rather than one object resting on the other."""
    if (support_a and level_b > level_a + 0.005) or (support_b and level_a > level_b + 0.005):
        return False
    return abs(level_a - level_b) < SAME_LEVEL


@dataclass
class _Unit:
    """One independently placed thing: a single object or a rigid group."""

    members: list[int]
    footprint: Polygon  # in the unit's local frame (centred at its reference point)
    reference: np.ndarray  # current x-y reference point
    yaw: bool  # whether a random yaw is sampled


def _is_support(spec: ObjectSpec) -> bool:
    return bool(SUPPORT_TAGS & set(spec.tags))


def _footprint(spec: ObjectSpec) -> tuple[Polygon, float]:
    asset = generate(spec.shape)
    R = Rotation.from_euler("xyz", spec.orientation_deg, degrees=True).as_matrix()
    v = asset.mesh.vertices @ R.T
    xy = v[:, :2]
    hull = xy[ConvexHull(xy).vertices]
    return Polygon(hull + np.asarray(spec.position[:2])), float(spec.support_z)


def shuffle_scene(scene: SceneSpec, seed: int, margin: float = 0.01, max_restarts: int = 200,
                  tries_per_object: int = 300) -> SceneSpec:
    """Return a copy of ``scene`` with shuffled object poses (deterministic for a seed)."""
    rng = np.random.default_rng(seed)
    out = scene.copy()
    prints = [_footprint(o) for o in out.objects]
    groups: dict[str, list[int]] = {}
    units: list[_Unit] = []
    fixed_idx: list[int] = []
    for i, o in enumerate(out.objects):
        if o.shuffle == "none" and o.group is None:
            fixed_idx.append(i)
        elif o.group is not None:
            groups.setdefault(o.group, []).append(i)
        else:
            poly = prints[i][0]
            ref = np.array(poly.centroid.coords[0])
            units.append(_Unit([i], affinity.translate(poly, -ref[0], -ref[1]), ref, o.shuffle == "pose"))
    for members in groups.values():
        if all(out.objects[i].shuffle == "none" for i in members):
            fixed_idx.extend(members)
            continue
        from shapely.ops import unary_union

        poly = unary_union([prints[i][0] for i in members])
        ref = np.array(poly.centroid.coords[0])
        yaw = any(out.objects[i].shuffle == "pose" for i in members)
        units.append(_Unit(members, affinity.translate(poly, -ref[0], -ref[1]), ref, yaw))
    # place big things first: they are the hardest to fit
    units.sort(key=lambda u: -u.footprint.area)
    xmin, ymin, xmax, ymax = scene.workspace
    static = [(prints[i][0].buffer(margin / 2), prints[i][1], _is_support(out.objects[i])) for i in fixed_idx]
    padded_prints = [u.footprint.buffer(margin / 2) for u in units]

    for _ in range(max_restarts):
        placed: list[tuple[Polygon, float, bool]] = list(static)
        choice: list[tuple[np.ndarray, float]] = []
        ok = True
        for u, padded in zip(units, padded_prints, strict=True):
            level = prints[u.members[0]][1]
            support = any(_is_support(out.objects[i]) for i in u.members)
            for _ in range(tries_per_object):
                yaw = rng.uniform(-180, 180) if u.yaw else 0.0
                fp = affinity.rotate(u.footprint, yaw, origin=(0, 0))
                bx0, by0, bx1, by1 = fp.bounds
                if bx1 - bx0 > xmax - xmin or by1 - by0 > ymax - ymin:
                    raise SceneError(f"object(s) {[out.objects[i].name for i in u.members]} do not fit in the "
                                     f"workspace {list(scene.workspace)}")
                # t keeps the footprint's bounds inside the (rectangular) workspace, so it is inside it
                t = np.array([rng.uniform(xmin - bx0, xmax - bx1), rng.uniform(ymin - by0, ymax - by1)])
                # buffering is the slow step of this loop: the padded footprint is buffered once, then moved
                cand = affinity.translate(affinity.rotate(padded, yaw, origin=(0, 0)), t[0], t[1])
                if any(_conflict(level, support, lv, sp) and cand.intersects(p) for p, lv, sp in placed):
                    continue
                placed.append((cand, level, support))
                choice.append((t, yaw))
                break
            else:
                ok = False
                break
        if ok:
            break
    else:
        raise SceneError(f"could not place the objects of scene {scene.name!r} without overlaps after "
                         f"{max_restarts} attempts; enlarge its workspace or remove objects")

    for u, (t, yaw) in zip(units, choice, strict=True):
        c, s = np.cos(np.deg2rad(yaw)), np.sin(np.deg2rad(yaw))
        Rz = np.array([[c, -s], [s, c]])
        for i in u.members:
            o = out.objects[i]
            # rotate the member's offset from the unit reference, then move the reference
            offset = np.asarray(o.position[:2]) - u.reference
            new_xy = Rz @ offset + t
            # extrinsic xyz Euler angles: adding to the last (z) angle pre-multiplies by Rz(yaw)
            roll, pitch, oyaw = o.orientation_deg
            o.orientation_deg = (roll, pitch, float((oyaw + yaw + 180) % 360 - 180))
            o.position = (float(new_xy[0]), float(new_xy[1]), *o.position[2:])
    return out


def footprints_overlap(scene: SceneSpec, margin: float = 0.0) -> list[tuple[str, str]]:
    """Pairs of same-level objects whose footprints overlap (used by tests and checks)."""
    prints = [(_footprint(o), o) for o in scene.objects]
    pairs = []
    for a in range(len(prints)):
        for b in range(a + 1, len(prints)):
            (pa, la), oa = prints[a]
            (pb, lb), ob = prints[b]
            if (_conflict(la, _is_support(oa), lb, _is_support(ob))
                    and pa.buffer(margin / 2).intersection(pb.buffer(margin / 2)).area > 1e-8):
                pairs.append((oa.name, ob.name))
    return pairs
