"""The household kinds: sane upright meshes, catalogue entries, physics on the table and furniture, renders."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dream2real.scan.camera import Intrinsics, look_at
from dream2real.sim import catalogue
from dream2real.sim.assets import GENERATORS, generate
from dream2real.sim.scene import parse_scene

HOUSEHOLD = ("plate", "cup", "glass", "jar", "cereal_box", "tissue_box", "fork", "spoon", "knife", "hammer",
             "screwdriver", "toy_car", "toy_robot", "teddy_bear", "lemon", "pear", "carrot", "tomato", "tray",
             "cabinet")
GRIPPER = 0.075  # the widest a parallel-jaw gripper with an 8 cm opening takes with some room


def _kinds() -> list[catalogue.Kind]:
    return [catalogue.kind(t) for t in HOUSEHOLD]


def _world(objects: list[dict]):
    from dream2real.sim.world import SimWorld

    return SimWorld(parse_scene({"name": "household", "objects": objects}), with_robot=False)


def _step(world, seconds: float = 1.0) -> None:
    for _ in range(int(seconds * 240)):
        world.p.stepSimulation(physicsClientId=world.client)


def _obj(name: str, k: catalogue.Kind, colour: str, rng, position, **kw) -> dict:
    return {"name": name, "description": k.description(colour), "shape": k.sample(rng, colour),
            "position": list(position), "fixed": not k.movable, "mass": k.mass, **kw}


def test_household_kinds_are_registered():
    assert len(HOUSEHOLD) >= 16
    registered = {k.type for k in catalogue.kinds()}
    for t in HOUSEHOLD:
        assert t in GENERATORS and t in registered, t
    assert {"shelf", "mug", "bowl"} <= registered  # the original kinds are still there


@pytest.mark.parametrize("type_name", HOUSEHOLD)
def test_every_colour_gives_a_sane_upright_mesh(type_name):
    k = catalogue.kind(type_name)
    rng = np.random.default_rng(7)
    for colour in k.colours:
        a = generate(k.sample(rng, colour))
        v, ext = a.mesh.vertices, a.mesh.extents
        assert np.all(np.isfinite(v)) and len(a.mesh.faces) == len(a.face_colors) > 0
        assert np.all((a.face_colors >= 0) & (a.face_colors <= 1))
        np.testing.assert_allclose(a.mesh.bounds.mean(0), 0, atol=1e-9)  # centred on its bounding box
        assert np.all(ext > 0.002), (type_name, ext)
        assert ext.max() <= (0.6 if "furniture" in k.roles or k.container else 0.35), (type_name, ext)
        if "upright" in k.rotations:  # it stands on a flat base: the lowest 2 mm span a footprint
            low = v[v[:, 2] < v[:, 2].min() + 0.002]
            span = np.ptp(low[:, :2], axis=0)
            assert np.all(span >= 0.25 * ext[:2]), (type_name, colour, span, ext)
        if k.rotations == frozenset({"flat"}):  # cutlery and tools lie flat, long axis along x
            assert ext[2] == ext.min() and ext[0] == ext.max() and ext[2] < 0.03, (type_name, ext)
        if k.movable:
            grasp = k.extra.get("grasp")
            if grasp == "handle":  # held by the handle at +x: the handle's half is narrow
                handle = v[v[:, 0] > 0.1 * ext[0]]
                assert np.ptp(handle[:, 1]) <= 0.04 and np.ptp(handle[:, 2]) <= 0.04, type_name
            elif grasp == "rim":  # pinched at a low rim
                assert ext[2] <= 0.035, type_name
            else:
                assert min(ext[0], ext[1]) <= GRIPPER, (type_name, ext)
            assert 0.01 <= k.mass <= 1.0


def test_descriptions_read_naturally():
    for k in _kinds():
        for colour in k.colours:
            d = k.description(colour)
            assert d.startswith(("a ", "an ")) and k.noun in d, d
            assert d.startswith("an ") == (d.split()[1][0] in "aeiou"), d
            assert d.count(colour) == 1 or colour in k.noun, d
        assert k.roles <= catalogue.ROLES and k.rotations <= catalogue.ROTATIONS and k.plural != k.noun
    assert catalogue.kind("jar").description("red") == "a red jar with a lid"
    assert catalogue.kind("carrot").description("orange") == "an orange carrot"


def test_interiors_and_levels_fit_the_meshes():
    rng = np.random.default_rng(3)
    for t in ("plate", "tray"):
        k = catalogue.kind(t)
        for _ in range(3):
            shape = k.sample(rng, k.colours[0])
            ext = generate(shape).mesh.extents
            form, dims = k.interior(shape)
            assert form == ("round" if t == "plate" else "rect")
            assert all(ext[0] / 2 - 0.02 < d < ext[0] / 2 for d in dims[:1]), (t, dims, ext)
            assert all(0 < d < e / 2 for d, e in zip(dims, ext[:2], strict=False))
    k = catalogue.kind("cabinet")
    for _ in range(5):
        shape = k.sample(rng, k.colours[0])
        ext = generate(shape).mesh.extents
        levels = k.levels(shape)
        assert 2 <= len(levels) <= 3
        heights = [h for h, _ in levels]
        assert heights == sorted(heights) and heights[-1] == pytest.approx(ext[2])
        assert all(b - a > 0.12 for a, b in zip(heights, heights[1:], strict=False))  # room for a jar
        lo, hi = -ext[:2] / 2 - 1e-9, ext[:2] / 2 + 1e-9
        for _, (x0, y0, x1, y1) in levels:
            assert lo[0] <= x0 < x1 <= hi[0] and lo[1] <= y0 < y1 <= hi[1]


STANDING = ("plate", "cup", "glass", "jar", "cereal_box", "tissue_box", "toy_car", "toy_robot", "teddy_bear", "pear",
            "tomato")
LYING = ("fork", "spoon", "knife", "hammer", "screwdriver", "carrot", "lemon")


@pytest.mark.parametrize("group", ["standing", "lying"])
def test_movable_kinds_settle_on_the_table(group):
    rng = np.random.default_rng(11)
    if group == "standing":
        g = (-0.375, -0.125, 0.125, 0.375)
        slots = [(x, y) for x in g for y in g]
        objects = [_obj(t, catalogue.kind(t), catalogue.kind(t).colours[-1], rng, slots[i])
                   for i, t in enumerate(STANDING)]
        objects.append(_obj("side jar", catalogue.kind("jar"), "green", rng, slots[11], orientation=[90, 0, 0]))
        objects.append(_obj("side glass", catalogue.kind("glass"), "teal", rng, slots[12], orientation=[90, 0, 90]))
        objects.append(_obj("upturned cup", catalogue.kind("cup"), "blue", rng, slots[13], orientation=[180, 0, 0]))
        objects.append(_obj("fallen robot", catalogue.kind("toy_robot"), "red", rng, slots[14],
                            orientation=[0, 90, 0]))
    else:
        slots = [(x, y) for x in (-0.25, 0.25) for y in (-0.33, -0.11, 0.11, 0.33)]
        objects = [_obj(t, catalogue.kind(t), catalogue.kind(t).colours[0], rng, slots[i])
                   for i, t in enumerate(LYING)]
        tray = _obj("tray", catalogue.kind("tray"), "black", rng, slots[7])
        objects += [tray, _obj("tomato in the tray", catalogue.kind("tomato"), "red", rng, slots[7],
                               support_z=tray["shape"]["wall"])]
    with _world(objects) as w:
        start = {n: w.object_pose(n) for n in w.objects}
        _step(w)
        for name, o in w.objects.items():
            if o.spec.fixed:
                continue
            (p0, q0), (p1, q1) = start[name], w.object_pose(name)
            assert abs(p1[2] - p0[2]) < 0.02, (name, p0, p1)  # neither fell through nor jumped
            assert np.linalg.norm(p1[:2] - p0[:2]) < 0.05, (name, p0, p1)  # nor slid or flew away
            tilt = np.degrees((Rotation.from_quat(q1) * Rotation.from_quat(q0).inv()).magnitude())
            if name not in ("side jar", "side glass", "lemon", "tomato", "carrot"):  # round things may roll
                assert tilt < 15, (name, tilt)


def test_objects_stay_on_every_cabinet_level():
    k = catalogue.kind("cabinet")
    shape = {"type": "cabinet", "depth": 0.28, "width": 0.42, "board": 0.02, "levels": [0.03, 0.2], "height": 0.39,
             "color": [0.5, 0.32, 0.16]}
    levels = k.levels(shape)
    assert len(levels) == 3
    origin = np.array([0.15, 0.05])
    rng = np.random.default_rng(5)
    objects = [{"name": "cabinet", "description": "a brown cabinet", "shape": shape, "position": origin.tolist(),
                "fixed": True}]
    small = [catalogue.kind(t) for t in ("jar", "cup", "tomato")]
    for i, (h, (x0, y0, x1, y1)) in enumerate(levels):
        ks = small[i]
        xy = origin + [(x0 + x1) / 2, (y0 + y1) / 2]
        objects.append(_obj(f"thing {i}", ks, ks.colours[0], rng, xy, support_z=h))
    with _world(objects) as w:
        start = {n: w.object_pose(n)[0] for n in w.objects}
        _step(w)
        for i, (h, _) in enumerate(levels):
            name = f"thing {i}"
            p = w.object_pose(name)[0]
            assert np.linalg.norm(p - start[name]) < 0.01, (name, start[name], p)
            assert w.object_aabb(name)[0][2] == pytest.approx(h, abs=0.01), (name, h)


def test_render_shows_every_household_object():
    rng = np.random.default_rng(2)
    picks = ["plate", "cereal_box", "fork", "hammer", "toy_car", "teddy_bear", "pear", "carrot", "tissue_box"]
    xs = (-0.2, 0.0, 0.2)
    objects = [_obj(t, catalogue.kind(t), catalogue.kind(t).colours[-1], rng, (xs[i // 3], xs[i % 3]))
               for i, t in enumerate(picks)]
    with _world(objects) as w:
        intr = Intrinsics.from_fov(160, 120, 45)
        rgb, depth, mask = w.render(intr, look_at(np.array([-0.45, 0.0, 0.75]), np.array([0.0, 0.0, 0.0])))
        assert rgb.shape == (120, 160, 3) and depth.shape == (120, 160)
        for o in w.objects.values():
            sel = mask == o.instance_id
            assert sel.sum() >= 5, (o.spec.name, sel.sum())
            assert np.all(depth[sel] > 0)
        colours = [rgb[mask == o.instance_id].mean(0) for o in w.objects.values()]
        assert min(np.linalg.norm(a - b) for i, a in enumerate(colours) for b in colours[i + 1:]) > 5
