"""Importers of real RGB-D formats, checked on small synthetic scenes with known geometry.

Each test writes a tiny scene (a table plane plus a box, ray-cast analytically
at 64x48 from known poses) in a source format, imports it, and checks frame
count, intrinsics and that the imported depth and poses put every point on the
known surfaces, and two frames' clouds on each other. Broken inputs must fail
with one line naming the file, a non-zero exit and no output folder.
"""

from __future__ import annotations

import json
import sys
import types
import warnings
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from dream2real.cli import main
from dream2real.cli.commands import import_ as import_cmd
from dream2real.scan.camera import CV_TO_GL, Intrinsics, backproject, look_at
from dream2real.scan.format import load_scan
from dream2real.scan.importers import IMPORTERS, ImportConfig, ScanImportWarning, import_scan
from dream2real.scan.importers.tum import associate

# ----------------------------------------------------------------------------- the synthetic scene

W, H = 64, 48
INTR = Intrinsics(W, H, 60.0, 62.0, 31.7, 23.4)  # fx != fy and an off-centre principal point catch swaps
BOX_MIN = np.array([-0.08, -0.06, 0.0])
BOX_MAX = np.array([0.08, 0.06, 0.12])
AZIMUTHS = (-20.0, 5.0, 30.0)


def eye_at(az_deg: float) -> np.ndarray:
    a = np.deg2rad(az_deg)
    return np.array([0.5 * np.cos(a), 0.5 * np.sin(a), 0.45])


POSES = [look_at(eye_at(a), np.array([0.0, 0.0, 0.03])) for a in AZIMUTHS]


def undistort_normalised(xd: np.ndarray, yd: np.ndarray, dist) -> tuple[np.ndarray, np.ndarray]:
    """Invert OpenCV's k1 k2 p1 p2 k3 model by fixed-point iteration (test-side, independent of the importer)."""
    k1, k2, p1, p2, k3 = dist
    x, y = xd.copy(), yd.copy()
    for _ in range(50):
        r2 = x * x + y * y
        radial = 1 + k1 * r2 + k2 * r2 ** 2 + k3 * r2 ** 3
        x = (xd - (2 * p1 * x * y + p2 * (r2 + 2 * x * x))) / radial
        y = (yd - (p1 * (r2 + 2 * y * y) + 2 * p2 * x * y)) / radial
    return x, y


