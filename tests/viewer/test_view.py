"""``dream2real view``: the recording of a scan and of an executed run, read back with rerun's own reader."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from dream2real.sim.scanner import ScanConfig, scan_scene
from dream2real.sim.scene import load_scene
from dream2real.sim.world import RenderConfig
from dream2real.viewer import heat_cloud, recording_entities
from tests.helpers import assert_one_line_error, optional_module, run_cli

APPLE = "put the apple inside the blue and white bowl"


def _values(path: Path, entity: str, component: str) -> list:
    """The logged values of one component of one entity (every row, flattened)."""
    from rerun.chunk import RrdReader

    out: list = []
    for chunk in RrdReader(str(path)).store().stream():
        if chunk.entity_path != entity:
            continue
        batch = chunk.to_record_batch()
        if component in batch.schema.names:
            for cell in batch.column(component).to_pylist():
                out.extend(cell or [])
    return out


@pytest.fixture(scope="module")
def executed(tmp_path_factory) -> tuple[Path, Path]:
    optional_module("rerun", "view")
    optional_module("ompl", "plan")
    from dream2real.cli import main

    root = tmp_path_factory.mktemp("view")
    scan = root / "scan"
    scan_scene(load_scene("shopping"), scan, ScanConfig(views=4, width=320, height=240, camera="free", seed=0,
                                                        render=RenderConfig(shadows=False)))
    run = root / "run"
    assert main(["perceive", str(scan), "--labels", "oracle"]) == 0
    assert main(["imagine", str(scan), APPLE, "--out", str(run), "--grid", "24x24x4"]) == 0
    main(["execute", str(scan), str(run), "--no-gif"])  # the outcome does not matter here, only its record
    return scan, run


def test_view_of_a_scan(executed, tmp_path, capsys):
    scan, _ = executed
    out = tmp_path / "scan.rrd"
    code, stdout, err = run_cli(capsys, "view", scan, "--out", out)
    assert code == 0, err
    assert "4 cameras, 11 objects" in stdout
    ents = recording_entities(out)
    assert sum(e.startswith("/world/cameras/") for e in ents) == 4
    assert "/world/candidates" not in ents and "/world/goal" not in ents
    names = {o["id"]: o["name"] for o in json.loads((scan / "scene_model" / "objects.json").read_text())}
    labels = {lab for oid, name in names.items()
              for lab in _values(out, f"/world/objects/{oid:03d}_{name.replace(' ', '_')}/box", "Boxes3D:labels")}
    assert labels == {f"{oid}: {name}" for oid, name in names.items()}
    poses = np.asarray(json.loads((scan / "scene_model" / "model.json").read_text())["poses"])
    t0 = _values(out, "/world/cameras/0000", "Transform3D:translation")
    assert np.allclose(t0, poses[0][:3, 3], atol=1e-5)


def test_view_of_an_executed_run(executed, capsys):
    scan, run = executed
    code, stdout, err = run_cli(capsys, "view", run)
    assert code == 0, err
    rrd = run / "view.rrd"
    assert "candidates, goal, tool path" in stdout and rrd.is_file()
    result = json.loads((run / "result.json").read_text())
    goal = np.asarray(result["goal"]["transform"])
    assert np.allclose(_values(rrd, "/world/goal", "Transform3D:translation"), goal[:3, 3], atol=1e-6)
    with np.load(run / "scores.npz") as z:
        pos, val = heat_cloud({k: z[k] for k in z.files})
        # cells with a scored valid pose (the coarse-to-fine search leaves the others unscored, NaN)
        n_cells = int((z["valid"] & np.isfinite(z["smoothed"])).any(axis=3).sum())
    cloud = np.asarray(_values(rrd, "/world/candidates", "Points3D:positions"))
    assert len(cloud) == len(pos) == n_cells and np.allclose(cloud, pos, atol=1e-6)
    # the best cell of the heat cloud is where the goal is
    assert np.linalg.norm(pos[val.argmax()] - goal[:3, 3]) < 0.05
    path = json.loads((run / "execution.json").read_text())["tool_path"]
    logged = np.asarray(_values(rrd, "/world/execution/tool_path", "LineStrips3D:strips")[0])
    assert len(path) > 10 and np.allclose(logged, path, atol=1e-6)


def test_heat_cloud_keeps_the_best_valid_rotation():
    xs, ys, zs = np.array([0.0, 1.0]), np.array([0.0]), np.array([0.5])
    scores = np.array([[[[0.2, 0.9]]], [[[0.4, 0.1]]]])  # (2, 1, 1, 2)
    valid = np.array([[[[True, False]]], [[[False, False]]]])  # cell 0: only rotation 0; cell 1: none
    pos, val = heat_cloud({"smoothed": scores, "scores": scores, "valid": valid, "xs": xs, "ys": ys, "zs": zs,
                           "low": np.array([-0.1, -0.3])})
    assert pos.tolist() == [[0.0, 0.0, 0.6]] and val.tolist() == [1.0]


@pytest.mark.parametrize("make, needle", [
    (lambda p: p, "neither a scan"),
    (lambda p: p / "missing", "is not a folder"),
])
def test_view_bad_input(tmp_path, capsys, make, needle):
    code, _, err = run_cli(capsys, "view", make(tmp_path))
    assert_one_line_error(code, err, needle)


def test_view_of_a_run_whose_scan_moved(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    (run / "result.json").write_text("{}")
    (run / "config.yaml").write_text(f"config: {{}}\ninputs: {{scan: {tmp_path / 'gone'}, instruction: x}}\n")
    code, _, err = run_cli(capsys, "view", run)
    assert_one_line_error(code, err, "is not there any more", "--scan")
    assert not (run / "view.rrd").exists()
