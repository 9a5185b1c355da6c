"""TUM RGB-D benchmark sequences (https://cvg.cit.tum.de/data/datasets/rgbd-dataset).

Layout: ``rgb.txt`` and ``depth.txt`` list "timestamp filename" lines,
``groundtruth.txt`` lists "timestamp tx ty tz qx qy qz qw" (the colour
camera's optical centre in the world: camera-to-world, OpenCV-like optical
axes). Depth PNGs are uint16 with 5000 units per metre, registered to colour.
Colour and depth are associated one-to-one by nearest time stamp (as TUM's
associate.py does), then each pair gets the ground-truth pose at the depth
time stamp, interpolated between the neighbouring samples.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dream2real.errors import ScanError
from dream2real.scan.importers import IMPORTERS
from dream2real.scan.importers.files import begin, read_text, require_dir, select
from dream2real.scan.importers.intrinsics import find_intrinsics_file, read_intrinsics
from dream2real.scan.importers.options import CameraSpec, FrameSource, ImportConfig, ImportLog
from dream2real.scan.importers.poses import quat_pose
from dream2real.scan.importers.writer import write_imported

TUM_DEPTH_SCALE = 5000.0
# Published colour intrinsics per Kinect (TUM's "file formats" page); depth is registered to colour.
TUM_INTRINSICS = {
    "freiburg1": (517.3, 516.5, 318.6, 255.3),
    "freiburg2": (520.9, 521.0, 325.1, 249.7),
    "freiburg3": (535.4, 539.2, 320.1, 247.6),
}
ROS_DEFAULT = (525.0, 525.0, 319.5, 239.5)


def _read_list(path: Path, what: str) -> list[tuple[float, str, int]]:
    """(timestamp, rest-of-line, line number) of a TUM list file, skipping '#' comments."""
    rows = []
    for ln, line in enumerate(read_text(path, what).splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.replace(",", " ").split(maxsplit=1)
        try:
            t = float(parts[0])
        except ValueError:
            raise ScanError(f"{path} line {ln}: expected 'timestamp ...', got {line[:60]!r}") from None
        rows.append((t, parts[1].strip() if len(parts) > 1 else "", ln))
    if not rows:
        raise ScanError(f"{what} {path} lists no entries")
    return rows


def associate(a: np.ndarray, b: np.ndarray, max_dt: float) -> list[tuple[int, int]]:
    """One-to-one matches (i, j) of time stamps a[i], b[j] within max_dt, closest first."""
    order = np.argsort(b)
    bs = b[order]
    cands = []
    for i, t in enumerate(a):
        k = int(np.searchsorted(bs, t))
        for kk in (k - 1, k, k + 1):
            if 0 <= kk < len(bs) and abs(bs[kk] - t) <= max_dt:
                cands.append((abs(bs[kk] - t), i, int(order[kk])))
    cands.sort()
    used_a: set[int] = set()
    used_b: set[int] = set()
    pairs = []
    for _, i, j in cands:
        if i not in used_a and j not in used_b:
            used_a.add(i)
            used_b.add(j)
            pairs.append((i, j))
    return sorted(pairs)


def _closest_gap(a: np.ndarray, b: np.ndarray) -> float:
    bs = np.sort(b)
    k = np.clip(np.searchsorted(bs, a), 1, len(bs) - 1) if len(bs) > 1 else np.zeros(len(a), int)
    return float(np.min(np.minimum(np.abs(bs[k] - a), np.abs(bs[k - 1] - a))))


def read_trajectory(path: Path, log: ImportLog) -> tuple[np.ndarray, np.ndarray]:
    """Times (N,) and camera-to-world poses (N, 4, 4) of a TUM trajectory file, sorted by time."""
    rows = _read_list(path, "trajectory file")
    times, poses = [], []
    for t, rest, ln in rows:
        try:
            vals = [float(x) for x in rest.split()]
        except ValueError:
            vals = []
        if len(vals) != 7:
            raise ScanError(f"{path} line {ln}: expected 'timestamp tx ty tz qx qy qz qw'")
        times.append(t)
        poses.append(quat_pose(vals[:3], vals[3:], f"{path} line {ln}", log))
    order = np.argsort(times, kind="stable")
    return np.asarray(times)[order], np.stack(poses)[order]


def pose_at(t: float, times: np.ndarray, poses: np.ndarray, max_dt: float) -> np.ndarray | None:
    """Pose at time t: interpolated between the neighbouring samples when both are within max_dt,
    the nearest one when only it is, None when no sample is within max_dt."""
    from scipy.spatial.transform import Rotation, Slerp

    k = int(np.searchsorted(times, t))
    near = [kk for kk in (k - 1, k) if 0 <= kk < len(times) and abs(times[kk] - t) <= max_dt]
    if not near:
        return None
    if len(near) == 1 or times[near[1]] == times[near[0]]:
        best = min(near, key=lambda kk: abs(times[kk] - t))
        return poses[best].copy()
    i0, i1 = near
    w = (t - times[i0]) / (times[i1] - times[i0])
    T = np.eye(4)
    T[:3, 3] = (1 - w) * poses[i0][:3, 3] + w * poses[i1][:3, 3]
    slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([poses[i0][:3, :3], poses[i1][:3, :3]])))
    T[:3, :3] = slerp([w]).as_matrix()[0]
    return T


def _intrinsics(src: Path, cfg: ImportConfig, log: ImportLog) -> CameraSpec:
    path = cfg.intrinsics or find_intrinsics_file(src)
    if path is not None:
        return read_intrinsics(path)
    name = src.resolve().name.lower()
    for key, vals in TUM_INTRINSICS.items():
        if key in name:
            if key != "freiburg3":
                log.warn(f"using the published {key} intrinsics; their lens distortion is not corrected")
            return CameraSpec(*vals, width=640, height=480, where=f"TUM {key} intrinsics")
    log.warn(f"{src}: no intrinsics file and no freiburg1/2/3 in the folder name; using the ROS default "
             "(fx = fy = 525); pass --intrinsics for accurate geometry")
    return CameraSpec(*ROS_DEFAULT, width=640, height=480, where="ROS default intrinsics")


@IMPORTERS.register("tum")
def import_tum(src: Path, out: Path, cfg: ImportConfig) -> Path:
    """Import a TUM RGB-D sequence folder."""
    begin(out, cfg)
    log = ImportLog()
    src = require_dir(src, "TUM RGB-D sequence folder")
    rgb = _read_list(src / "rgb.txt", "colour list")
    depth = _read_list(src / "depth.txt", "depth list")
    gt_path = cfg.poses or src / "groundtruth.txt"
    gt_times, gt_poses = read_trajectory(gt_path, log)

    rgb_t = np.array([r[0] for r in rgb])
    depth_t = np.array([d[0] for d in depth])
    max_dt = cfg.max_time_diff
    pairs = associate(rgb_t, depth_t, max_dt)
    if not pairs:
        raise ScanError(f"{src / 'depth.txt'}: no time stamp within {max_dt:g} s of any in rgb.txt (closest are "
                        f"{_closest_gap(rgb_t, depth_t):.3g} s apart); the lists do not belong together, "
                        "or raise --max-time-diff")
    if len(pairs) < 0.5 * min(len(rgb), len(depth)):
        raise ScanError(f"{src / 'depth.txt'}: only {len(pairs)} of {min(len(rgb), len(depth))} frames have colour "
                        f"and depth time stamps within {max_dt:g} s; the lists do not belong together, "
                        "or raise --max-time-diff")
    if len(pairs) < min(len(rgb), len(depth)):
        log.warn(f"{src}: {len(rgb)} colour and {len(depth)} depth images, {len(pairs)} associated within "
                 f"{max_dt:g} s; the rest are skipped")

    sources: list[FrameSource] = []
    unposed = 0
    for i, j in pairs:
        T = pose_at(depth_t[j], gt_times, gt_poses, max_dt)
        if T is None:
            unposed += 1
            continue
        sources.append(FrameSource(src / rgb[i][1], src / depth[j][1], T))
    if not sources:
        raise ScanError(f"{gt_path}: no pose within {max_dt:g} s of any frame (frames span "
                        f"{depth_t.min():.3f}-{depth_t.max():.3f} s, poses {gt_times.min():.3f}-"
                        f"{gt_times.max():.3f} s); is this the sequence's trajectory?")
    if unposed:
        log.warn(f"{gt_path}: {unposed} of {len(pairs)} frames have no pose within {max_dt:g} s; skipped")
    sources = select(sources, cfg, str(src))
    for s in sources:
        for path, what, lst in ((s.color, "colour", "rgb.txt"), (s.depth, "depth", "depth.txt")):
            if not path.is_file():
                raise ScanError(f"missing {what} image {path} (listed in {src / lst})")
    return write_imported(out, sources, _intrinsics(src, cfg, log), cfg, log, fmt="tum", src=src,
                          default_scale=TUM_DEPTH_SCALE)
