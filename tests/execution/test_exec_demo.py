"""``dream2real demo``: orchestration with stand-in stages, and the error when a stage is missing."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from dream2real.cli import main
from dream2real.cli.commands import demo
from dream2real.execution import run as run_mod
from dream2real.sim.world import SimWorld
from tests.execution._exec_helpers import BOWL, BOX, observed_surface, small_scene, translation

pytest.importorskip("ompl")


def test_missing_stage_is_a_clear_error(tmp_path: Path, capsys, monkeypatch):
    from dream2real.errors import UserError

    def missing():
        raise UserError("the demo needs every pipeline stage, but these are not available: imagination (x)")

    monkeypatch.setattr(demo, "_pipeline", missing)
    assert main(["demo", "--out", str(tmp_path / "d")]) == 2
    assert "not available" in capsys.readouterr().err
    assert not (tmp_path / "d").exists()


def test_demo_end_to_end_with_stand_in_stages(tmp_path: Path, capsys, monkeypatch):
    scene_file = tmp_path / "small.yaml"
    scene_file.write_text(yaml.safe_dump({"name": "small", "objects": [BOX, BOWL],
                                          "scan": {"radius": 0.5, "elevations_deg": [60]}}))
    with SimWorld(small_scene()) as world:
        surface = observed_surface(world, "box")
    seen = {}

    class Cfg:
        def __init__(self, **kw):
            seen.setdefault("cfg", []).append(kw)

    def load_or_build(scan_dir, cfg):
        seen["scan"] = Path(scan_dir)
        obj = SimpleNamespace(id=1, name="box", description="a small box", centroid=surface[0].mean(0),
                              size=np.ptp(surface[0], 0))
        return SimpleNamespace(objects=[obj])

    def parse_instruction(text, objects, parser):
        seen["parse"] = (text, [o.name for o in objects], parser)
        return SimpleNamespace(movable=objects[0])

    def imagine(model, task, cfg):
        return translation([-0.05, 0.3, 0.0])

    def write_run(result, out):
        out.mkdir()
        (out / "result.json").write_text(json.dumps({
            "instruction": "put the box beside the bowl", "goal": {"transform": result.tolist()},
            "movable": {"id": 1, "name": "box"}, "topk": [result.tolist()]}))
        (out / "heatmap.png").write_bytes(b"\x89PNG\r\n\x1a\n")

    monkeypatch.setattr(demo, "_pipeline", lambda: (Cfg, load_or_build, parse_instruction,
                                                    lambda *a: SimpleNamespace(name=a[1]), Cfg, imagine, write_run))
    monkeypatch.setattr(run_mod, "load_movable_surface", lambda *a: surface)
    out = tmp_path / "demo"
    rc = main(["demo", "--scene", str(scene_file), "put the box beside the bowl", "--out", str(out), "--fast",
               "--views", "2", "--no-gif"])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert seen["parse"] == ("put the box beside the bowl", ["box"], "rules")
    assert seen["cfg"][0] == {"labels": "oracle"}  # simulated scan: the simulator's labels name the objects
    assert (out / "scan" / "scene.json").is_file()
    rec = json.loads((out / "run" / "execution.json").read_text())
    assert rec["outcome"] == "success"
    report = (out / "run" / "report.html").read_text()
    for name in ("before.png", "after.png", "heatmap.png"):
        assert name in report
    assert "[demo] 5/5" in text and "report:" in text
