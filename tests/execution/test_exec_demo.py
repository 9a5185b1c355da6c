"""``dream2real demo``: orchestration with stand-in stages, and the error when a stage is missing."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from dream2real.cli import main
from dream2real.execution import run as run_mod
from dream2real.sim.world import SimWorld
from tests.execution._exec_helpers import BOWL, BOX, observed_surface, small_scene, translation

pytest.importorskip("ompl")


def test_a_failing_stage_is_a_clear_error_and_writes_nothing(tmp_path: Path, capsys, monkeypatch):
    from dream2real.errors import UserError
    from dream2real.pipeline import Pipeline

    def fails(self, scan, rebuild=False):
        raise UserError("no objects found (stand-in)")

    monkeypatch.setattr(Pipeline, "perceive", fails)
    assert main(["demo", "--out", str(tmp_path / "d"), "--fast", "--views", "2"]) == 2
    assert "no objects found" in capsys.readouterr().err
    assert not (tmp_path / "d").exists() and not list(tmp_path.glob(".d*"))


def test_bad_scan_size_is_refused_before_anything_is_written(tmp_path: Path, capsys):
    assert main(["demo", "--out", str(tmp_path / "d"), "--width", "5"]) == 2
    assert "between 16 and 4096 pixels" in capsys.readouterr().err
    assert not (tmp_path / "d").exists()


def test_demo_end_to_end_with_stand_in_stages(tmp_path: Path, capsys, monkeypatch):
    from dream2real.pipeline import Pipeline

    scene_file = tmp_path / "small.yaml"
    scene_file.write_text(yaml.safe_dump({"name": "small", "objects": [BOX, BOWL],
                                          "scan": {"radius": 0.5, "elevations_deg": [60]}}))
    with SimWorld(small_scene()) as world:
        surface = observed_surface(world, "box")
    seen = {}

    def perceive(self, scan_dir, rebuild=False):
        seen["scan"], seen["labels"] = Path(scan_dir), self.config.perception.labels
        obj = SimpleNamespace(id=1, name="box", description="a small box", centroid=surface[0].mean(0),
                              size=np.ptp(surface[0], 0))
        return SimpleNamespace(objects=[obj], config={"labeler": "basic"})

    def parse(self, model, text):
        seen["parse"] = (text, [o.name for o in model.objects], self.config.language.parser)
        return SimpleNamespace(movable=1)

    def imagine(self, model, task, predictor=None, show_progress=None):
        return translation([-0.05, 0.3, 0.0])

    def write(self, result, out, scan, instruction, overwrite=False, figures=True):
        out.mkdir()
        (out / "result.json").write_text(json.dumps({
            "instruction": instruction, "goal": {"transform": result.tolist()},
            "movable": {"id": 1, "name": "box"}, "topk": [result.tolist()]}))

    def write_figures(self, result, out):
        for name in ("heatmap.png", "best.png", "topk.png"):
            (out / name).write_bytes(b"\x89PNG\r\n\x1a\n")

    def view(self, scan, out, run_dir=None):
        seen["view"] = (Path(out).name, Path(run_dir).name)
        Path(out).write_bytes(b"rrd")
        return Path(out), []

    for name, fn in (("perceive", perceive), ("parse", parse), ("imagine", imagine), ("write", write),
                     ("write_figures", write_figures),
                     ("view", view)):
        monkeypatch.setattr(Pipeline, name, fn)
    monkeypatch.setattr(run_mod, "load_movable_surface", lambda *a: (*surface, None))
    out = tmp_path / "demo"
    rc = main(["demo", "--scene", str(scene_file), "put the box beside the bowl", "--out", str(out), "--fast",
               "--views", "2", "--no-gif"])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert seen["parse"] == ("put the box beside the bowl", ["box"], "rules")
    # no privileged names unless asked for: the configured labeller (auto: CLIP where present, else basic), said
    assert seen["labels"] == "auto"
    assert "named by basic (measured shape and colour" in text and "privileged" not in text
    assert (out / "scan" / "scene.json").is_file()
    rec = json.loads((out / "run" / "execution.json").read_text())
    assert rec["outcome"] == "success"
    report = (out / "run" / "report.html").read_text()
    for name in ("before.png", "after.png", "heatmap.png"):
        assert name in report
    # the figures, rendered meanwhile (in a forked process where there is a second core), are all there
    assert all((out / "run" / name).is_file() for name in ("heatmap.png", "best.png", "topk.png"))
    assert "[demo] 5/5" in text and "report:" in text
    if importlib.util.find_spec("rerun") is not None:  # the view extra: the demo writes the 3D recording
        assert seen["view"] == ("view.rrd", "run") and (out / "run" / "view.rrd").is_file() and "3D view:" in text
