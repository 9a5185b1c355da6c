"""Perception speed: scan -> SceneModel on the issue's three cases, against a baseline checkout in the same run.

Cases (the speed targets of /work/shared/DESIGN.md and the speed issue):

- ``real``: one real 640x480 frame (frame 0 of ``../shared/data/real-tabletop``, a one-frame scan with the camera
  at the origin, as ``tests/perception/conftest.py::real_frame_scan`` makes it): target 1.5 s;
- ``sim16``: the shopping scene, 16 free-camera views at 480x360: target 3 s;
- ``demo``: the README demo's scan (``dream2real demo``: shopping, arm-camera views with shadows, as many and as
  large as the demo's defaults, 16 at 480x360 since the ninth session; 24 at 640x480 before): target 6 s.

Each case is perceived (weight-free back-ends: geometric segmentation, ``basic`` labels) in a fresh Python
process, alternately with this checkout's code and with the baseline's (``--base``: the ``src`` folder of a
frozen checkout, e.g. ``git worktree add /tmp/wt-perc-base <commit>``), ``--repeats`` times each; the machine is
shared, so only figures from the same run are compared. A child process first imports what perception needs
(open3d, scipy, shapely: ``import``), then times ``load_or_build`` (the model built and saved: ``build``); the
table gives medians and the ratio baseline / now.

    python benchmarks/perception_speed.py [--cases real sim16 demo] [--repeats 3] [--base /tmp/wt-perc-base/src]
                                          [--work /tmp/pspeed] [--json speed.json]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT.parent / "shared" / "data" / "real-tabletop"
TARGETS = {"real": 1.5, "sim16": 3.0, "demo": 6.0}

# the child: imports first (timed apart: open3d alone is about a second), then the build, as JSON on stdout
CHILD = r"""
import json, resource, sys, time
t0 = time.perf_counter()
import numpy, scipy.ndimage, scipy.spatial, scipy.sparse.csgraph, shapely, PIL.Image  # noqa
import open3d  # noqa
from dream2real.perception import PerceptionConfig, load_or_build
t1 = time.perf_counter()
model = load_or_build(sys.argv[1], PerceptionConfig(labels="basic"))
t2 = time.perf_counter()
ru = resource.getrusage(resource.RUSAGE_SELF)
print(json.dumps({"import": t1 - t0, "build": t2 - t1, "cpu": ru.ru_utime + ru.ru_stime,
                  "objects": len(model.objects), "stages": model.timings}))
"""


def make_scans(work: Path, cases: list[str]) -> dict[str, Path]:
    """The cases' scans (made once, kept in ``work``)."""
    import numpy as np

    out: dict[str, Path] = {}
    for case in cases:
        path = work / case
        if (path / "poses.txt").is_file():
            out[case] = path
            continue
        if case == "real":
            if not REAL.is_dir():
                print(f"skipping real: {REAL} is absent", file=sys.stderr)
                continue
            from PIL import Image

            from dream2real.scan.camera import Intrinsics
            from dream2real.scan.format import Frame, write_scan

            cam = json.loads((REAL / "camera_params.json").read_text())
            rgb = np.asarray(Image.open(REAL / "000000-color.png").convert("RGB"))
            depth = np.asarray(Image.open(REAL / "000000-depth.png")).astype(np.float32) / 1000.0
            intr = Intrinsics(rgb.shape[1], rgb.shape[0], float(cam["fx"]), float(cam["fy"]),
                              float(cam["x_offset"]), float(cam["y_offset"]))
            write_scan(path, [Frame(rgb, depth, np.eye(4))], intr)
        else:
            from dream2real.cli.commands.demo import SCAN_SIZE, SCAN_VIEWS
            from dream2real.sim.scanner import ScanConfig, scan_scene
            from dream2real.sim.scene import load_scene
            from dream2real.sim.world import RenderConfig

            cfg = ScanConfig(views=16, width=480, height=360, camera="free") if case == "sim16" else \
                ScanConfig(views=SCAN_VIEWS, width=SCAN_SIZE[0], height=SCAN_SIZE[1],
                           render=RenderConfig(shadows=True))  # the demo's (arm camera, shadows)
            scan_scene(load_scene("shopping"), path, cfg)
        out[case] = path
    return out


