"""One pipeline for every entry point: the commands and the benchmark give the same goal, a scan's perceived
model is reused, and a run folder's config.yaml reproduces its result."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from dream2real.sim.scanner import ScanConfig, scan_scene
from dream2real.sim.scene import load_scene
from dream2real.sim.world import RenderConfig
from tests.helpers import assert_one_line_error, run_cli

APPLE = "put the apple inside the blue and white bowl"
BANANA = "put the banana beside the blue and white bowl"
# goals of these instructions on this scan, computed with the code before the pipeline was unified (one
# wiring per entry point); the same scan, instruction and config must still give them. The banana's was
# moved (to another spot beside the bowl, judged a success) and the apple's by 0.1 mm when perception changed
# in the seventh session (1.2 mm floor height, the table's extent from every view: the models gained points)
PINNED = {APPLE: ([0.117475, 0.119732, 0.049768], ["--grid", "shopping"]),
          BANANA: ([-0.020153, 0.063813, 0.028092], [])}


@pytest.fixture(scope="module")
def shop(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("pipe") / "scan"
    scan_scene(load_scene("shopping"), root, ScanConfig(views=6, width=320, height=240, camera="free", seed=0,
                                                        render=RenderConfig(shadows=False)))
    return root


def _goal(run: Path) -> np.ndarray:
    return np.asarray(json.loads((run / "result.json").read_text())["goal"]["position"])


@pytest.fixture(scope="module")
def perceived(shop: Path) -> Path:
    from dream2real.cli import main

    assert main(["perceive", str(shop), "--labels", "oracle"]) == 0
    return shop


def test_perceive_then_imagine_uses_the_perceived_model(perceived, tmp_path, capsys):
    objects = perceived / "scene_model" / "objects.json"
    before = objects.stat().st_mtime_ns
    code, out, err = run_cli(capsys, "imagine", perceived, APPLE, "--out", tmp_path / "r", "--grid", "shopping")
    assert code == 0, err
    assert out.startswith("apple ->") and "perceiving" not in err
    assert objects.stat().st_mtime_ns == before  # not rebuilt, not overwritten
    cfg = (tmp_path / "r" / "config.yaml").read_text()
    assert "labels: oracle" in cfg  # the record names the options that really built the model


def test_other_perception_options_keep_the_scans_model(perceived, tmp_path, capsys):
    objects = perceived / "scene_model" / "objects.json"
    before = objects.read_bytes()
    code, out, err = run_cli(capsys, "perceive", perceived, "--labels", "basic")
    assert code == 0, err
    assert "perceiving" in err and "labels=basic" in err and "is kept" in err
    assert objects.read_bytes() == before
    alt = list((perceived / "scene_models").glob("*/objects.json"))
    assert len(alt) == 1 and "apple" not in alt[0].read_text()
    # asked again with the same options: reused from its own folder, silently
    code, out, err = run_cli(capsys, "perceive", perceived, "--labels", "basic")
    assert code == 0 and "reused" in out and "perceiving" not in err
    # and the plain command still means the scan's own model
    code, out, err = run_cli(capsys, "perceive", perceived)
    assert code == 0 and "labels: oracle" in out


@pytest.mark.parametrize("instruction", [APPLE, BANANA])
def test_commands_and_benchmark_give_the_pinned_goal(perceived, tmp_path, capsys, instruction):
    pinned, flags = PINNED[instruction]
    code, _, err = run_cli(capsys, "imagine", perceived, instruction, "--out", tmp_path / "cli", *flags)
    assert code == 0, err
    cli = _goal(tmp_path / "cli")
    assert np.allclose(cli, pinned, atol=1e-5), cli
    # the run folder's config reproduces it exactly
    code, _, err = run_cli(capsys, "imagine", perceived, instruction, "--out", tmp_path / "again", "--config",
                           tmp_path / "cli" / "config.yaml")
    assert code == 0, err
    assert np.array_equal(_goal(tmp_path / "again"), cli)
    if instruction == APPLE:  # the benchmark's run of the same task on the same scan (its shopping grid, seed 0)
        from dream2real.benchmark.methods import Variant
        from dream2real.benchmark.runner import GroupJob, RunSpec, run_one
        from dream2real.benchmark.tasks import builtin_tasks
        from dream2real.scan.format import load_scan

        task = next(t for t in builtin_tasks() if t.instruction == APPLE)
        spec = RunSpec(task, Variant("d2r", "oracle-labels", "relations"), 0, 0)
        job = GroupJob("shopping", 0, 0, [spec], str(tmp_path / "bench"))
        row = run_one(job, spec, perceived, load_scan(perceived, check_images=False).ground_truth(), {})
        assert row.status == "ok", row.message
        bench_run = tmp_path / "bench" / row.artefacts
        assert np.array_equal(_goal(bench_run), cli)
        assert (bench_run / "config.yaml").is_file()


def test_config_options_are_checked(perceived, tmp_path, capsys):
    code, _, err = run_cli(capsys, "imagine", perceived, APPLE, "--out", tmp_path / "r", "--set",
                           "imagination.clip.batchsize=4")
    assert_one_line_error(code, err, "unknown config key", "batch_size")
    code, _, err = run_cli(capsys, "imagine", perceived, APPLE, "--out", tmp_path / "r", "--batch-size", "many")
    assert_one_line_error(code, err, "imagination.clip.batch_size", "integer")
    bad = tmp_path / "bad.yaml"
    bad.write_text("imagination: {gird: [1, 2, 3]}\n")
    code, _, err = run_cli(capsys, "imagine", perceived, APPLE, "--out", tmp_path / "r", "--config", bad)
    assert_one_line_error(code, err, "unknown key imagination.gird")
    assert not (tmp_path / "r").exists()


def test_without_privileged_names_the_apple_goes_into_the_bowl(shop: Path, tmp_path: Path, capsys):
    """Weight-free perception names objects by their looks; "the apple" and "the bowl" still ground (through the
    lexicon) and the goal lies inside the bowl (checked against the simulator's pose: evaluation only)."""
    import shutil

    scan = tmp_path / "scan"
    shutil.copytree(shop, scan, ignore=shutil.ignore_patterns("scene_model*"))
    code, out, err = run_cli(capsys, "perceive", scan, "--labels", "basic")
    assert code == 0, err
    assert "dream2real name" in out  # the suggestion to name objects perceived only by their looks
    code, _, err = run_cli(capsys, "imagine", scan, APPLE, "--out", tmp_path / "run")
    assert code == 0, err
    result = json.loads((tmp_path / "run" / "result.json").read_text())
    truth = {o["name"]: o for o in json.loads((scan / "scene.json").read_text())["objects"]}
    assert result["movable"]["name"] == "red round object"  # the apple, as perception measured it
    goal = _goal(tmp_path / "run")
    bowl = np.asarray(truth["bowl"]["position"])
    assert np.linalg.norm(goal[:2] - bowl[:2]) < 0.05, (goal, bowl)
