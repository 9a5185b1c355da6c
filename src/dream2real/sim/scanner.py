"""Scanning a simulated scene: the arm moves its wrist camera over a hemisphere."""

from __future__ import annotations

import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from dream2real.errors import UserError
from dream2real.scan.camera import Intrinsics, look_at
from dream2real.scan.format import Frame, write_scan
from dream2real.sim.robot import CAMERA_IN_TOOL
from dream2real.sim.scene import ScanSpec, SceneSpec
from dream2real.sim.sensor import SensorConfig, apply_depth_model, perturb_pose
from dream2real.sim.world import RenderConfig, SimWorld
from dream2real.utils.progress import progress


@dataclass
class ScanConfig:
    views: int = 32
    width: int = 640
    height: int = 480
    vfov_deg: float = 45.0  # about a RealSense D435's colour camera
    camera: str = "arm"  # "arm": wrist camera moved by IK; "free": camera placed directly, no robot
    seed: int = 0
    jitter_deg: float = 3.0  # seeded perturbation of the trajectory's angles
    ik_tol_m: float = 0.01
    ik_tol_deg: float = 5.0
    render: RenderConfig = field(default_factory=RenderConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)  # ideal by default: exact depth and poses

    @property
    def intrinsics(self) -> Intrinsics:
        return Intrinsics.from_fov(self.width, self.height, self.vfov_deg)


@dataclass
class ScanReport:
    requested: int
    written: int
    skipped: list[str]


def hemisphere_trajectory(spec: ScanSpec, n_views: int, rng: np.random.Generator,
                          jitter_deg: float) -> list[np.ndarray]:
    """Camera-to-world poses facing ``spec.center``: the first view, then rings of elevations."""
    c = np.asarray(spec.center, float)

    def pose(elev: float, azim: float) -> np.ndarray:
        e, a = np.deg2rad(elev), np.deg2rad(azim)
        eye = c + spec.radius * np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
        return look_at(eye, c)

    first = 90.0 if spec.first_view == "top" else spec.first_elevation_deg
    poses = [pose(first, spec.azimuth_center_deg)]
    rest = n_views - 1
    if rest <= 0:
        return poses
    elevs = np.asarray(spec.elevations_deg, float)
    weights = np.cos(np.deg2rad(elevs))
    counts = np.floor(weights / weights.sum() * rest).astype(int)
    for k in np.argsort(-weights)[: rest - counts.sum()]:
        counts[k] += 1
    for elev, cnt in zip(elevs, counts, strict=True):
        if cnt == 0:
            continue
        half = spec.azimuth_span_deg / 2
        azims = np.linspace(spec.azimuth_center_deg - half, spec.azimuth_center_deg + half, cnt) if cnt > 1 \
            else np.array([spec.azimuth_center_deg])
        for az in azims:
            j = rng.uniform(-jitter_deg, jitter_deg, 2)
            poses.append(pose(float(np.clip(elev + j[0], 5, 89)), float(az + j[1])))
    return poses


ROLLS_DEG = (0.0, 90.0, -90.0, 180.0)


def _roll(deg: float) -> np.ndarray:
    """Rotation about the camera's optical (z) axis."""
    c, s = np.cos(np.deg2rad(deg)), np.sin(np.deg2rad(deg))
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


MAX_VIEWS = 1000  # a mistyped count (100000000) is refused rather than run for days
MAX_SIZE = 4096


Rendered = tuple[np.ndarray, np.ndarray, np.ndarray]


def _render(world: SimWorld, intr: Intrinsics, views: list[tuple[np.ndarray, np.ndarray | None]],
            show: bool = False) -> list[Rendered]:
    out = []
    shown = None if show else False
    for cam, q in progress(views, desc=f"scanning {world.scene.name}", total=len(views), enabled=shown):
        if q is not None and world.robot is not None:
            world.robot.set_joints(q)
        out.append(world.render(intr, cam))  # rendered from the true pose
    return out


def _render_child(world: SimWorld, intr: Intrinsics, views: list, conn) -> None:
    conn.send(_render(world, intr, views))
    conn.close()


def render_views(world: SimWorld, intr: Intrinsics,
                 views: list[tuple[np.ndarray, np.ndarray | None]]) -> list[Rendered]:
    """Render every view, half of them in a forked process where there is a second core.

    PyBullet's TinyRenderer is single-threaded and holds the GIL, so a thread cannot overlap it; a forked child
    has its own copy of the (DIRECT-mode) world and renders the later views into a pipe. The images are the
    same either way (rendering draws no random numbers); if the child fails, the parent renders its views.
    """
    import multiprocessing as mp
    import time

    from dream2real.utils.fork import fork_helps

    if len(views) < 4 or not fork_helps():
        return _render(world, intr, views, show=True)
    half = (len(views) + 1) // 2
    ctx = mp.get_context("fork")
    recv, send = ctx.Pipe(duplex=False)
    child = ctx.Process(target=_render_child, args=(world, intr, views[half:], send), daemon=True)
    child.start()
    send.close()
    t0 = time.perf_counter()
    mine = _render(world, intr, views[:half], show=True)
    theirs = None
    try:  # the child has as many views as the parent: a generous wait, then the parent does them itself
        if recv.poll(10.0 + 3.0 * (time.perf_counter() - t0)):
            theirs = recv.recv()
    except (EOFError, OSError):
        pass
    if child.is_alive():
        child.kill()
    child.join()
    if theirs is None or len(theirs) != len(views) - half:
        theirs = _render(world, intr, views[half:])
    return mine + theirs


