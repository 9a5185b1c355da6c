"""The open benchmark: scene and episode generators, witnesses, the physics judge, the suite files."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from dream2real.benchmark.open.episodes import CATEGORIES, generate_episodes
from dream2real.benchmark.open.judge import _surface, judge_episode, match_object
from dream2real.benchmark.open.physics import Settler
from dream2real.benchmark.open.scenes import generate_scene
from dream2real.benchmark.open.suite import SPLITS, _ground_truth, build_suite, scene_seeds, select_episodes
from dream2real.benchmark.success import evaluate, gt_object, pose_matrix
from dream2real.errors import UserError
from dream2real.sim.scene import parse_scene
from dream2real.sim.shuffle import footprints_overlap
from tests.helpers import assert_one_line_error, run_cli

SEEDS = (0, 1, 4)  # dev-split scenes: a tabletop, a cluttered one, one with furniture


@pytest.fixture(scope="module")
def scenes() -> dict[int, tuple[dict, dict, dict]]:
    out = {}
    for seed in SEEDS:
        data, info = generate_scene(seed)
        out[seed] = (data, info, _ground_truth(data))
    return out


@pytest.fixture(scope="module")
def episodes(scenes) -> dict[int, list]:
    return {seed: generate_episodes(gt, info, data["name"]) for seed, (data, info, gt) in scenes.items()}


def test_splits_are_disjoint_and_validated() -> None:
    assert not set(SPLITS["dev"]) & set(SPLITS["test"])
    assert not (set(SPLITS["dev"]) | set(SPLITS["test"])) & set(SPLITS["dev2"])  # every split disjoint
    assert scene_seeds("dev", 3) == [0, 1, 2]
    with pytest.raises(UserError, match="unknown split"):
        scene_seeds("train")


def test_scene_generation_is_deterministic_and_valid(scenes) -> None:
    for seed, (data, info, _) in scenes.items():
        again, info2 = generate_scene(seed)
        assert again == data and info2 == info
        spec = parse_scene(data, data["name"])  # the same format users write
        assert all(o.shuffle == "none" for o in spec.objects)  # the benchmark must not move anything
        assert not footprints_overlap(spec, margin=-0.002), footprints_overlap(spec)
        assert spec.scan.azimuth_center_deg == 180  # the first view is from the robot's side
        assert len(spec.objects) >= 3
    assert generate_scene(2)[0] != scenes[0][0]


def test_scenes_vary_across_seeds() -> None:
    kinds, furniture, patterns = set(), 0, 0
    for seed in range(20):
        data, info = generate_scene(seed)
        kinds |= {o["shape"]["type"] for o in data["objects"]}
        furniture += info["furniture"] is not None
        patterns += info["pattern"] is not None
    assert len(kinds) >= 15 and furniture >= 1 and patterns >= 1


def test_every_episode_has_a_settled_witness_and_is_not_already_true(scenes, episodes) -> None:
    n = 0
    for seed, eps in episodes.items():
        gt = scenes[seed][2]
        assert len({e.instruction for e in eps}) == len(eps)
        with Settler(gt) as settler:
            for e in eps:
                assert e.category in CATEGORIES
                m = gt_object(gt, e.movable)
                start = evaluate(e.success, gt, e.movable, np.asarray(m["position"]), np.asarray(m["quaternion"]))
                assert not start.success, e.instruction
                w = e.witness
                s = settler.settle(e.movable, np.asarray(w["position"]), np.asarray(w["quaternion"]))
                assert evaluate(e.success, gt, e.movable, s.position, s.quaternion).success, e.instruction
                n += 1
    assert n >= 15  # about 20 episodes in this slice


def test_settler_measures_penetration_and_settling(scenes) -> None:
    gt = scenes[0][2]
    loose = next(o for o in gt["objects"] if not o["fixed"])
    pos, quat = np.asarray(loose["position"], float), np.asarray(loose["quaternion"], float)
    with Settler(gt) as settler:
        sunk = settler.settle(loose["name"], pos - [0, 0, 0.01], quat)
        dropped = settler.settle(loose["name"], pos + [0, 0, 0.05], quat)
    assert sunk.penetration > 0.005
    assert 0.03 < dropped.settle_distance < 0.08 and dropped.penetration == 0.0


def _fake_model(gt: dict, name: str) -> SimpleNamespace:
    from scipy.spatial.transform import Rotation

    o = gt_object(gt, name)
    import json

    pts = _surface(json.dumps(o["shape"], sort_keys=True))[::7]
    pts = pts @ Rotation.from_quat(o["quaternion"]).as_matrix().T + np.asarray(o["position"])
    return SimpleNamespace(objects=[SimpleNamespace(id=3, points=pts)])


def test_judge_applies_the_goal_to_the_object_actually_moved(scenes, episodes) -> None:
    seed = next(s for s, eps in episodes.items() if eps and sum(not o["fixed"] for o in scenes[s][2]["objects"]) > 1)
    gt, e = scenes[seed][2], episodes[seed][0]
    task = SimpleNamespace(movable=e.movable, success=e.success)
    m = gt_object(gt, e.movable)
    goal = pose_matrix(np.asarray(e.witness["position"]), np.asarray(e.witness["quaternion"]))
    motion = goal @ np.linalg.inv(pose_matrix(np.asarray(m["position"]), np.asarray(m["quaternion"])))
    other = next(o["name"] for o in gt["objects"] if o["name"] != e.movable and not o["fixed"])
    assert match_object(_fake_model(gt, other).objects[0].points, gt)[0] == other
    with Settler(gt) as settler:
        ok, detail = judge_episode(task, gt, _fake_model(gt, e.movable), 3, motion, settler)
        assert ok and detail["moved_object"] == e.movable and "settle_distance" in detail
        ok, detail = judge_episode(task, gt, _fake_model(gt, other), 3, motion, settler)
        assert not ok and detail["cause"] == "wrong object"
        ok, detail = judge_episode(task, gt, _fake_model(gt, e.movable), 3, np.eye(4), settler)
        assert not ok and detail["cause"] == "wrong pose"


def test_suite_files_are_written_reused_and_selectable(tmp_path) -> None:
    tasks = build_suite("dev", tmp_path, limit=1, quiet=True)
    assert tasks and all(t.category in CATEGORIES for t in tasks)
    assert (tmp_path / "scenes" / "open-0000.yaml").is_file()
    stamp = (tmp_path / "episodes.yaml").stat().st_mtime_ns
    again = build_suite("dev", tmp_path, limit=1, quiet=True)
    assert [t.name for t in again] == [t.name for t in tasks]
    assert (tmp_path / "episodes.yaml").stat().st_mtime_ns == stamp
    assert select_episodes(tasks, [tasks[0].name]) == [tasks[0]]
    assert select_episodes(tasks, ["open-0000"]) == tasks
    with pytest.raises(UserError, match="no episode or scene"):
        select_episodes(tasks, ["open-9999"])


def test_bench_runs_a_slice_of_the_open_suite_and_rejudges_it(capsys, tmp_path) -> None:
    import sqlite3

    out = tmp_path / "bench"
    argv = ["bench", "--scenes", "2", "--methods", "d2r", "--views", "10", "--width", "320", "--height", "240",
            "--grid", "30x30x3", "--out", out]
    code, stdout, err = run_cli(capsys, *argv)
    assert code == 0, err
    assert "Success per category" in stdout and "failures by cause" in stdout
    tasks = build_suite("dev", out / "suite" / "dev", limit=2, quiet=True)
    con = sqlite3.connect(out / "results.sqlite")
    rows = con.execute("SELECT task, status, success, detail FROM runs").fetchall()
    con.close()
    assert sorted(r[0] for r in rows) == sorted(t.name for t in tasks)
    import json

    for _, status, success, detail in rows:
        d = json.loads(detail)
        assert status == "ok" and (success or d.get("cause")), d
        if "settle_distance" in d:
            assert d["moved_object"] and "penetration" in d
    code, _, err = run_cli(capsys, *argv, "--reevaluate")
    assert code == 0 and "re-judged" in err
    con = sqlite3.connect(out / "results.sqlite")
    after = {r[0]: r[1] for r in con.execute("SELECT task, success FROM runs")}
    con.close()
    assert after == {r[0]: r[2] for r in rows}


def test_bench_refuses_bad_suite_options(capsys, tmp_path) -> None:
    code, _, err = run_cli(capsys, "bench", "--split", "train", "--out", tmp_path / "b")
    assert_one_line_error(code, err, "unknown split")
    code, _, err = run_cli(capsys, "bench", "--sensor", "lidar", "--out", tmp_path / "b")
    assert_one_line_error(code, err, "unknown sensor")
    assert not (tmp_path / "b").exists()


def test_the_scan_sees_the_whole_scene(scenes) -> None:
    """Every object lies wholly inside the first (scoring) view, which looks from the robot's side."""
    from dream2real.scan.camera import Intrinsics, project
    from dream2real.sim.scanner import hemisphere_trajectory

    intr = Intrinsics.from_fov(480, 360, 45.0)  # the benchmark's scans
    for data, _, gt in scenes.values():
        spec = parse_scene(data, data["name"])
        first = hemisphere_trajectory(spec.scan, 16, np.random.default_rng(0), 3.0)[0]
        assert first[0, 3] < spec.scan.center[0]  # the camera is on the robot's (-x) side
        for o in gt["objects"]:
            corners = np.array([[x, y, z] for x in (o["aabb_min"][0], o["aabb_max"][0])
                                for y in (o["aabb_min"][1], o["aabb_max"][1])
                                for z in (o["aabb_min"][2], o["aabb_max"][2])])
            uv, depth = project(corners, intr, first)
            assert (depth > 0).all()
            assert (uv[:, 0] >= -2).all() and (uv[:, 0] <= intr.width + 2).all(), (data["name"], o["name"])
            assert (uv[:, 1] >= -2).all() and (uv[:, 1] <= intr.height + 2).all(), (data["name"], o["name"])
