"""User names for perceived objects (``dream2real name``): stored with the scan, kept across rebuilds."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from dream2real.cli import main
from dream2real.perception import PerceptionConfig, load_or_build
from dream2real.perception.names import NAMES_FILE, apply_names, parse_assignments, read_names


@pytest.fixture()
def scan_copy(shop_scan, shop_model, tmp_path):
    """A copy of the perceived shopping scan (basic labels) that a test may name."""
    out = tmp_path / "shop"
    shutil.copytree(shop_scan, out)
    return out


def _by_name(model, name):
    return next(o for o in model.objects if o.name == name)


def test_name_command_names_objects_for_every_later_command(scan_copy, capsys):
    model = load_or_build(scan_copy)
    mug = next(o for o in model.objects if "handle" in o.name)
    assert main(["name", str(scan_copy), f"{mug.id}=green mug"]) == 0
    out = capsys.readouterr().out
    assert f"object {mug.id}: green mug" in out and "perceived as" in out
    stored = json.loads((scan_copy / NAMES_FILE).read_text())["names"]
    assert stored[0]["id"] == mug.id and stored[0]["name"] == "green mug"
    rows = json.loads((scan_copy / "scene_model" / "objects.json").read_text())
    row = next(r for r in rows if r["id"] == mug.id)
    assert row["name"] == "green mug" and row["label_source"] == "user" and "handle" in row["description"]
    # parse (reads objects.json) and the pipeline (loads the model) both see the name
    assert main(["parse", str(scan_copy), "put the green mug left of the bowl"]) == 0
    assert json.loads(capsys.readouterr().out)["movable"] == "green mug"
    assert _by_name(load_or_build(scan_copy), "green mug").id == mug.id
    # taken back: perception's name returns
    assert main(["name", str(scan_copy), "--clear", str(mug.id)]) == 0
    assert load_or_build(scan_copy).object(mug.id).name == mug.name
    assert not (scan_copy / NAMES_FILE).exists()


def test_names_survive_a_rebuild_and_follow_the_object(scan_copy, capsys):
    model = load_or_build(scan_copy)
    bowl = next(o for o in model.objects if o.name.endswith("bowl"))
    assert main(["name", str(scan_copy), f"{bowl.id}=fruit bowl"]) == 0
    rebuilt = load_or_build(scan_copy, PerceptionConfig(labels="basic"), rebuild=True)
    assert _by_name(rebuilt, "fruit bowl").id == bowl.id
    # a name whose object is no longer where it was is reported, not given to another object
    data = json.loads((scan_copy / NAMES_FILE).read_text())
    data["names"][0]["centroid"] = [5.0, 5.0, 0.0]
    (scan_copy / NAMES_FILE).write_text(json.dumps(data))
    capsys.readouterr()
    again = load_or_build(scan_copy)
    assert all(o.name != "fruit bowl" for o in again.objects)
    assert "match no object" in capsys.readouterr().err


def test_bad_names_are_refused_and_nothing_is_written(scan_copy, capsys):
    model = load_or_build(scan_copy)
    a, b = model.objects[0], model.objects[1]
    for args, msg in [([f"{a.id}="], "empty"), (["99=cup"], "no object 99"), (["cup"], "ID=NAME"),
                      ([f"{a.id}=123"], "no letters"), ([f"{a.id}=" + "x" * 80], "keep names to"),
                      ([f"{a.id}=thing", f"{b.id}=Thing"], "unique"), ([f"{a.id}={b.name}"], "unique")]:
        assert main(["name", str(scan_copy), *args]) != 0, args
        err = capsys.readouterr().err
        assert msg in err and "Traceback" not in err, (args, err)
        assert not (scan_copy / NAMES_FILE).exists()
    (scan_copy / NAMES_FILE).write_text("{not json")
    assert main(["name", str(scan_copy)]) != 0
    assert "corrupt" in capsys.readouterr().err


def test_listing_and_an_unperceived_scan(scan_copy, tmp_path, capsys):
    assert main(["name", str(scan_copy)]) == 0
    assert "perception's description" in capsys.readouterr().out
    bare = tmp_path / "bare"
    shutil.copytree(scan_copy, bare, ignore=shutil.ignore_patterns("scene_model*"))
    assert main(["name", str(bare), "1=cup"]) != 0
    assert "perceive" in capsys.readouterr().err


def test_apply_names_matches_by_place_when_ids_change(shop_model):
    import copy

    model = copy.deepcopy(shop_model)
    o = model.objects[2]
    c = tuple(float(v) for v in o.centroid)
    from dream2real.perception.names import UserName

    lost = apply_names(model, [UserName(999, "my thing", c)], warn=False)
    assert not lost and o.name == "my thing" and o.label_source == "user"
    apply_names(model, [], warn=False)  # taken back
    assert o.name == shop_model.objects[2].name
    assert parse_assignments(["3=green  mug "]) == {3: "green mug"}
    assert read_names(model.scan_root / "nowhere") == []
    assert np.isfinite(c).all()
