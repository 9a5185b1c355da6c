from __future__ import annotations

import numpy as np
import pytest

from dream2real.errors import SceneError
from dream2real.sim.assets import GENERATORS, generate, write_obj
from dream2real.sim.scene import builtin_scenes, load_scene
from tests.helpers import assert_one_line_error, run_cli

PAPER_SCENES = {"shopping", "pool", "pool-x", "shelf"}


def test_builtin_scenes_load_and_match_the_paper():
    assert PAPER_SCENES <= set(builtin_scenes())
    shop = load_scene("shopping")
    names = {o.name for o in shop.objects}
    assert {"apple", "orange", "banana", "cookies", "bowl", "metal box", "basket"} <= names
    assert 3 <= sum("distractor" in o.tags for o in shop.objects) <= 5
    assert shop.object("bowl").description == "a blue and white bowl"
    for name, pattern, n_pattern in (("pool", "triangle", 11), ("pool-x", "x_shape", 8)):
        pool = load_scene(name)
        balls = [o for o in pool.objects if o.shape["type"] == "ball"]
        assert len(balls) == 16  # 15 coloured + black
        assert sum(pattern in o.tags for o in balls) == n_pattern  # one short of 12 / 9
        assert pool.object("black ball").description == "a black ball"
    shelf = load_scene("shelf")
    assert sum("bottle" in o.tags for o in shelf.objects) == 4
    assert shelf.object("lying bottle").orientation_deg[0] == 90


def test_every_generator_builds_a_sane_mesh(tmp_path):
    for kind in GENERATORS:
        a = generate({"type": kind})
        assert len(a.mesh.faces) == len(a.face_colors) > 0
        assert np.all((a.face_colors >= 0) & (a.face_colors <= 1))
        np.testing.assert_allclose(a.mesh.bounds.mean(0), 0, atol=1e-9)  # centred on its bounding box
    vis, col = write_obj(generate({"type": "bowl"}), tmp_path)
    text = vis.read_text()
    assert text.startswith("mtllib") and "vt " in text and (tmp_path / vis.name.replace("_vis.obj", ".png")).exists()


def test_scenes_cli_lists_scenes(capsys):
    code, out, _ = run_cli(capsys, "scenes", "-v")
    assert code == 0
    for s in PAPER_SCENES:
        assert s in out
    assert "a blue and white bowl" in out


def test_user_scene_file(tmp_path):
    f = tmp_path / "mine.yaml"
    f.write_text("name: mine\nobjects:\n  - {name: cube, description: a red cube, "
                 "shape: {type: box, extents: [0.05, 0.05, 0.05], color: [1, 0, 0]}, position: [0, 0]}\n")
    scene = load_scene(str(f))
    assert scene.name == "mine" and scene.objects[0].name == "cube"
    j = tmp_path / "mine.json"
    j.write_text('{"name": "j", "objects": [{"name": "b", "description": "a ball", '
                 '"shape": {"type": "ball"}, "position": [0.1, 0.0]}]}')
    assert load_scene(j).objects[0].shape["type"] == "ball"


@pytest.mark.parametrize("text, needle", [
    ("name: x\nobjects: [\n", "not valid yaml"),
    ("name: x\n", "objects"),
    ("name: x\nobjects:\n  - {name: a, description: d, shape: {type: teapot}, position: [0, 0]}\n", "shape"),
    ("name: x\nobjects:\n  - {name: a, description: d, shape: {type: ball}}\n", "position"),
    ("name: x\nobjects:\n  - {name: a, description: d, shape: {type: ball}, position: [0, 0], colour: red}\n",
     "unknown key"),
    ("name: x\nobjects:\n  - {name: a, description: d, shape: {type: ball}, position: [0, nan]}\n", "finite"),
    ("name: x\nobjects:\n  - {name: a, description: d, shape: {type: ball}, position: [0, 0]}\n"
     "  - {name: a, description: d, shape: {type: ball}, position: [0.1, 0]}\n", "unique"),
])
def test_invalid_scene_files_give_one_line_errors(tmp_path, capsys, text, needle):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(SceneError):
        load_scene(f)
    code, _, err = run_cli(capsys, "scan", "--scene", f, "--out", tmp_path / "out", "--camera", "free")
    assert_one_line_error(code, err, needle)
    assert not (tmp_path / "out").exists()


def test_unknown_scene_and_missing_file(tmp_path, capsys):
    code, _, err = run_cli(capsys, "scan", "--scene", "kitchen", "--out", tmp_path / "o")
    assert_one_line_error(code, err, "unknown scene", "shopping")
    code, _, err = run_cli(capsys, "scan", "--scene", tmp_path / "nope.yaml", "--out", tmp_path / "o")
    assert_one_line_error(code, err, "not found")
    assert not (tmp_path / "o").exists()


def test_a_ball_set_still_on_the_pool_felt_stays_where_it_was_put():
    """Balls collide as true spheres: a 96-vertex hull set down on a vertex tipped over and rolled about 2 cm."""
    from dream2real.sim.world import SimWorld

    with SimWorld(load_scene("pool"), with_robot=False) as world:
        p, cid = world.p, world.client
        ball = world.objects["black ball"].body
        z = p.getBasePositionAndOrientation(ball, physicsClientId=cid)[0][2]
        others = np.array([p.getBasePositionAndOrientation(o.body, physicsClientId=cid)[0][:2]
                           for n, o in world.objects.items() if o.body != ball and "ball" in n])
        for x, y in ((0.0, 0.12), (-0.06, -0.13), (0.2, 0.05)):
            assert np.linalg.norm(others - [x, y], axis=1).min() > 0.06  # clear of the other balls
            quat = [0.2, -0.3, 0.1, 0.927]  # any orientation: a sphere has no facet to tip over onto
            p.resetBasePositionAndOrientation(ball, [x, y, z], quat, physicsClientId=cid)
            p.resetBaseVelocity(ball, [0, 0, 0], [0, 0, 0], physicsClientId=cid)
            for _ in range(480):
                p.stepSimulation(physicsClientId=cid)
            pos = p.getBasePositionAndOrientation(ball, physicsClientId=cid)[0]
            assert np.hypot(pos[0] - x, pos[1] - y) < 1e-3