def run_child(src: Path, scan: Path) -> dict:
    for old in list(scan.glob("scene_model*")):  # a cached model would be loaded, not built
        shutil.rmtree(old)
    env = {**os.environ, "PYTHONPATH": str(src), "DREAM2REAL_QUIET": "1"}
    res = subprocess.run([sys.executable, "-c", CHILD, str(scan)], env=env, capture_output=True, text=True,
                         check=False)
    if res.returncode != 0:
        raise SystemExit(f"perception failed with {src}:\n{res.stderr[-2000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", nargs="+", default=list(TARGETS), choices=list(TARGETS))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--base", type=Path, default=Path("/tmp/wt-perc-base/src"),
                    help="src folder of the baseline checkout (git worktree add DIR COMMIT)")
    ap.add_argument("--now", type=Path, default=ROOT / "src", help="src folder of the code to time (default: this "
                    "checkout's)")
    ap.add_argument("--work", type=Path, default=None, help="keep the scans here (default: a temporary folder)")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    if not (args.base / "dream2real").is_dir():
        raise SystemExit(f"no baseline at {args.base}: make one with `git worktree add /tmp/wt-perc-base HEAD` "
                         "before changing the code, and pass --base /tmp/wt-perc-base/src")
    work = args.work or Path(tempfile.mkdtemp(prefix="pspeed-"))
    work.mkdir(parents=True, exist_ok=True)
    scans = make_scans(work, args.cases)
    now_src = args.now
    runs: dict[str, dict[str, list[dict]]] = {c: {"base": [], "now": []} for c in scans}
    for _ in range(args.repeats):
        for case, scan in scans.items():  # alternate, so both see the same load on a shared machine
            for which, src in (("base", args.base), ("now", now_src)):
                r = run_child(src, scan)
                runs[case][which].append(r)
                print(f"  {case:6s} {which:4s} import {r['import']:5.2f} s  build {r['build']:6.2f} s  "
                      f"cpu {r['cpu']:6.2f} s  objects {r['objects']}", file=sys.stderr)
    rows = []
    for case, rr in runs.items():
        med = {w: {k: statistics.median(r[k] for r in rr[w]) for k in ("import", "build", "cpu")} for w in rr}
        stages = {w: {k: round(statistics.median(r["stages"].get(k, 0.0) for r in rr[w]), 3)
                      for k in rr[w][0]["stages"]} for w in rr}
        rows.append({"case": case, "target_s": TARGETS[case], "base": med["base"], "now": med["now"],
                     "ratio_build": med["base"]["build"] / med["now"]["build"],
                     "ratio_cpu": med["base"]["cpu"] / med["now"]["cpu"], "stages": stages,
                     "objects": {w: [r["objects"] for r in rr[w]] for w in rr}})
    print(f"{'case':6s} | {'target':>6s} | {'base build':>10s} | {'now build':>9s} | {'speed-up':>8s} | "
          f"{'base cpu':>8s} | {'now cpu':>7s} | {'import (now)':>12s} | met")
    for r in rows:
        met = "yes" if r["now"]["build"] <= r["target_s"] else "no"
        print(f"{r['case']:6s} | {r['target_s']:5.1f}s | {r['base']['build']:9.2f}s | {r['now']['build']:8.2f}s | "
              f"{r['ratio_build']:7.2f}x | {r['base']['cpu']:7.2f}s | {r['now']['cpu']:6.2f}s | "
              f"{r['now']['import']:11.2f}s | {met}")
    print("(medians of", args.repeats, "runs each; build = load_or_build with imports done; cpu = the child's "
          "CPU time, imports included; load average", f"{os.getloadavg()[0]:.1f})")
    for r in rows:
        print(f"{r['case']} stages now: {r['stages']['now']}")
        print(f"{r['case']} stages base: {r['stages']['base']}")
    if args.json:
        args.json.write_text(json.dumps({"rows": rows, "runs": runs}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