def capture(world: SimWorld, cfg: ScanConfig) -> tuple[list[Frame], ScanReport]:
    """Record RGB-D frames along the trajectory; views the arm cannot reach are skipped."""
    if cfg.views < 1:
        raise UserError("--views must be at least 1")
    if cfg.camera not in ("arm", "free"):
        raise UserError(f"--camera must be 'arm' or 'free', got {cfg.camera!r}")
    if cfg.camera == "arm" and world.robot is None:
        raise UserError("camera 'arm' needs a world with the robot loaded")
    rng = np.random.default_rng(cfg.seed)
    # the sensor's own streams, so that the trajectory (and an ideal scan) do not depend on the sensor model
    depth_rng, pose_rng = np.random.default_rng([cfg.seed, 7]), np.random.default_rng([cfg.seed, 8])
    intr = cfg.intrinsics
    targets = hemisphere_trajectory(world.scene.scan, cfg.views, rng, cfg.jitter_deg)
    frames: list[Frame] = []
    views: list[tuple[np.ndarray, np.ndarray | None]] = []  # (camera pose, arm joints) of each reachable view
    skipped: list[str] = []
    robot = world.robot
    tool_from_cam = np.linalg.inv(CAMERA_IN_TOOL)
    for i, target in enumerate(targets):
        if cfg.camera == "arm":
            assert robot is not None
            # The roll about the optical axis is free for scanning: try the canonical one
            # first (always for view 0, the scoring view), then quarter turns.
            best = None
            for roll in (0.0,) if i == 0 else ROLLS_DEG:
                _, pos_err, rot_err = robot.solve_ik(target @ _roll(roll) @ tool_from_cam)
                if best is None or pos_err / cfg.ik_tol_m + rot_err / cfg.ik_tol_deg < best[0]:
                    best = (pos_err / cfg.ik_tol_m + rot_err / cfg.ik_tol_deg, roll, pos_err, rot_err)
                if pos_err <= cfg.ik_tol_m and rot_err <= cfg.ik_tol_deg:
                    break
            _, roll, pos_err, rot_err = best
            if pos_err > cfg.ik_tol_m or rot_err > cfg.ik_tol_deg:
                skipped.append(f"view {i}: unreachable (IK error {pos_err * 100:.1f} cm, {rot_err:.1f} deg)")
                continue
            if robot.in_collision(margin=0.002):
                skipped.append(f"view {i}: the arm would collide with the scene")
                continue
            cam = robot.camera_pose()  # record the pose the arm actually reached
        else:
            cam = target
        views.append((cam, robot.joints() if robot is not None else None))  # the arm is in the picture
    for (cam, _), (rgb, depth, mask) in zip(views, render_views(world, intr, views), strict=True):
        depth = apply_depth_model(depth, rgb, intr.fx, cfg.sensor, depth_rng)  # in view order: deterministic
        frames.append(Frame(rgb, depth, perturb_pose(cam, cfg.sensor, pose_rng), mask))  # the pose it believes
    if robot is not None:
        from dream2real.sim.world import PANDA_HOME

        robot.set_joints(PANDA_HOME)
    if not frames or (cfg.camera == "arm" and 0 < len(frames) < max(1, cfg.views // 2)):
        raise UserError(f"only {len(frames)} of {cfg.views} views were reachable by the arm; "
                        "reduce the scene's scan radius or use --camera free")
    return frames, ScanReport(cfg.views, len(frames), skipped)


def scan_scene(scene: SceneSpec, out: Path, cfg: ScanConfig, overwrite: bool = False) -> ScanReport:
    """Build the world, scan it and write the scan folder (atomically)."""
    from dream2real.utils.io import check_output_dir

    check_output_dir(out, overwrite)  # fail before the (slow) capture
    if not 1 <= cfg.views <= MAX_VIEWS:
        raise UserError(f"--views {cfg.views}: a scan takes 1 to {MAX_VIEWS} views (16-32 are plenty)")
    if not (16 <= cfg.width <= MAX_SIZE and 16 <= cfg.height <= MAX_SIZE):
        raise UserError(f"image size {cfg.width}x{cfg.height}: width and height must be 16 to {MAX_SIZE} pixels")
    with SimWorld(scene, with_robot=cfg.camera == "arm", render=cfg.render) as world:
        frames, report = capture(world, cfg)
        gt = world.ground_truth()
    write_scan(out, frames, cfg.intrinsics, overwrite=overwrite, scene=gt,
               extra_meta={"source": f"dream2real simulator, scene {scene.name}", "camera_mode": cfg.camera,
                           "sensor": asdict(cfg.sensor)})
    for line in report.skipped:
        print(f"note: {line}", file=sys.stderr)
    return report
