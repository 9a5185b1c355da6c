from __future__ import annotations

import numpy as np
import pytest

from dream2real.sim.scene import load_scene
from dream2real.sim.shuffle import footprints_overlap, shuffle_scene


@pytest.mark.parametrize("name", ["shopping", "pool", "pool-x", "shelf"])
def test_shuffle_is_seeded_and_collision_free(name):
    scene = load_scene(name)
    assert footprints_overlap(scene) == []
    a, b, c = shuffle_scene(scene, 1), shuffle_scene(scene, 1), shuffle_scene(scene, 2)
    pos = lambda s: np.array([o.position[:2] for o in s.objects])  # noqa: E731
    np.testing.assert_array_equal(pos(a), pos(b))
    moved = np.array([o.shuffle != "none" for o in scene.objects])
    assert not np.allclose(pos(a)[moved], pos(c)[moved])
    for seed in range(4):
        s = shuffle_scene(scene, seed)
        assert footprints_overlap(s) == [], seed
        xmin, ymin, xmax, ymax = scene.workspace
        for o, orig in zip(s.objects, scene.objects, strict=True):
            if orig.shuffle == "none":
                assert o.position == orig.position
            elif not {"support", "furniture"} & set(o.tags):
                assert xmin <= o.position[0] <= xmax and ymin <= o.position[1] <= ymax


def test_groups_move_rigidly():
    scene = load_scene("pool")
    s = shuffle_scene(scene, 3)
    idx = [i for i, o in enumerate(scene.objects) if o.group == "pattern"]
    before = np.array([scene.objects[i].position[:2] for i in idx])
    after = np.array([s.objects[i].position[:2] for i in idx])
    d0 = np.linalg.norm(before[:, None] - before[None], axis=-1)
    d1 = np.linalg.norm(after[:, None] - after[None], axis=-1)
    np.testing.assert_allclose(d0, d1, atol=1e-9)
    assert not np.allclose(before, after)
