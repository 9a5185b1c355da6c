"""The scan format: writer, loader and its one-line errors."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from PIL import Image

from dream2real.errors import ScanError
from dream2real.scan.camera import Intrinsics, backproject, look_at, project
from dream2real.scan.format import Frame, load_scan, write_scan
from tests.helpers import assert_one_line_error, run_cli

INTR = Intrinsics(32, 24, 30.0, 30.0, 15.5, 11.5)


def _frames(n=2):
    rng = np.random.default_rng(0)
    return [Frame(rng.integers(0, 255, (24, 32, 3), dtype=np.uint8), np.full((24, 32), 0.5 + 0.1 * i, np.float32),
                  look_at([0.3 * i, 0.0, 0.6], [0, 0, 0])) for i in range(n)]


@pytest.fixture
def scan_dir(tmp_path):
    return write_scan(tmp_path / "scan", _frames(), INTR)


def test_write_and_load(scan_dir):
    scan = load_scan(scan_dir)
    assert scan.num_views == 2 and scan.intrinsics == INTR
    np.testing.assert_allclose(scan.depth(1), 0.6, atol=1e-3)  # mm quantisation
    np.testing.assert_allclose(scan.poses[1], _frames()[1].pose, atol=1e-8)
    assert not scan.has_masks and not scan.has_ground_truth
    with pytest.raises(ScanError, match="no ground-truth masks"):
        scan.mask(0)


def test_backproject_project_inverse():
    T = look_at([0.2, -0.1, 0.5], [0, 0, 0])
    depth = np.full((24, 32), 0.4, np.float32)
    pts, idx = backproject(depth, INTR, T)
    uv, z = project(pts, INTR, T)
    vs, us = np.divmod(idx, 32)
    np.testing.assert_allclose(uv, np.stack([us, vs], 1), atol=1e-6)
    np.testing.assert_allclose(z, 0.4, atol=1e-6)


def test_look_at_convention():
    T = look_at([0, 0, 1.0], [0, 0, 0])
    np.testing.assert_allclose(T[:3, 2], [0, 0, -1], atol=1e-12)  # optical axis points at the target
    T = look_at([-1.0, 0, 0], [0, 0, 0])
    np.testing.assert_allclose(T[:3, 1], [0, 0, -1], atol=1e-12)  # image down is world down


def _corrupt(scan_dir, how):
    if how == "missing depth":
        (scan_dir / "depth" / "depth_0001.png").unlink()
    elif how == "extra pose":
        rows = (scan_dir / "poses.txt").read_text().splitlines()
        (scan_dir / "poses.txt").write_text("\n".join(rows + rows[:1]) + "\n")
    elif how == "8-bit depth":
        Image.fromarray(np.zeros((24, 32), np.uint8)).save(scan_dir / "depth" / "depth_0000.png")
    elif how == "wrong size":
        Image.fromarray(np.zeros((10, 10, 3), np.uint8)).save(scan_dir / "images" / "rgb_0000.png")
    elif how == "bad camera":
        (scan_dir / "camera.json").write_text("{not json")
    elif how == "camera field":
        cam = json.loads((scan_dir / "camera.json").read_text())
        del cam["fx"]
        (scan_dir / "camera.json").write_text(json.dumps(cam))
    elif how == "non-rigid pose":
        rows = np.loadtxt(scan_dir / "poses.txt")
        rows[0, 0] = 2.0
        np.savetxt(scan_dir / "poses.txt", rows)
    elif how == "nan pose":
        rows = np.loadtxt(scan_dir / "poses.txt")
        rows[1, 3] = np.nan
        np.savetxt(scan_dir / "poses.txt", rows)
    elif how == "corrupt png":
        (scan_dir / "images" / "rgb_0001.png").write_bytes(b"not a png")
    elif how == "no folder":
        shutil.rmtree(scan_dir)
    elif how == "nan intrinsic":
        cam = json.loads((scan_dir / "camera.json").read_text())
        cam["cx"] = float("nan")
        (scan_dir / "camera.json").write_text(json.dumps(cam))
    elif how == "truncated image":
        data = (scan_dir / "images" / "rgb_0001.png").read_bytes()
        (scan_dir / "images" / "rgb_0001.png").write_bytes(data[: len(data) // 2])
    elif how == "reflection":
        rows = np.loadtxt(scan_dir / "poses.txt")
        rows[0, [0, 4, 8]] *= -1  # one axis of the first pose flipped: determinant -1
        np.savetxt(scan_dir / "poses.txt", rows)
    elif how == "word in poses":
        rows = (scan_dir / "poses.txt").read_text().splitlines()
        (scan_dir / "poses.txt").write_text(rows[0] + "\n" + rows[1].replace(rows[1].split()[2], "oops", 1) + "\n")
    elif how == "short pose row":
        rows = (scan_dir / "poses.txt").read_text().splitlines()
        (scan_dir / "poses.txt").write_text(rows[0] + "\n" + " ".join(rows[1].split()[:12]) + "\n")
    elif how == "a file":
        shutil.rmtree(scan_dir)
        scan_dir.write_text("not a folder")


@pytest.mark.parametrize("how, needle", [
    ("missing depth", "depth images"), ("extra pose", "3 poses"), ("8-bit depth", "16-bit"),
    ("wrong size", "camera.json says"), ("bad camera", "not valid json"), ("camera field", "fx"),
    ("non-rigid pose", "orthonormal"), ("nan pose", "finite"), ("corrupt png", "cannot read"),
    ("no folder", "does not exist"), ("nan intrinsic", "cx must be finite"), ("truncated image", "cannot read"),
    ("reflection", "reflection"), ("word in poses", "line 2: 'oops' is not a number"),
    ("short pose row", "line 2: 12 numbers, expected 16"), ("a file", "is a file, not a scan folder"),
])
def test_invalid_scans_give_one_line_errors(scan_dir, how, needle, capsys):
    _corrupt(scan_dir, how)
    with pytest.raises(ScanError) as err:
        load_scan(scan_dir)
    msg = str(err.value)
    assert "\n" not in msg and needle.lower() in msg.lower(), msg
    assert "usecols" not in msg and "numpy" not in msg.lower()  # the user's file's terms, not a library's
    # info checks what perceive will need: the two agree on every scan
    code, _, err_text = run_cli(capsys, "info", scan_dir)
    assert code != 0 and needle.lower() in err_text.lower()


def test_write_scan_is_atomic(tmp_path):
    frames = _frames()
    frames[1] = Frame(frames[1].rgb, np.zeros((5, 5), np.float32), frames[1].pose)  # wrong size
    with pytest.raises(ScanError):
        write_scan(tmp_path / "scan", frames, INTR)
    assert list(tmp_path.iterdir()) == []


def test_cli_reports_output_dir_problems(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    code, _, err = run_cli(capsys, "scan", "--scene", "pool", "--out", tmp_path / "file", "--camera", "free")
    assert_one_line_error(code, err, "is a file")
    code, _, err = run_cli(capsys, "scan", "--scene", "pool", "--out", tmp_path / "a" / "b", "--camera", "free")
    assert_one_line_error(code, err, "does not exist")


def test_info_command(scan_dir, capsys):
    code, out, _ = run_cli(capsys, "info", scan_dir)
    assert code == 0 and "2 views" in out and "32x24" in out
    _corrupt(scan_dir, "missing depth")
    code, _, err = run_cli(capsys, "info", scan_dir)
    assert_one_line_error(code, err, "depth images")


@pytest.mark.filterwarnings("ignore:frames depth")  # the synthetic frames are flat planes, not one surface
def test_transforms_json_round_trips_through_the_nerfstudio_importer(tmp_path):
    """Our transforms.json must read back as the same cameras in nerfstudio's conventions."""
    from dream2real.scan.importers import ImportConfig, import_scan

    src = write_scan(tmp_path / "scan", _frames(3), INTR)
    out = import_scan("nerfstudio", src, tmp_path / "again", ImportConfig())
    a, b = load_scan(src), load_scan(out)
    assert b.intrinsics == a.intrinsics
    np.testing.assert_allclose(b.poses, a.poses, atol=1e-6)
    np.testing.assert_allclose(b.depth(2), a.depth(2), atol=1e-3)
