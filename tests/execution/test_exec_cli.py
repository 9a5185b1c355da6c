"""``dream2real execute`` on a tiny simulated scan, and its bad-input errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from dream2real.cli import main
from dream2real.execution import run as run_mod
from dream2real.scan.camera import Intrinsics, look_at
from dream2real.scan.format import Frame, write_scan
from dream2real.sim.world import SimWorld
from tests.execution._exec_helpers import observed_surface, small_scene, translation

pytest.importorskip("ompl")


@pytest.fixture
def scan_and_run(tmp_path: Path, monkeypatch):
    """A one-view scan with scene.json, a run with a goal, and the box's observed surface as 'perception'."""
    intr = Intrinsics.from_fov(32, 24, 45.0)
    with SimWorld(small_scene()) as world:
        cam = look_at(np.array([0.0, 0.0, 0.8]), np.zeros(3))
        rgb, depth, mask = world.render(intr, cam)
        gt = world.ground_truth()
        surface = observed_surface(world, "box")
    scan = write_scan(tmp_path / "scan", [Frame(rgb, depth, cam, mask)], intr, scene=gt)
    run = tmp_path / "run"
    run.mkdir()
    G = translation([-0.05, 0.3, 0.0])
    result = {"instruction": "put the box beside the bowl", "goal": {"transform": G.tolist()},
              "movable": {"id": 1, "name": "box"}, "topk": [translation([2.0, 0, 0]).tolist(), G.tolist()]}
    (run / "result.json").write_text(json.dumps(result))
    (run / "report.html").write_text("<html><body><h1>imagine</h1></body></html>")
    calls = []

    def fake_surface(scan_root, movable_id, movable_name):
        calls.append((movable_id, movable_name))
        return (*surface, None)

    monkeypatch.setattr(run_mod, "load_movable_surface", fake_surface)
    return scan, run, calls


def test_execute_writes_outputs(scan_and_run, capsys):
    scan, run, calls = scan_and_run
    rc = main(["execute", str(scan), str(run)])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert calls == [(1, "box")]
    rec = json.loads((run / "execution.json").read_text())
    assert rec["outcome"] == "success" and rec["position_error_m"] < 0.02
    assert rec["goals_considered"] == 2 and rec["goals_unreachable"] == 1  # topk's far goal removed
    assert rec["in_success_region"] is True  # "beside the bowl"
    for f in ("before.png", "after.png", "motion.gif", "execution.md", "execution.html"):
        assert (run / f).is_file(), f
    html = (run / "report.html").read_text()
    assert html.count('<section id="execution">') == 1 and "after.png" in html
    assert "outcome: success" in out
    # re-running replaces the section instead of appending a second one
    assert main(["execute", str(scan), str(run), "--no-gif"]) == 0
    assert (run / "report.html").read_text().count('<section id="execution">') == 1


def test_missing_result(scan_and_run, capsys):
    scan, run, _ = scan_and_run
    (run / "result.json").unlink()
    assert main(["execute", str(scan), str(run)]) == 2
    err = capsys.readouterr().err
    assert "imagine result" in err and len(err.strip().splitlines()) == 1
    assert not (run / "execution.json").exists()


def test_scan_without_ground_truth(scan_and_run, capsys):
    scan, run, _ = scan_and_run
    (scan / "scene.json").unlink()
    assert main(["execute", str(scan), str(run)]) == 2
    assert "needs a simulated scan" in capsys.readouterr().err


@pytest.mark.parametrize("goal", [[[1, 0], [0, 1]], [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], "x"])
def test_bad_goal_transform(scan_and_run, capsys, goal):
    scan, run, _ = scan_and_run
    data = json.loads((run / "result.json").read_text())
    data["goal"]["transform"] = goal
    (run / "result.json").write_text(json.dumps(data))
    assert main(["execute", str(scan), str(run)]) == 2
    assert "goal.transform" in capsys.readouterr().err


def test_missing_run_folder(scan_and_run, capsys):
    scan, run, _ = scan_and_run
    assert main(["execute", str(scan), str(run / "nope")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_unknown_grasp_planner(scan_and_run, capsys):
    scan, run, _ = scan_and_run
    assert main(["execute", str(scan), str(run), "--grasp-planner", "magic"]) == 2
    assert "unknown grasp planner" in capsys.readouterr().err
    assert main(["execute", str(scan), str(run), "--hand", "claw"]) == 2
    err = capsys.readouterr().err
    assert "unknown hand back-end 'claw'" in err and "parallel-jaw, suction" in err
    assert not (run / "execution.json").exists()  # nothing half-written
    # a planner for the other hand: one line saying which to pass
    assert main(["execute", str(scan), str(run), "--hand", "parallel-jaw", "--grasp-planner", "suction"]) == 2
    assert "--grasp-planner antipodal" in capsys.readouterr().err


def test_read_result_imagine_format(tmp_path: Path):
    """imagine writes the goal *pose* of the object frame (world axes at the scanned centroid) and its motion."""
    c = np.array([0.1, -0.2, 0.03])
    motion = translation([0.05, 0.3, 0.0])
    pose = motion @ translation(c)  # the object frame moved by the motion
    alt = translation([0.0, 0.25, 0.01]) @ translation(c)
    data = {"movable": {"id": 3, "name": "apple"}, "task": {"instruction": "put the apple in the bowl"},
            "goal": {"transform": pose.tolist(), "motion": motion.tolist(), "scanned_centroid": c.tolist()},
            "top": [{"position": pose[:3, 3].tolist(), "quaternion": [0, 0, 0, 1]},
                    {"position": alt[:3, 3].tolist(), "quaternion": [0, 0, 0, 1]}]}
    (tmp_path / "result.json").write_text(json.dumps(data))
    inp = run_mod.read_result(tmp_path)
    assert len(inp.goals) == 2  # the best top entry is the goal itself
    assert np.allclose(inp.goals[0], motion)
    assert np.allclose(inp.goals[1], translation([0.0, 0.25, 0.01]))
    assert inp.movable_id == 3 and inp.instruction == "put the apple in the bowl"
    del data["goal"]["motion"]  # the pose alone is converted with the scanned centroid
    (tmp_path / "result.json").write_text(json.dumps(data))
    assert np.allclose(run_mod.read_result(tmp_path).goals[0], motion)
