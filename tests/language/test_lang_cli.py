"""`dream2real parse`."""

from __future__ import annotations

import json

import pytest

from dream2real.cli import main

OBJECTS = [
    {"id": 1, "name": "apple", "description": "an apple", "centroid": [0.1, 0.0, 0.03], "size": [0.07, 0.07, 0.07]},
    {"id": 2, "name": "bowl", "description": "a blue and white bowl"},
    {"id": 3, "name": "basket", "description": "a wicker basket"},
]


@pytest.fixture
def scan(tmp_path):
    d = tmp_path / "scan"
    (d / "scene_model").mkdir(parents=True)
    (d / "scene_model" / "objects.json").write_text(json.dumps({"objects": OBJECTS}))
    return d


def test_prints_taskspec_json(scan, capsys):
    assert main(["parse", str(scan), "put the apple inside the bowl"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["movable"] == "apple" and out["relevant"] == ["bowl"] and out["distractors"] == ["basket"]
    assert out["goal_caption"] == "an apple inside a blue and white bowl"
    assert out["normalising_caption"] == "an apple and a blue and white bowl"
    assert out["relation"] == {"type": "inside", "references": ["bowl"], "reference_ids": [2]}


def test_warnings_go_to_stderr_and_out_file(scan, tmp_path, capsys):
    out_file = tmp_path / "task.json"
    assert main(["parse", str(scan), "put the aple in the bowl", "--out", str(out_file)]) == 0
    cap = capsys.readouterr()
    assert 'read "aple" as "apple"' in cap.err
    assert json.loads(out_file.read_text()) == json.loads(cap.out)


def test_objects_override(tmp_path, capsys):
    objs = tmp_path / "objs.json"
    objs.write_text(json.dumps(OBJECTS))
    assert main(["parse", str(tmp_path / "no-scan"), "put the apple in the basket", "--objects", str(objs)]) == 0
    assert json.loads(capsys.readouterr().out)["relevant"] == ["basket"]


def test_no_scene_model_says_run_perceive(tmp_path, capsys):
    (tmp_path / "scan").mkdir()
    assert main(["parse", str(tmp_path / "scan"), "put the apple in the bowl"]) == 2
    err = capsys.readouterr().err
    assert "dream2real perceive" in err and err.count("\n") == 1


@pytest.mark.parametrize("text, needle", [
    ("put the pear in the bowl", 'no object in the scene matches "pear"; objects: apple, bowl, basket'),
    ("put the apple", "no goal"),
])
def test_bad_instructions_are_one_line_errors(scan, capsys, text, needle):
    assert main(["parse", str(scan), text]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1 and "Traceback" not in err


def test_missing_scan_and_bad_objects(tmp_path, capsys):
    assert main(["parse", str(tmp_path / "nope"), "put the apple in the bowl"]) == 2
    assert "does not exist" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text("[{")
    assert main(["parse", str(tmp_path), "x", "--objects", str(bad)]) == 2
    assert "not valid JSON" in capsys.readouterr().err


def test_help_lists_parse(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    assert "parse" in capsys.readouterr().out
