"""Outputs never touch inputs: every command refuses an output that is, holds or lies inside what it reads, and
--overwrite replaces only folders dream2real wrote (they carry its marker)."""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import pytest
import yaml

from dream2real.cli import main
from dream2real.utils.io import MARKER, atomic_output_dir, check_output_dir


def _digest(root: Path) -> str:
    """A fingerprint of every file under ``root`` (names and bytes), to show nothing changed."""
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        h.update(str(p.relative_to(root)).encode())
        if p.is_file():
            h.update(p.read_bytes())
    return h.hexdigest()


@pytest.fixture(scope="module")
def scan(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("safety") / "scan"
    assert main(["scan", "--scene", "shopping", "--out", str(out), "--views", "1", "--width", "64",
                 "--height", "48", "--no-shadows"]) == 0
    return out


def _refused(capsys, argv: list[str], *protected: Path, msg: str = "never writes over or into") -> None:
    before = [_digest(p) if p.is_dir() else p.read_bytes() for p in protected]
    assert main(argv) != 0, argv
    err = capsys.readouterr().err
    assert msg in err and "Traceback" not in err, err
    after = [_digest(p) if p.is_dir() else p.read_bytes() for p in protected]
    assert before == after, f"{argv} changed an input"


def test_imagine_never_writes_over_or_into_its_scan(scan, tmp_path, capsys):
    for out in (scan, scan / "images", scan / "runs" / "r1", scan.parent):
        _refused(capsys, ["imagine", str(scan), "put the apple in the bowl", "--out", str(out), "--overwrite"], scan)


def test_parse_never_writes_into_its_scan_and_says_what_is_missing(scan, tmp_path, capsys):
    objects = tmp_path / "objects.json"
    objects.write_text('[{"id": 1, "name": "apple"}, {"id": 2, "name": "bowl"}]')
    _refused(capsys, ["parse", str(scan), "put the apple in the bowl", "--objects", str(objects), "--out",
                      str(scan / "camera.json")], scan)
    _refused(capsys, ["parse", str(scan), "put the apple in the bowl", "--objects", str(objects), "--out",
                      str(objects)], objects)
    _refused(capsys, ["parse", str(scan), "put the apple in the bowl", "--objects", str(objects), "--out",
                      str(tmp_path / "missing" / "t.json")], scan, msg="does not exist")
    assert main(["parse", str(scan), "put the apple in the bowl", "--objects", str(objects), "--out",
                 str(tmp_path / "t.json")]) == 0
    assert (tmp_path / "t.json").is_file()


def test_import_never_writes_over_its_source(tmp_path, capsys):
    from tests.scan.test_importers import write_folder

    src = write_folder(tmp_path / "capture")
    _refused(capsys, ["import", "folder", str(src), "--out", str(src), "--overwrite"], src)
    _refused(capsys, ["import", "folder", str(src), "--out", str(src / "scan"), "--overwrite"], src)
    _refused(capsys, ["import", "folder", str(src), "--out", str(tmp_path), "--overwrite"], src)


def test_scan_and_demo_never_replace_their_scene_file(tmp_path, capsys):
    folder = tmp_path / "scenes"
    folder.mkdir()
    scene = folder / "mine.yaml"
    scene.write_text(yaml.safe_dump({"name": "mine", "objects": [
        {"name": "box", "description": "a box", "shape": {"type": "box", "extents": [0.05, 0.05, 0.05]},
         "position": [0.0, 0.3, 0.025]}]}))
    _refused(capsys, ["scan", "--scene", str(scene), "--out", str(folder), "--overwrite"], folder)
    _refused(capsys, ["demo", "--scene", str(scene), "--out", str(folder), "--overwrite", "put the box left"],
             folder)


def test_execute_and_bench_keep_to_their_own_folders(scan, tmp_path, capsys):
    _refused(capsys, ["execute", str(scan), str(scan)], scan, msg="")
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine")
    _refused(capsys, ["bench", "--suite", "paper", "--tasks", "apple-in-bowl", "--out", str(mine)], mine,
             msg="not a benchmark folder")


def test_overwrite_replaces_only_dream2reals_own_folders(tmp_path):
    from dream2real.errors import OutputExistsError

    theirs = tmp_path / "theirs"
    theirs.mkdir()
    (theirs / "thesis.tex").write_text("years of work")
    with pytest.raises(OutputExistsError, match="not written by dream2real"):
        check_output_dir(theirs, overwrite=True)
    ours = tmp_path / "ours"
    with atomic_output_dir(ours) as tmp:
        (tmp / "a.txt").write_text("1")
    assert (ours / MARKER).is_file()
    with atomic_output_dir(ours, overwrite=True) as tmp:  # ours: replaced
        (tmp / "b.txt").write_text("2")
    assert (ours / "b.txt").is_file() and not (ours / "a.txt").exists()
    shutil.rmtree(ours)
    assert (theirs / "thesis.tex").read_text() == "years of work"


def test_sizes_a_user_can_mistype_are_refused_with_the_limit(scan, tmp_path, capsys):
    for argv, needle in [
        (["scan", "--scene", "shopping", "--out", str(tmp_path / "s"), "--views", "100000000"], "1 to 1000 views"),
        (["scan", "--scene", "shopping", "--out", str(tmp_path / "s"), "--width", "100000"], "16 to 4096"),
        (["imagine", str(scan), "put the apple in the bowl", "--out", str(tmp_path / "r"), "--grid",
          "100000x100000x10"], "at most 50 million"),
        (["imagine", str(scan), "put the apple in the bowl", "--out", str(tmp_path / "r"), "--device", "cuda:7"],
         "--device cuda:7"),
        (["demo", "", "--out", str(tmp_path / "d")], "empty"),
    ]:
        assert main(argv) != 0, argv
        err = capsys.readouterr().err
        assert needle in err and "Traceback" not in err, (argv, err)
        assert not (tmp_path / "s").exists() and not (tmp_path / "r").exists() and not (tmp_path / "d").exists()
