"""``dream2real scan``: scan a simulated scene with the robot's wrist camera."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

NAME = "scan"
HELP = "scan a simulated scene (RGB-D frames, camera poses, ground truth) into a scan folder"
ORDER = 20
INPUTS = ("scene",)  # paths it reads (no output may touch them)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scene", required=True, help="built-in scene name (see `dream2real scenes`) or a scene file")
    parser.add_argument("--out", required=True, type=Path, help="output scan folder")
    parser.add_argument("--views", type=int, default=32, help="number of views on the hemisphere (default 32)")
    parser.add_argument("--seed", type=int, default=0, help="seed for the trajectory jitter and --shuffle")
    parser.add_argument("--camera", choices=["arm", "free"], default="arm",
                        help="arm: the Panda moves its wrist camera by IK; free: place the camera directly (fast)")
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--shuffle", action="store_true",
                        help="re-sample object positions with --seed before scanning (benchmark repeats)")
    parser.add_argument("--no-shadows", action="store_true", help="render without shadows (faster)")
    parser.add_argument("--sensor", default="ideal", metavar="ideal|realistic",
                        help="ideal: exact depth and poses (default); realistic: RealSense-like depth noise, "
                        "quantisation and dropout, and recorded poses off by about 3 mm / 0.3 deg (docs/SCENES.md)")
    parser.add_argument("--pose-error-mm", type=float, default=None, metavar="MM",
                        help="override the sensor's recorded-position error (std per axis, mm)")
    parser.add_argument("--pose-error-deg", type=float, default=None, metavar="DEG",
                        help="override the sensor's recorded-rotation error (std per axis, degrees)")
    parser.add_argument("--overwrite", action="store_true", help="replace a non-empty output folder")


def run(args: argparse.Namespace) -> int:
    from dream2real.errors import UserError
    from dream2real.scan.format import load_scan
    from dream2real.sim.scanner import ScanConfig, scan_scene
    from dream2real.sim.scene import load_scene
    from dream2real.sim.sensor import SensorConfig
    from dream2real.sim.shuffle import shuffle_scene
    from dream2real.sim.world import RenderConfig
    from dream2real.utils.io import check_output_dir

    if args.views < 1 or args.width < 16 or args.height < 16:
        raise UserError("--views must be >= 1 and --width/--height >= 16")
    for flag, value in (("--pose-error-mm", args.pose_error_mm), ("--pose-error-deg", args.pose_error_deg)):
        if value is not None and not value >= 0:
            raise UserError(f"{flag} must be a non-negative number, got {value}")
    sensor = SensorConfig.preset(args.sensor).with_pose_error(args.pose_error_mm, args.pose_error_deg)
    scene = load_scene(args.scene)
    check_output_dir(args.out, args.overwrite)
    if args.shuffle:
        scene = shuffle_scene(scene, seed=args.seed)
    cfg = ScanConfig(views=args.views, width=args.width, height=args.height, camera=args.camera, seed=args.seed,
                     render=RenderConfig(shadows=not args.no_shadows), sensor=sensor)
    t0 = time.perf_counter()
    report = scan_scene(scene, args.out, cfg, overwrite=args.overwrite)
    scan = load_scan(args.out)
    print(f"wrote {scan.num_views} views ({report.requested} planned) of scene {scene.name!r} "
          f"at {cfg.width}x{cfg.height} to {args.out} in {time.perf_counter() - t0:.1f} s")
    return 0
