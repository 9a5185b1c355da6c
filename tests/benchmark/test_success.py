"""Success regions on hand-made poses of the true objects (ground truth from the simulator)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dream2real.benchmark.success import evaluate, gt_object, lattice_gaps, pattern_template, predicted_true_pose
from dream2real.benchmark.tasks import builtin_tasks
from dream2real.sim.scene import load_scene
from dream2real.sim.shuffle import shuffle_scene

TASKS = {t.name: t for t in builtin_tasks()}
UP = np.array([0.0, 0.0, 0.0, 1.0])


def _gt(scene: str, seed: int | None) -> dict:
    from dream2real.sim.world import SimWorld

    spec = load_scene(scene) if seed is None else shuffle_scene(load_scene(scene), seed)
    with SimWorld(spec, with_robot=False) as w:
        return w.ground_truth()


@pytest.fixture(scope="module")
def gts() -> dict:
    return {(s, seed): _gt(s, seed) for s in ("shopping", "pool", "pool-x", "shelf") for seed in (None, 5)}


def _check(task: str, gt: dict, pos, quat=None) -> bool:
    t = TASKS[task]
    m = gt_object(gt, t.movable)
    q = np.asarray(m["quaternion"] if quat is None else quat, float)
    return evaluate(t.success, gt, t.movable, np.asarray(pos, float), q).success


def _translate_to(gt: dict, name: str, target) -> tuple[np.ndarray, np.ndarray]:
    """The predicted true pose after a pure-translation goal transform that moves ``name`` to ``target``."""
    m = gt_object(gt, name)
    G = np.eye(4)
    G[:3, 3] = np.asarray(target, float) - np.asarray(m["position"], float)
    return predicted_true_pose(m, G)


@pytest.mark.parametrize("seed", [None, 5])
def test_inside_receptacles(gts, seed) -> None:
    gt = gts[("shopping", seed)]
    bowl, box, basket = (gt_object(gt, n) for n in ("bowl", "metal box", "basket"))
    floor = np.asarray(bowl["aabb_min"])[2]
    pos, _ = _translate_to(gt, "apple", [*bowl["position"][:2], floor + 0.006 + 0.035])
    assert _check("apple-in-bowl", gt, pos)
    assert _check("orange-in-bowl", gt, [*bowl["position"][:2], floor + 0.04])
    assert not _check("apple-in-bowl", gt, [*np.add(bowl["position"][:2], [0.3, 0.0]), 0.035])  # on the table
    assert not _check("apple-in-bowl", gt, [*bowl["position"][:2], 0.2])  # hovering above the rim
    assert _check("cookies-in-box", gt, [*box["position"][:2], 0.0225])
    assert not _check("cookies-in-box", gt, [*np.add(box["position"][:2], [0.0, 0.08]), 0.0225])
    assert _check("banana-in-basket", gt, [*basket["position"][:2], 0.03])
    assert not _check("banana-in-basket", gt, gt_object(gt, "banana")["position"])


def test_beside_bowl(gts) -> None:
    gt = gts[("shopping", None)]
    bowl = gt_object(gt, "bowl")
    c = np.asarray(bowl["position"][:2])
    r = bowl["size"][0] / 2
    for d, ok in [(0.05, True), (0.025, True), (0.15, False), (0.0, False)]:
        for direction in ([1.0, 0.0], [0.0, -1.0]):
            assert _check("apple-beside-bowl", gt, [*(c + (r + d) * np.array(direction)), 0.035]) == ok, (d, direction)
    assert not _check("apple-beside-bowl", gt, [*c, 0.04])  # inside is not beside
    assert not _check("apple-beside-bowl", gt, [*(c + [r + 0.05, 0]), 0.135])  # floating, not on the table
    assert not _check("apple-beside-bowl", gt, [*(c + [r + 0.05, 0]), 0.035 + 0.025])  # standing on a 2.5 cm block
    assert _check("apple-beside-bowl", gt, [*(c + [r + 0.05, 0]), 0.035 - 0.02])  # sunk 2 cm: a height error


@pytest.mark.parametrize("seed", [None, 5])
@pytest.mark.parametrize("task, scene", [("pool-triangle", "pool"), ("pool-x", "pool-x")])
def test_pattern_gap(gts, seed, task, scene) -> None:
    gt = gts[(scene, seed)]
    t = TASKS[task]
    members = [o for o in gt["objects"] if t.success["tag"] in o["tags"]]
    obs = np.array([o["position"] for o in members])
    gap = lattice_gaps(obs[:, :2], pattern_template(t.success["template"]))
    assert gap.shape == (1, 2)
    # no member sits at the gap, and the gap is one lattice spacing from a member
    d = np.linalg.norm(obs[:, :2] - gap[0], axis=1)
    assert d.min() > 0.03
    z = obs[:, 2].mean()
    pos, _ = _translate_to(gt, "black ball", [*gap[0], z])
    assert _check(task, gt, pos)
    assert _check(task, gt, [*(gap[0] + [0.01, 0.0]), z])
    assert not _check(task, gt, [*(gap[0] + [0.03, 0.0]), z])  # 3 cm off
    assert not _check(task, gt, [*(gap[0] + [0.0, -0.03]), z])


def test_pattern_gap_of_unshuffled_scenes_matches_the_scene_files(gts) -> None:
    # the scene files' comments state the gaps of the generated lattices
    for task, scene, expect in [("pool-triangle", "pool", [0.025, 0.006]), ("pool-x", "pool-x", [0.154, 0.084])]:
        t = TASKS[task]
        obs = np.array([o["position"][:2] for o in gts[(scene, None)]["objects"] if t.success["tag"] in o["tags"]])
        np.testing.assert_allclose(lattice_gaps(obs, pattern_template(t.success["template"]))[0], expect, atol=1e-3)


def _upright_at(gt: dict, xy, level_z: float) -> tuple[np.ndarray, np.ndarray]:
    """The lying bottle's true pose rotated upright (a real goal transform) and stood at (xy, level_z)."""
    m = gt_object(gt, "lying bottle")
    R_now = Rotation.from_quat(m["quaternion"])
    G = np.eye(4)
    G[:3, :3] = R_now.inv().as_matrix()  # world-frame rotation that undoes the lying orientation
    h = m["shape"]["height"]
    G[:3, 3] = np.array([*xy, level_z + h / 2]) - G[:3, :3] @ np.asarray(m["position"])
    return predicted_true_pose(m, G)


