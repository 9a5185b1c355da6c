"""The realistic sensor model: depth noise, quantisation, dropout, pose error, and scans made with it."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dream2real.errors import UserError
from dream2real.scan.camera import look_at
from dream2real.scan.format import check_pose, load_scan
from dream2real.sim.sensor import SensorConfig, apply_depth_model, perturb_pose
from tests.helpers import assert_one_line_error, run_cli

FX = 600.0
REAL = SensorConfig.preset("realistic")
NO_DROPOUT = replace(REAL, edge_dropout=0.0, dark_dropout=0.0, shiny_dropout=0.0)


def grey(h: int, w: int, value: int = 128) -> np.ndarray:
    return np.full((h, w, 3), value, np.uint8)


def textured(h: int, w: int, seed: int = 0) -> np.ndarray:
    """Saturated mid-bright colours: neither dark nor a specular highlight."""
    rng = np.random.default_rng(seed)
    rgb = np.zeros((h, w, 3), np.uint8)
    rgb[..., 0] = rng.integers(120, 220, (h, w))
    rgb[..., 1] = rng.integers(60, 160, (h, w))
    rgb[..., 2] = rng.integers(20, 60, (h, w))
    return rgb


def test_presets_and_validation():
    assert SensorConfig() == SensorConfig.preset("ideal")
    r = SensorConfig.preset("realistic")
    assert r.depth == "realistic" and r.pose_error_mm == 3.0 and r.pose_error_deg == 0.3
    assert r.noise_coeff == pytest.approx(0.002) and r.disparity_step == pytest.approx(0.08)
    assert (r.edge_dropout, r.dark_dropout, r.shiny_dropout) == (0.6, 0.5, 0.3)
    with pytest.raises(UserError, match="ideal, realistic"):
        SensorConfig.preset("kinect")
    with pytest.raises(UserError):
        SensorConfig(edge_dropout=1.5)
    with pytest.raises(UserError):
        SensorConfig(pose_error_mm=-1)
    with pytest.raises(UserError):
        SensorConfig(depth="noisy")
    assert r.with_pose_error(mm=0).pose_error_mm == 0 and r.with_pose_error(mm=0).pose_error_deg == 0.3


def test_ideal_is_an_exact_no_op():
    rng_data = np.random.default_rng(1)
    depth = rng_data.uniform(0.2, 2.0, (30, 40)).astype(np.float32)
    depth[:5] = 0.0
    rgb = rng_data.integers(0, 256, (30, 40, 3)).astype(np.uint8)
    T = look_at(np.array([0.3, -0.2, 0.5]), np.zeros(3))
    ideal = SensorConfig()
    rng = np.random.default_rng(5)
    out = apply_depth_model(depth, rgb, FX, ideal, rng)
    assert out.dtype == depth.dtype and np.array_equal(out, depth) and out is not depth
    assert np.array_equal(perturb_pose(T, ideal, rng), T)
    assert rng.random() == np.random.default_rng(5).random()  # nothing drawn
    # realistic depth with zero pose error leaves the pose alone too
    assert np.array_equal(perturb_pose(T, REAL.with_pose_error(0, 0), rng), T)


def test_noise_grows_with_the_square_of_depth():
    h, w = 120, 160
    stds = {}
    for z in (0.4, 0.8):
        depth = np.full((h, w), z, np.float32)
        for name, cfg in (("noise", replace(NO_DROPOUT, disparity_step=0.0)), ("full", NO_DROPOUT)):
            out = apply_depth_model(depth, grey(h, w), FX, cfg, np.random.default_rng(3))
            assert np.all(out > 0)
            assert abs(float(np.mean(out - z))) < 3e-4
            stds[name, z] = float(np.std(out.astype(np.float64) - z))
    assert stds["noise", 0.8] / stds["noise", 0.4] == pytest.approx(4.0, rel=0.12)
    assert stds["full", 0.8] / stds["full", 0.4] == pytest.approx(4.0, rel=0.25)
    assert stds["noise", 0.8] == pytest.approx(0.002 * 0.64, rel=0.1)  # ~1.3 mm at 0.8 m


def test_quantisation_gives_discrete_disparity_levels():
    h, w = 50, 200
    z = np.tile(np.linspace(0.5, 0.53, w, dtype=np.float32), (h, 1))
    cfg = replace(NO_DROPOUT, noise_coeff=0.0)
    out = apply_depth_model(z, grey(h, w), FX, cfg, np.random.default_rng(0)).astype(np.float64)
    levels = np.unique(out)
    assert 20 < len(levels) < 50  # 200 distinct inputs fall on ~30 levels, ~1 mm apart
    k = FX * cfg.baseline_m / out / cfg.disparity_step  # disparity in steps: integers
    np.testing.assert_allclose(k, np.round(k), atol=1e-3)
    step = np.diff(levels)
    expected = levels[:-1] ** 2 * cfg.disparity_step / (FX * cfg.baseline_m)
    np.testing.assert_allclose(step, expected, rtol=0.05)  # dz ~ z^2 * step / (fx * baseline)
    assert np.abs(out - z).max() <= expected.max()


def test_dropout_at_edges_dark_and_shiny_pixels_only():
    h, w = 200, 300
    depth = np.full((h, w), 0.6, np.float32)
    depth[40:160, 20:100] = 0.5  # a box 10 cm in front: its outline is a depth edge
    depth[:, 290:] = 0.0  # no reading already
    rgb = textured(h, w)
    rgb[60:140, 140:200] = 8  # a dark patch on the flat background
    rgb[60:140, 220:280] = 250  # a specular highlight
    cfg = REAL
    out = apply_depth_model(depth, rgb, FX, cfg, np.random.default_rng(11))
    lost = (out == 0) & (depth > 0)
    assert np.all(out[:, 290:] == 0)
    edge = np.zeros((h, w), bool)  # the pixels right next to the jump, on both sides
    edge[40:160, [19, 20, 99, 100]] = True
    edge[[39, 40, 159, 160], 21:99] = True
    assert lost[edge].mean() == pytest.approx(0.6, abs=0.1)
    assert lost[62:138, 142:198].mean() == pytest.approx(0.5, abs=0.06)
    assert lost[62:138, 222:278].mean() == pytest.approx(0.3, abs=0.06)
    assert lost[60:140, 40:80].sum() == 0  # the box's flat, textured face
    assert lost[170:195, 100:280].sum() == 0  # the flat, textured background
    # noise alone never loses a reading
    assert not np.any(apply_depth_model(depth, rgb, FX, NO_DROPOUT, np.random.default_rng(11))[depth > 0] == 0)


def test_a_surface_at_a_grazing_angle_is_not_an_edge():
    """Depth changing fast but smoothly (a plane: 1/z linear in the pixel, here 0.4 m to 1.2 m over 60 rows,
    up to 3 cm a pixel) is not a discontinuity."""
    h, w = 60, 40
    inv = np.linspace(1 / 0.4, 1 / 1.2, h)[:, None] + np.linspace(0, 0.2, w)[None, :]
    depth = (1 / inv).astype(np.float32)
    assert np.abs(np.diff(depth, axis=0)).max() > 0.015  # a fixed neighbour difference would call it an edge
    cfg = replace(SensorConfig(), depth="realistic", edge_dropout=1.0)
    out = apply_depth_model(depth, textured(h, w), FX, cfg, np.random.default_rng(0))
    assert np.array_equal(out, depth)


def test_perturbed_poses_are_rigid_and_off_by_millimetres():
    rng = np.random.default_rng(0)
    T = look_at(np.array([0.4, 0.1, 0.5]), np.array([0.0, 0.0, 0.05]))
    dt, ang, rv = [], [], []
    for i in range(2000):
        P = perturb_pose(T, REAL, rng)
        check_pose(P, f"sample {i}", tol=1e-9)
        assert np.array_equal(P[3], [0, 0, 0, 1])
        dt.append(P[:3, 3] - T[:3, 3])
        r = Rotation.from_matrix(T[:3, :3].T @ P[:3, :3])
        rv.append(np.rad2deg(r.as_rotvec()))
        ang.append(np.rad2deg(r.magnitude()))
    dt, rv, ang = np.array(dt) * 1000, np.array(rv), np.array(ang)
    np.testing.assert_allclose(dt.std(axis=0), 3.0, rtol=0.08)
    np.testing.assert_allclose(rv.std(axis=0), 0.3, rtol=0.08)
    assert np.abs(dt.mean(axis=0)).max() < 0.3 and np.abs(rv.mean(axis=0)).max() < 0.03
    assert np.linalg.norm(dt, axis=1).max() < 20 and ang.max() < 2.0
    assert np.mean(ang) == pytest.approx(0.3 * np.sqrt(8 / np.pi), rel=0.08)  # Maxwell mean


def test_deterministic_for_a_seed():
    h, w = 60, 80
    depth = np.full((h, w), 0.7, np.float32)
    depth[20:40, 20:40] = 0.55
    rgb = textured(h, w)
    rgb[:10] = 5
    T = look_at(np.array([0.4, 0.1, 0.5]), np.zeros(3))
    a = [apply_depth_model(depth, rgb, FX, REAL, np.random.default_rng(4)) for _ in range(2)]
    b = apply_depth_model(depth, rgb, FX, REAL, np.random.default_rng(5))
    assert np.array_equal(a[0], a[1]) and not np.array_equal(a[0], b)
    p4, p4b, p5 = (perturb_pose(T, REAL, np.random.default_rng(s)) for s in (4, 4, 5))
    assert np.array_equal(p4, p4b) and not np.array_equal(p4, p5)


def _scan(capsys, out, *extra):
    code, stdout, err = run_cli(capsys, "scan", "--scene", "pool", "--out", out, "--views", "3", "--width", "64",
                                "--height", "48", "--camera", "free", "--no-shadows", "--seed", "2", *extra)
    assert code == 0, err
    return load_scan(out)


def test_realistic_scan_writes_a_loadable_scan_with_errors(tmp_path, capsys):
    ideal = _scan(capsys, tmp_path / "ideal")
    real = _scan(capsys, tmp_path / "real", "--sensor", "realistic")
    assert ideal.meta["sensor"]["depth"] == "ideal" and ideal.meta["sensor"]["pose_error_mm"] == 0
    assert real.meta["sensor"] == vars(REAL)
    assert real.num_views == ideal.num_views == 3
    for i in range(3):
        Ti, Tr = ideal.poses[i], real.poses[i]
        dpos = np.linalg.norm(Tr[:3, 3] - Ti[:3, 3])
        dang = np.rad2deg(Rotation.from_matrix(Ti[:3, :3].T @ Tr[:3, :3]).magnitude())
        assert 0 < dpos < 0.02 and 0 < dang < 2.0, (dpos, dang)
        # rendered from the true pose: same images and masks; only depth and the recorded pose differ
        assert np.array_equal(ideal.rgb(i), real.rgb(i)) and np.array_equal(ideal.mask(i), real.mask(i))
    di, dr = ideal.depth(0), real.depth(0)
    assert ((di > 0) & (dr == 0)).sum() > 0  # readings the ideal sensor has and the realistic one lost
    assert not ((di == 0) & (dr > 0)).any()
    ok = (di > 0) & (dr > 0)
    assert 0 < np.median(np.abs(di[ok] - dr[ok])) < 0.01
    # overriding the pose error to zero records the true poses, with the realistic depth
    zero = _scan(capsys, tmp_path / "zero", "--sensor", "realistic", "--pose-error-mm", "0", "--pose-error-deg", "0")
    np.testing.assert_array_equal(zero.poses, ideal.poses)
    np.testing.assert_array_equal(zero.depth(1), real.depth(1))


@pytest.mark.parametrize(("extra", "needles"), [
    (("--sensor", "kinect"), ("sensor", "realistic")),
    (("--sensor", "realistic", "--pose-error-mm", "-2"), ("--pose-error-mm",)),
])
def test_cli_rejects_bad_sensor_options(tmp_path, capsys, extra, needles):
    out = tmp_path / "bad"
    code, _, err = run_cli(capsys, "scan", "--scene", "pool", "--out", out, "--views", "2", "--width", "32",
                           "--height", "24", "--camera", "free", *extra)
    assert_one_line_error(code, err, *needles)
    assert not out.exists()