def render(T: np.ndarray, intr: Intrinsics = INTR, dist=None) -> tuple[np.ndarray, np.ndarray]:
    """Ray-cast the plane z = 0 and the box; returns (rgb uint8, z-depth in metres, 0 = no hit).

    With ``dist`` (OpenCV k1 k2 p1 p2 k3) the image is what a camera with that lens distortion records."""
    vs, us = np.mgrid[0:intr.height, 0:intr.width].astype(np.float64)
    xn, yn = (us - intr.cx) / intr.fx, (vs - intr.cy) / intr.fy
    if dist is not None:
        xn, yn = undistort_normalised(xn, yn, dist)
    d_cam = np.stack([xn, yn, np.ones_like(us)], axis=-1)
    d = d_cam @ T[:3, :3].T  # ray direction whose camera z is 1, so the hit distance t is the z-depth
    o = T[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_plane = np.where(d[..., 2] < 0, -o[2] / d[..., 2], np.inf)
        t1, t2 = (BOX_MIN - o) / d, (BOX_MAX - o) / d
        t_near = np.nanmax(np.minimum(t1, t2), axis=-1)
        t_far = np.nanmin(np.maximum(t1, t2), axis=-1)
    t_box = np.where((t_near <= t_far) & (t_near > 0), t_near, np.inf)
    t = np.minimum(t_plane, t_box)
    depth = np.where(np.isfinite(t), t, 0.0)
    p = o + d * depth[..., None]
    checker = ((np.floor(p[..., 0] / 0.05) + np.floor(p[..., 1] / 0.05)) % 2).astype(bool)
    rgb = np.where(checker[..., None], [200, 200, 190], [60, 90, 60]).astype(np.uint8)
    rgb[t_box < t_plane] = [220, 40, 30]
    return rgb, depth


def raw_depth(depth: np.ndarray, scale: float) -> np.ndarray:
    return np.round(depth * scale).astype(np.uint16)


def save_png16(path: Path, raw: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(raw.astype(np.uint16)).save(path)


def save_rgb(path: Path, rgb: np.ndarray, size: tuple[int, int] | None = None) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    im = Image.fromarray(rgb)
    if size is not None:
        im = im.resize(size, Image.Resampling.NEAREST)
    im.save(path, **({"quality": 95} if path.suffix == ".jpg" else {}))


def surface_distance(p: np.ndarray) -> np.ndarray:
    """Unsigned distance of points to the scene's surfaces (plane z = 0 and the box)."""
    q = np.abs(p - (BOX_MIN + BOX_MAX) / 2) - (BOX_MAX - BOX_MIN) / 2
    box = np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)
    return np.minimum(np.abs(p[:, 2]), np.abs(box))


def cloud_agreement(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Median point-to-local-plane distance from cloud a to cloud b over their overlap, and the overlap.

    Point-to-point nearest-neighbour distance is dominated by the pixel spacing at 64x48 (~6 mm at
    0.7 m); the distance to the plane through b's neighbours measures how well the geometry agrees.
    """
    tree = cKDTree(b)
    dist, idx = tree.query(a, k=8)
    near = dist[:, 0] < 0.02
    nb = b[idx[near]]
    centred = nb - nb.mean(axis=1, keepdims=True)
    _, _, vt = np.linalg.svd(centred)
    normals = vt[:, -1, :]
    d = np.abs(np.einsum("ij,ij->i", a[near] - nb.mean(axis=1), normals))
    return float(np.median(d)), float(near.mean())


def world_cloud(scan, i: int) -> np.ndarray:
    return backproject(scan.depth(i), scan.intrinsics, scan.poses[i])[0]


def check_geometry(out: Path, n: int, intr: Intrinsics = INTR, world_offset: np.ndarray | None = None,
                   scale: float | None = None):
    """The imported scan has n frames, intr, and depth + poses that reproduce the known scene."""
    scan = load_scan(out)
    assert scan.num_views == n
    assert not [w for w in scan.meta["import"]["warnings"] if "do not agree" in w]
    got = scan.intrinsics
    assert (got.width, got.height) == (intr.width, intr.height)
    np.testing.assert_allclose([got.fx, got.fy, got.cx, got.cy], [intr.fx, intr.fy, intr.cx, intr.cy], atol=1e-6)
    if scale is not None:
        assert scan.depth_scale == scale
    clouds = []
    for i in range(n):
        pts = world_cloud(scan, i)
        if world_offset is not None:  # fixed-camera imports: the camera frame is the world
            pts = pts @ world_offset[:3, :3].T + world_offset[:3, 3]
        assert len(pts) > 0.9 * intr.width * intr.height
        err = surface_distance(pts)
        assert np.median(err) < 1e-3 and np.percentile(err, 95) < 3e-3, (i, np.median(err))
        clouds.append(pts)
    if n > 1:
        med, overlap = cloud_agreement(clouds[0], clouds[1])
        assert overlap > 0.3 and med < 3e-3, (med, overlap)
    return scan


def run_cli(capsys, *args: str) -> tuple[int, str, str]:
    rc = main(["import", *map(str, args)])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def assert_clean_failure(rc: int, err: str, out: Path, *names: str) -> str:
    """Non-zero exit, exactly one error line naming the files, no traceback, no output folder."""
    assert rc != 0
    errors = [line for line in err.splitlines() if ": error: " in line]
    assert len(errors) == 1, err
    assert "Traceback" not in err
    for name in names:
        assert name in errors[0], (name, errors[0])
    assert not out.exists()
    assert not any(p.name.startswith(f".{out.name}.") for p in out.parent.iterdir())  # no partial folder
    return errors[0]


# ----------------------------------------------------------------------------- source-format writers

TUM_T0 = 1305031102.0  # TUM-like absolute time stamps (float precision matters)


def tum_pose(t: float) -> np.ndarray:
    az = AZIMUTHS[0] + (AZIMUTHS[-1] - AZIMUTHS[0]) * (t - TUM_T0 - 1.0)  # -20 deg at 1 s .. 30 deg at 2 s
    return look_at(eye_at(az), np.array([0.0, 0.0, 0.03]))


def write_tum(root: Path, depth_offset: float = 0.003, frame_times=(1.0, 1.5, 2.0)) -> Path:
    rgb_lines, depth_lines = ["# color images", "# timestamp filename"], ["# depth maps"]
    for dt in frame_times:
        t = TUM_T0 + dt
        rgb, depth = render(tum_pose(t + depth_offset))  # geometry comes from the depth time stamp
        save_rgb(root / "rgb" / f"{t:.6f}.png", rgb)
        save_png16(root / "depth" / f"{t + depth_offset:.6f}.png", raw_depth(depth, 5000))
        rgb_lines.append(f"{t:.6f} rgb/{t:.6f}.png")
        depth_lines.append(f"{t + depth_offset:.6f} depth/{t + depth_offset:.6f}.png")
    (root / "rgb.txt").write_text("\n".join(rgb_lines) + "\n")
    (root / "depth.txt").write_text("\n".join(depth_lines) + "\n")
    gt = ["# ground truth trajectory", "# timestamp tx ty tz qx qy qz qw"]
    for t in TUM_T0 + 0.9 + 0.0037 + 0.01 * np.arange(125):  # 100 Hz, not aligned with the frames
        T = tum_pose(t)
        q = Rotation.from_matrix(T[:3, :3]).as_quat()
        gt.append(f"{t:.4f} " + " ".join(f"{v:.6f}" for v in (*T[:3, 3], *q)))
    (root / "groundtruth.txt").write_text("\n".join(gt) + "\n")
    np.savetxt(root / "K.txt", INTR.K)
    return root


def write_7scenes(root: Path, color_ext: str = ".color.jpg", color_size: tuple[int, int] | None = None,
                  poses: list[np.ndarray] | None = None, intrinsics: bool = True) -> Path:
    seq = root / "seq-01"
    seq.mkdir(parents=True)
    for i, T in enumerate(POSES):
        rgb, depth = render(T)
        raw = raw_depth(depth, 1000)
        raw[0, :5] = 65535  # 7-Scenes' "no reading"
        save_rgb(seq / f"frame-{i:06d}{color_ext}", rgb, color_size)
        save_png16(seq / f"frame-{i:06d}.depth.png", raw)
        np.savetxt(seq / f"frame-{i:06d}.pose.txt", (poses or POSES)[i], fmt="%.8e", delimiter="\t")
    if intrinsics:
        np.savetxt(root / "camera-intrinsics.txt", INTR.K)
    return root


def write_nerfstudio(root: Path, per_frame: bool = False, unit: float = 0.001,
                     drop_depth: bool = False, dist=None) -> Path:
    # nerfstudio's pixel centres are at +0.5, OpenCV's at 0
    cam = {"fl_x": INTR.fx, "fl_y": INTR.fy, "cx": INTR.cx + 0.5, "cy": INTR.cy + 0.5, "w": W, "h": H}
    if dist is not None:
        cam.update(zip(("k1", "k2", "p1", "p2", "k3"), dist, strict=True))
    meta: dict = {"camera_model": "OPENCV", "depth_unit_scale_factor": unit, "frames": []}
    if not per_frame:
        meta.update(cam)
    for i, T in enumerate(POSES):
        rgb, depth = render(T, dist=dist)
        save_rgb(root / "images" / f"frame_{i + 1:05d}.png", rgb)
        save_png16(root / "depth" / f"frame_{i + 1:05d}.png", raw_depth(depth, 1000 if unit == 1.0 else 1 / unit))
        fr = {"file_path": f"images/frame_{i + 1:05d}.png", "transform_matrix": (T @ CV_TO_GL).tolist()}
        if not (drop_depth and i == 1):
            fr["depth_file_path"] = f"depth/frame_{i + 1:05d}.png"
        if per_frame:
            fr.update(cam)
        meta["frames"].append(fr)
    (root / "transforms.json").write_text(json.dumps(meta, indent=2))
    return root


def write_redwood(root: Path, poses: list[np.ndarray] | None = None) -> Path:
    blocks = []
    for i, T in enumerate(poses or POSES):
        if i < len(POSES):
            rgb, depth = render(POSES[i])
            save_rgb(root / "color" / f"{i:06d}.jpg", rgb)
            save_png16(root / "depth" / f"{i:06d}.png", raw_depth(depth, 1000))
        rows = "\n".join(" ".join(f"{v:.10f}" for v in row) for row in T)
        blocks.append(f"{i} {i} {i + 1}\n{rows}")
    (root / "trajectory.log").write_text("\n".join(blocks) + "\n")
    (root / "intrinsic.json").write_text(json.dumps(
        {"width": W, "height": H, "intrinsic_matrix": INTR.K.T.reshape(-1).tolist()}))  # column-major
    return root


def write_folder(root: Path, n: int = 1, sizes: list[tuple[int, int]] | None = None) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    rgb, depth = render(POSES[0])
    for i in range(n):
        size = sizes[i] if sizes else None
        save_rgb(root / f"{i:06d}-color.png", rgb)
        d = raw_depth(depth, 1000)
        if size is not None:
            d = np.asarray(Image.fromarray(d).resize(size, Image.Resampling.NEAREST))
        save_png16(root / f"{i:06d}-depth.png", d)
    (root / "camera_params.json").write_text(json.dumps(
        {"img_width": W, "img_height": H, "fx": INTR.fx, "fy": INTR.fy, "x_offset": INTR.cx, "y_offset": INTR.cy}))
    return root


# ----------------------------------------------------------------------------- the metric itself


def test_cloud_agreement_detects_a_pose_error():
    clouds = []
    for k, T in enumerate(POSES[:2]):
        _, depth = render(T)
        off = np.eye(4)
        off[:3, 3] = [0.0, 0.0, 0.01 * k]  # 1 cm error on the second view
        clouds.append(backproject(depth, INTR, off @ T)[0])
    med, _ = cloud_agreement(clouds[0], clouds[1])
    assert med > 5e-3
    exact = [backproject(render(T)[1], INTR, T)[0] for T in POSES[:2]]
    assert cloud_agreement(exact[0], exact[1])[0] < 1e-4


def test_registry_and_cli_list_the_same_formats():
    assert set(IMPORTERS.names()) == set(import_cmd.FORMATS) == {
        "tum", "7scenes", "nerfstudio", "redwood", "folder", "realsense"}


# ----------------------------------------------------------------------------- each format imports


def test_tum(tmp_path, capsys):
    src = write_tum(tmp_path / "rgbd_dataset_synthetic")
    out = tmp_path / "scan"
    rc, stdout, err = run_cli(capsys, "tum", src, "--out", out)
    assert rc == 0, err
    assert "imported 3 frames (64x48, depth scale 5000" in stdout
    scan = check_geometry(out, 3, scale=5000.0)
    # poses are interpolated from the 100 Hz ground truth at the depth time stamps
    for i, dt in enumerate((1.0, 1.5, 2.0)):
        np.testing.assert_allclose(scan.poses[i], tum_pose(TUM_T0 + dt + 0.003), atol=2e-4)
    assert scan.meta["import"]["format"] == "tum"


def test_tum_associates_one_to_one():
    a = np.array([0.0, 0.033, 0.066, 0.1])
    b = np.array([0.004, 0.036, 0.061, 0.5])
    assert associate(a, b, 0.02) == [(0, 0), (1, 1), (2, 2)]


def test_tum_stride_and_max_frames(tmp_path):
    src = write_tum(tmp_path / "tum")
    out = import_scan("tum", src, tmp_path / "scan", ImportConfig(stride=2, max_frames=5))
    scan = load_scan(out)
    assert scan.num_views == 2
    np.testing.assert_allclose(scan.poses[1], tum_pose(TUM_T0 + 2.003), atol=2e-4)


def test_7scenes_jpeg_colour(tmp_path):
    src = write_7scenes(tmp_path / "chess")
    out = import_scan("7scenes", src, tmp_path / "scan")
    scan = check_geometry(out, 3, scale=1000.0)
    assert scan.depth(0)[0, :5].max() == 0  # 65535 means no reading
    rgb = scan.rgb(0).astype(int)
    assert np.abs(rgb - render(POSES[0])[0]).mean() < 12  # JPEG, approximately the same colours


def imported_with_warnings(fmt: str, src: Path, out: Path, cfg: ImportConfig | None = None) -> list[str]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        import_scan(fmt, src, out, cfg)
    notes = [str(w.message) for w in caught if issubclass(w.category, ScanImportWarning)]
    assert notes == load_scan(out).meta["import"]["warnings"]  # recorded in camera.json too
    return notes


def test_7scenes_default_intrinsics_and_resized_colour(tmp_path):
    # 7-Scenes proper: no intrinsics file, colour at twice the depth resolution
    src = write_7scenes(tmp_path / "chess", color_ext=".color.png", color_size=(2 * W, 2 * H), intrinsics=False)
    k = INTR.K
    (tmp_path / "K.txt").write_text(f"{k[0, 0]} {k[1, 1]} {k[0, 2]} {k[1, 2]}\n")  # 'fx fy cx cy'
    notes = imported_with_warnings("7scenes", src / "seq-01", tmp_path / "scan",
                                   ImportConfig(intrinsics=tmp_path / "K.txt"))
    assert len(notes) == 1 and "3 colour image(s) resized to the 64x48" in notes[0]
    check_geometry(tmp_path / "scan", 3)
    notes = imported_with_warnings("7scenes", src, tmp_path / "scan2")
    assert any("not registered" in n for n in notes)
    assert any("intrinsics for 640x480 scaled to the 64x48" in n for n in notes)
    intr = load_scan(tmp_path / "scan2").intrinsics
    assert (intr.fx, intr.width) == pytest.approx((585.0 * W / 640, W))


def test_unregistered_colour_is_registered_to_depth(tmp_path, capsys):
    # a colour camera 4 cm to the side of the depth camera, turned 3 degrees, with its own lens and resolution
    depth_to_color = np.eye(4)
    depth_to_color[:3, :3] = Rotation.from_euler("y", 3, degrees=True).as_matrix()
    depth_to_color[:3, 3] = [-0.04, 0.002, 0.0]
    intr_c = Intrinsics(256, 192, 234.0, 232.0, 126.2, 95.9)  # finer than depth: few pixels blend checker edges
    src = write_7scenes(tmp_path / "rig")
    for i, T in enumerate(POSES):
        rgb_c, _ = render(T @ np.linalg.inv(depth_to_color), intr_c, dist=LENS)
        save_rgb(src / "seq-01" / f"frame-{i:06d}.color.jpg", rgb_c)
    (tmp_path / "color.json").write_text(json.dumps(
        {"width": 256, "height": 192, "K": intr_c.K.tolist(), "distortion": list(LENS)}))
    np.savetxt(tmp_path / "d2c.txt", depth_to_color)
    out = tmp_path / "scan"
    rc, _, err = run_cli(capsys, "7scenes", src, "--out", out, "--color-intrinsics", tmp_path / "color.json",
                         "--depth-to-color", tmp_path / "d2c.txt")
    assert rc == 0, err
    scan = check_geometry(out, 3)
    assert scan.meta["import"]["color_registered"]
    ideal = [render(T)[0] for T in POSES]  # the colour a registered sensor would give each depth pixel

    def match(sc) -> float:
        return float(np.mean([np.abs(sc.rgb(i).astype(int) - ideal[i]).max(-1) < 40 for i in range(3)]))

    assert match(scan) > 0.85  # the rest: bilinear blends at checker edges, parallax occlusion by the box
    # without registration (colour only resized onto the depth image) far fewer pixels get their colour
    run_cli(capsys, "7scenes", src, "--out", tmp_path / "plain")
    assert match(load_scan(tmp_path / "plain")) < 0.6
    rc, _, err = run_cli(capsys, "7scenes", src, "--out", tmp_path / "half", "--color-intrinsics",
                         tmp_path / "color.json")
    assert rc != 0 and "go together" in err and len(err.strip().splitlines()) == 1


def test_7scenes_slightly_off_rotation_is_reorthonormalised(tmp_path):
    rng = np.random.default_rng(0)
    noisy = [T.copy() for T in POSES]
    for T in noisy:
        T[:3, :3] += rng.normal(0, 1e-3, (3, 3))
    src = write_7scenes(tmp_path / "chess", poses=noisy)
    with pytest.warns(ScanImportWarning, match="re-orthonormalised 3 of 3"):
        out = import_scan("7scenes", src, tmp_path / "scan")
    scan = load_scan(out)
    for T in scan.poses:
        np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-8)
    check_geometry(out, 3)


@pytest.mark.parametrize("per_frame", [False, True])
def test_nerfstudio(tmp_path, per_frame):
    src = write_nerfstudio(tmp_path / "ns", per_frame=per_frame)
    out = import_scan("nerfstudio", src / "transforms.json", tmp_path / "scan")
    scan = check_geometry(out, 3, scale=1000.0)
    np.testing.assert_allclose(scan.poses, np.stack(POSES), atol=1e-9)  # OpenGL axes converted back


LENS = (-0.12, 0.03, 0.002, -0.001, 0.0)  # barrel distortion: every undistorted pixel maps inside the image


def test_nerfstudio_lens_distortion_is_removed(tmp_path):
    src = write_nerfstudio(tmp_path / "ns", dist=LENS)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = import_scan("nerfstudio", src / "transforms.json", tmp_path / "scan")
    assert any("lens distortion" in str(w.message) and "removed" in str(w.message) for w in caught)
    check_geometry(out, len(POSES))
    # the same images taken as pinhole ones put the points measurably off the scene: the check can fail
    meta = json.loads((src / "transforms.json").read_text())
    for k in ("k1", "k2", "p1", "p2", "k3"):
        meta.pop(k)
    (src / "transforms.json").write_text(json.dumps(meta))
    bad = import_scan("nerfstudio", src / "transforms.json", tmp_path / "pinhole")
    err = surface_distance(world_cloud(load_scan(bad), 0))
    assert np.percentile(err, 95) > 5e-3


def test_intrinsics_file_distortion(tmp_path):
    from dream2real.scan.importers.intrinsics import read_intrinsics

    f = tmp_path / "cam.json"
    f.write_text(json.dumps({"fx": 60, "fy": 62, "cx": 31.7, "cy": 23.4, "dist_coeffs": [-0.1, 0.01, 0, 0]}))
    assert read_intrinsics(f).distortion == (-0.1, 0.01, 0.0, 0.0, 0.0)
    f.write_text(json.dumps({"fx": 60, "fy": 62, "cx": 31.7, "cy": 23.4, "k1": 0.0}))
    assert read_intrinsics(f).distortion is None  # all zero: a pinhole camera
    f.write_text(json.dumps({"fx": 60, "fy": 62, "cx": 31.7, "cy": 23.4, "D": [0.1, 0, 0, 0, 0, 0.2, 0, 0]}))
    with pytest.raises(Exception, match="rational"):
        read_intrinsics(f)


def test_nerfstudio_depth_unit(tmp_path):
    src = write_nerfstudio(tmp_path / "ns", unit=0.0002)  # PNGs in 1/5000 m, like TUM
    out = import_scan("nerfstudio", src, tmp_path / "scan")
    check_geometry(out, 3, scale=5000.0)


def test_redwood(tmp_path):
    src = write_redwood(tmp_path / "living")
    out = import_scan("redwood", src, tmp_path / "scan")
    check_geometry(out, 3, scale=1000.0)
    out2 = import_scan("redwood", src / "trajectory.log", tmp_path / "scan2")  # the .log as SRC
    np.testing.assert_allclose(load_scan(out2).poses, np.stack(POSES), atol=1e-8)


def test_poses_in_the_wrong_direction_warn(tmp_path):
    # world-to-camera poses given where camera-to-world ones are expected: the depth of neighbouring
    # frames no longer meets, which the importer reports.
    src = write_redwood(tmp_path / "living", poses=[np.linalg.inv(T) for T in POSES])
    notes = imported_with_warnings("redwood", src, tmp_path / "scan")
    assert any("do not agree" in n for n in notes)


def test_folder_one_frame(tmp_path, capsys):
    src = write_folder(tmp_path / "frames")
    out = tmp_path / "scan"
    rc, stdout, err = run_cli(capsys, "folder", src, "--out", out)
    assert rc == 0, err
    assert "imported 1 frame (64x48, depth scale 1000" in stdout
    scan = check_geometry(out, 1, world_offset=POSES[0])
    np.testing.assert_array_equal(scan.poses[0], np.eye(4))
    np.testing.assert_array_equal(scan.rgb(0), render(POSES[0])[0])  # PNG colour is copied exactly


@pytest.mark.parametrize("names", [("color.png", "depth.png"), ("rgb.png", "depth.png"), ("image.png", "depth.png"),
                                   ("color_0.png", "depth_0.png"), ("image1.jpg", "depth1.png")])
def test_folder_natural_single_capture_names(tmp_path, names):
    src = tmp_path / "capture"
    src.mkdir()
    rgb, depth = render(POSES[0])
    colour_name, depth_name = names
    Image.fromarray(rgb).save(src / colour_name, quality=95)
    save_png16(src / depth_name, raw_depth(depth, 1000))
    (src / "camera_params.json").write_text(json.dumps(
        {"img_width": W, "img_height": H, "fx": INTR.fx, "fy": INTR.fy, "x_offset": INTR.cx, "y_offset": INTR.cy}))
    out = import_scan("folder", src, tmp_path / "scan")
    check_geometry(out, 1, world_offset=POSES[0])


def test_folder_two_unnumbered_colour_images(tmp_path, capsys):
    src = write_folder(tmp_path / "frames")
    for name in ("color.png", "rgb.png"):
        save_rgb(src / name, render(POSES[0])[0])
    out = tmp_path / "scan"
    rc, _, err = run_cli(capsys, "folder", src, "--out", out)
    assert_clean_failure(rc, err, out, "one unnumbered frame")


def test_folder_subfolders_fixed_camera(tmp_path):
    src = tmp_path / "frames"
    rgb, depth = render(POSES[0])
    for i in range(3):
        save_rgb(src / "rgb" / f"rgb_{i:04d}.png", rgb)
        save_png16(src / "depth" / f"depth_{i:04d}.png", raw_depth(depth, 1000))
    np.savetxt(src / "intrinsics.txt", INTR.K)
    out = import_scan("folder", src, tmp_path / "scan")
    check_geometry(out, 3, world_offset=POSES[0])


def test_overwrite(tmp_path, capsys):
    src = write_folder(tmp_path / "frames")
    out = tmp_path / "scan"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    rc, _, err = run_cli(capsys, "folder", src, "--out", out)
    assert rc != 0 and "--overwrite" in err and len(err.strip().splitlines()) == 1
    assert (out / "keep.txt").read_text() == "mine"  # untouched
    # --overwrite replaces only a folder dream2real wrote: the user's folder stays as it is
    rc, _, err = run_cli(capsys, "folder", src, "--out", out, "--overwrite")
    assert rc != 0 and "not written by dream2real" in err and (out / "keep.txt").read_text() == "mine"
    ours = tmp_path / "ours"
    assert run_cli(capsys, "folder", src, "--out", ours)[0] == 0
    (ours / "stale.txt").write_text("from before")
    rc, _, err = run_cli(capsys, "folder", src, "--out", ours, "--overwrite")
    assert rc == 0, err
    assert not (ours / "stale.txt").exists()
    load_scan(ours)


# ----------------------------------------------------------------------------- realsense (no camera here)


def test_realsense_not_installed(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)  # makes `import pyrealsense2` fail
    out = tmp_path / "scan"
    rc, _, err = run_cli(capsys, "realsense", "--out", out)
    line = assert_clean_failure(rc, err, out, "pyrealsense2 is not installed")
    assert "pip install dream2real[realsense]" in line


class _FakeRealSense(types.ModuleType):
    """Just enough of pyrealsense2 to drive the capture code without a camera."""

    def __init__(self, n_devices: int) -> None:
        super().__init__("pyrealsense2")
        ns = types.SimpleNamespace
        self.stream = ns(depth="depth", color="color")
        self.format = ns(z16="z16", rgb8="rgb8")
        self.camera_info = ns(serial_number="serial")
        rgb, depth = render(POSES[0])
        raw = raw_depth(depth, 1000)
        device = ns(get_info=lambda _: "0123", first_depth_sensor=lambda: ns(get_depth_scale=lambda: 0.001))
        intr = ns(width=W, height=H, fx=INTR.fx, fy=INTR.fy, ppx=INTR.cx, ppy=INTR.cy, coeffs=[0.0] * 5)
        profile = ns(get_device=lambda: device,
                     get_stream=lambda _: ns(as_video_stream_profile=lambda: ns(get_intrinsics=lambda: intr)))
        frameset = ns(get_depth_frame=lambda: ns(get_data=lambda: raw),
                      get_color_frame=lambda: ns(get_data=lambda: rgb))
        self.context = lambda: ns(query_devices=lambda: [device] * n_devices)
        self.config = lambda: ns(enable_device=lambda s: None, enable_stream=lambda *a: None)
        self.pipeline = lambda ctx: ns(start=lambda cfg: profile, wait_for_frames=lambda: frameset,
                                       stop=lambda: None)
        self.align = lambda stream: ns(process=lambda fs: fs)


def test_realsense_no_camera(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "pyrealsense2", _FakeRealSense(0))
    out = tmp_path / "scan"
    rc, _, err = run_cli(capsys, "realsense", "-", "--out", out)
    assert_clean_failure(rc, err, out, "no Intel RealSense camera found")


def test_realsense_capture_with_fake_device(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "pyrealsense2", _FakeRealSense(1))
    out = tmp_path / "scan"
    rc, stdout, err = run_cli(capsys, "realsense", "--out", out, "--max-frames", "2")
    assert rc == 0, err
    assert "imported 2 frames (64x48, depth scale 1000" in stdout
    check_geometry(out, 2, world_offset=POSES[0])
    rc, _, err = run_cli(capsys, "realsense", "9999", "--out", tmp_path / "other")
    assert_clean_failure(rc, err, tmp_path / "other", "serial number 9999")


# ----------------------------------------------------------------------------- the shared real frames


def test_real_tabletop_one_frame(real_tabletop_dir, tmp_path, capsys):
    out = tmp_path / "real"
    rc, stdout, err = run_cli(capsys, "folder", real_tabletop_dir, "--out", out, "--max-frames", "1")
    assert rc == 0, err
    assert "imported 1 frame (640x480, depth scale 1000" in stdout
    scan = load_scan(out)
    assert scan.num_views == 1
    assert (scan.intrinsics.fx, scan.intrinsics.cx) == pytest.approx((612.937, 322.549))
    np.testing.assert_array_equal(scan.poses[0], np.eye(4))
    d = scan.depth(0)
    assert 0.3 < np.median(d[d > 0]) < 2.0  # a table top about a metre away
    assert not list(Path(out).rglob("*-color.png"))  # converted, not copied by name


def test_real_tabletop_several_scenes_warn(real_tabletop_dir, tmp_path):
    with pytest.warns(ScanImportWarning, match="one camera pose"):
        import_scan("folder", real_tabletop_dir, tmp_path / "real", ImportConfig(max_frames=2))


# ----------------------------------------------------------------------------- broken input


def test_missing_file_tum(tmp_path, capsys):
    src = write_tum(tmp_path / "tum")
    (src / "depth.txt").unlink()
    out = tmp_path / "scan"
    rc, _, err = run_cli(capsys, "tum", src, "--out", out)
    assert_clean_failure(rc, err, out, str(src / "depth.txt"))


def test_missing_image_listed_tum(tmp_path, capsys):
    src = write_tum(tmp_path / "tum")
    victim = sorted((src / "rgb").iterdir())[1]
    victim.unlink()
    out = tmp_path / "scan"
    rc, _, err = run_cli(capsys, "tum", src, "--out", out)
    assert_clean_failure(rc, err, out, str(victim), "rgb.txt")


def test_mismatched_timestamps_tum(tmp_path, capsys):
    src = write_tum(tmp_path / "tum", depth_offset=0.25)  # depth a quarter second after colour
    out = tmp_path / "scan"
    rc, _, err = run_cli(capsys, "tum", src, "--out", out)
    line = assert_clean_failure(rc, err, out, "depth.txt")
    assert "--max-time-diff" in line


def test_trajectory_not_covering_frames_tum(tmp_path, capsys):
    src = write_tum(tmp_path / "tum", frame_times=(5.0, 5.5))  # ground truth ends at 2.14 s
    out = tmp_path / "scan"
    rc, _, err = run_cli(capsys, "tum", src, "--out", out)
    assert_clean_failure(rc, err, out, "groundtruth.txt")


def test_wrong_depth_scale(tmp_path, capsys):
    src = write_tum(tmp_path / "tum")
    out = tmp_path / "scan"
    rc, _, err = run_cli(capsys, "tum", src, "--out", out, "--depth-scale", "100")  # 5000 is right
    line = assert_clean_failure(rc, err, out, "--depth-scale", ".png")
    assert "median depth" in line


def test_wrong_depth_unit_nerfstudio(tmp_path, capsys):
    src = write_nerfstudio(tmp_path / "ns", unit=1.0)  # claims the PNGs hold metres: median ~700 m
    out = tmp_path / "scan"
    rc, _, err = run_cli(capsys, "nerfstudio", src, "--out", out)
    assert_clean_failure(rc, err, out, "--depth-scale")


def test_nerfstudio_frame_without_depth(tmp_path, capsys):
    src = write_nerfstudio(tmp_path / "ns", drop_depth=True)
    out = tmp_path / "scan"
    rc, _, err = run_cli(capsys, "nerfstudio", src, "--out", out)
    assert_clean_failure(rc, err, out, "transforms.json frame 1", "depth_file_path")


def test_nan_pose_redwood(tmp_path, capsys):
    bad = [T.copy() for T in POSES]
    bad[2][0, 3] = np.nan
    src = write_redwood(tmp_path / "living", poses=bad)
    out = tmp_path / "scan"
    rc, _, err = run_cli(capsys, "redwood", src, "--out", out)
    line = assert_clean_failure(rc, err, out, "trajectory.log line 11")
    assert "NaN" in line


def test_more_poses_than_images_redwood(tmp_path, capsys):
    src = write_redwood(tmp_path / "living", poses=[*POSES, POSES[0]])  # 4 poses, 3 image pairs
    out = tmp_path / "scan"
    rc, _, err = run_cli(capsys, "redwood", src, "--out", out)
    assert_clean_failure(rc, err, out, "trajectory.log", "frame id 3")


def test_non_rigid_pose_7scenes(tmp_path, capsys):
    bad = [T.copy() for T in POSES]
    bad[1][:3, :3] *= 1.2  # scaled, not a rotation
    src = write_7scenes(tmp_path / "chess", poses=bad)
    out = tmp_path / "scan"
    rc, _, err = run_cli(capsys, "7scenes", src, "--out", out)
    line = assert_clean_failure(rc, err, out, "frame-000001.pose.txt")
    assert "not rigid" in line


def test_reflection_pose_7scenes(tmp_path, capsys):
    bad = [T.copy() for T in POSES]
    bad[0][:3, 1] *= -1  # left-handed: a wrong axis convention
    src = write_7scenes(tmp_path / "chess", poses=bad)
    out = tmp_path / "scan"
    rc, _, err = run_cli(capsys, "7scenes", src, "--out", out)
    assert_clean_failure(rc, err, out, "frame-000000.pose.txt", "determinant")


def test_missing_pose_7scenes(tmp_path, capsys):
    src = write_7scenes(tmp_path / "chess")
    (src / "seq-01" / "frame-000002.pose.txt").unlink()
    out = tmp_path / "scan"
    rc, _, err = run_cli(capsys, "7scenes", src, "--out", out)
    assert_clean_failure(rc, err, out, "frame-000002.depth.png", "pose")


def test_depth_images_of_different_sizes(tmp_path, capsys):
    src = write_folder(tmp_path / "frames", n=2, sizes=[(W, H), (W // 2, H // 2)])
    out = tmp_path / "scan"
    rc, _, err = run_cli(capsys, "folder", src, "--out", out)
    assert_clean_failure(rc, err, out, "000001-depth.png", "32x24")


def test_colour_of_another_aspect_ratio(tmp_path, capsys):
    src = write_folder(tmp_path / "frames")
    save_rgb(src / "000000-color.png", render(POSES[0])[0], size=(W, W))
    out = tmp_path / "scan"
    rc, _, err = run_cli(capsys, "folder", src, "--out", out)
    assert_clean_failure(rc, err, out, "000000-color.png", "aspect ratio")


def test_colour_without_depth(tmp_path, capsys):
    src = write_folder(tmp_path / "frames", n=2)
    (src / "000001-depth.png").unlink()
    out = tmp_path / "scan"
    rc, _, err = run_cli(capsys, "folder", src, "--out", out)
    assert_clean_failure(rc, err, out, "000001-color.png", "no depth image", "000000-depth.png")


def test_missing_intrinsics_folder(tmp_path, capsys):
    src = write_folder(tmp_path / "frames")
    (src / "camera_params.json").unlink()
    out = tmp_path / "scan"
    rc, _, err = run_cli(capsys, "folder", src, "--out", out)
    assert_clean_failure(rc, err, out, "--intrinsics")


def test_missing_source(tmp_path, capsys):
    out = tmp_path / "scan"
    rc, _, err = run_cli(capsys, "tum", tmp_path / "nowhere", "--out", out)
    assert_clean_failure(rc, err, out, "nowhere")


def test_corrupt_image_mid_write_leaves_nothing(tmp_path, capsys):
    # 5 frames: the up-front checks decode depth of frames 0, 2, 4 only; colour of frame 3 is
    # corrupt past its header, so the failure comes while write_scan is writing.
    src = tmp_path / "frames"
    rgb, depth = render(POSES[0])
    for i in range(5):
        save_rgb(src / "color" / f"{i:05d}.png", rgb)
        save_png16(src / "depth" / f"{i:05d}.png", raw_depth(depth, 1000))
    victim = src / "color" / "00003.png"
    victim.write_bytes(victim.read_bytes()[:60])
    np.savetxt(src / "K.txt", INTR.K)
    out = tmp_path / "scan"
    rc, _, err = run_cli(capsys, "folder", src, "--out", out)
    assert_clean_failure(rc, err, out, "00003.png")