@pytest.mark.parametrize("seed", [None, 5])
def test_shelf_tasks(gts, seed) -> None:
    gt = gts[("shelf", seed)]
    lower, upper = 0.02, 0.22
    plant, book = gt_object(gt, "plant"), gt_object(gt, "book")
    # near the plant, upright on the upper level
    pos, quat = _upright_at(gt, np.add(plant["position"][:2], [0.0, -0.13]), upper)
    assert np.allclose(Rotation.from_quat(quat).as_matrix()[:, 2], [0, 0, 1], atol=1e-6)
    assert _check("shelf-near-plant", gt, pos, quat)
    lying = gt_object(gt, "lying bottle")["quaternion"]
    assert not _check("shelf-near-plant", gt, pos, lying)  # lying on its side
    upside_down = (Rotation.from_euler("x", 180, degrees=True) * Rotation.from_quat(quat)).as_quat()
    assert not _check("shelf-near-plant", gt, pos, upside_down)
    tilted = (Rotation.from_euler("x", 15, degrees=True) * Rotation.from_quat(quat)).as_quat()
    assert _check("shelf-near-plant", gt, pos, tilted)  # within 20 degrees
    far, _ = _upright_at(gt, [0.2, -0.2], upper)
    assert not _check("shelf-near-plant", gt, far, quat)
    low, _ = _upright_at(gt, np.add(plant["position"][:2], [0.0, -0.13]), lower)
    assert not _check("shelf-near-plant", gt, low, quat)  # near in x-y, but on the other level
    # making a row: next to bottle 3 (y = -0.08) at y = -0.01 on the lower level
    assert _check("shelf-row", gt, _upright_at(gt, [0.19, -0.01], lower)[0], quat)
    assert not _check("shelf-row", gt, _upright_at(gt, [0.19, 0.12], lower)[0], quat)  # too far from the row
    assert not _check("shelf-row", gt, _upright_at(gt, [0.14, -0.01], lower)[0], quat)  # off the row's line
    assert not _check("shelf-row", gt, _upright_at(gt, [0.19, -0.01], upper)[0], quat)  # other level
    # in front of the book (the robot stands at -x)
    bx = np.asarray(book["aabb_min"])[0]
    assert _check("shelf-front-of-book", gt, _upright_at(gt, [bx - 0.035, book["position"][1]], lower)[0], quat)
    assert not _check("shelf-front-of-book", gt, _upright_at(gt, [0.0, book["position"][1]], 0.0)[0], quat)
    assert not _check("shelf-front-of-book", gt, _upright_at(gt, [bx - 0.035, -0.2], lower)[0], quat)
    # and the bottle as it lies on the table fails all three
    m = gt_object(gt, "lying bottle")
    for t in ("shelf-row", "shelf-front-of-book", "shelf-near-plant"):
        assert not _check(t, gt, m["position"], m["quaternion"])
