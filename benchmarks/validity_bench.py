"""Validity-check throughput and memory on the paper's grids: this tree against a baseline tree, in one run.

    python benchmarks/validity_bench.py [--baseline /tmp/wt-val-base/src] [--repeats 9] [--exact 300]
                                        [--grids shopping pool shelf] [--json out.json]

The baseline is another checkout's ``src`` (e.g. a frozen ``git worktree`` of the starting code). Each tree's
``check_grid`` runs in its own worker process (PYTHONPATH = that tree's ``src``) on the same SceneModel and grid as
``imagination_bench.bench_validity`` (shopping, pool, shelf). The two workers are driven in lock step, one
timed call each in turn (alternating which goes first), so load from other processes on this shared machine
hits both alike; the table gives the median and the best of the repeats and their ratios. Memory: the peak of
the traced (numpy) allocations during one call, and the process's peak resident set during that call (VmHWM,
reset before it where the kernel allows). The masks of both trees are compared bit for bit; ``--exact N``
also measures agreement with the exact mesh check on N random candidates.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
SRC = HERE.parent / "src"
GRIDS = {"shopping": 0, "pool": 5, "shelf": 7}  # index into imagination_common.TASKS, as bench_validity
MASKS = ("valid", "colliding", "unsupported", "unstable", "outside")


def _setup(name: str):
    sys.path.insert(0, str(HERE))
    from imagination_common import TASKS, scene_model, task_for

    from dream2real.imagination import ImagineConfig
    from dream2real.imagination.poses import build_grid

    scene, instr, preset = TASKS[GRIDS[name]]
    model = scene_model(scene)
    mov = model.object(task_for(model, instr).movable)
    cfg = ImagineConfig.preset(preset, scorer="relations")
    return model, mov, build_grid(model, mov, cfg), cfg


def _hwm_kb() -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
    return 0


def worker(name: str) -> None:
    """Serve commands on stdin (one JSON reply per line): run, mem, save PATH, quit."""
    import time
    import tracemalloc

    import numpy as np

    from dream2real.imagination.validity import check_grid

    model, mov, grid, cfg = _setup(name)
    res = check_grid(model, mov, grid, cfg, False)  # warm-up: imports, FFT plans, caches
    print(json.dumps({"ready": True, "poses": grid.size, "grid": list(grid.shape)}), flush=True)
    for line in sys.stdin:
        cmd = line.split()
        if not cmd or cmd[0] == "quit":
            break
        if cmd[0] == "run":
            t, c = time.perf_counter(), time.process_time()
            res = check_grid(model, mov, grid, cfg, False)
            reply = {"wall": time.perf_counter() - t, "cpu": time.process_time() - c}
        elif cmd[0] == "mem":
            try:  # reset the resident-set high-water mark, so VmHWM is this call's peak
                Path("/proc/self/clear_refs").write_text("5")
                reset = True
            except OSError:
                reset = False
            tracemalloc.start()
            res = check_grid(model, mov, grid, cfg, False)
            _, peak = tracemalloc.get_traced_memory()
            tracemalloc.stop()
            reply = {"traced_peak_MB": peak / 2**20, "rss_peak_MB": _hwm_kb() / 1024, "hwm_reset": reset}
        elif cmd[0] == "save":
            np.savez_compressed(cmd[1], **{k: getattr(res, k) for k in MASKS})
            reply = {"effective": {k: np.asarray(v, float).tolist() for k, v in res.effective.items()},
                     "lattice": list(res.lattice_shape)}
        else:
            reply = {"error": f"unknown command {cmd[0]}"}
        print(json.dumps(reply), flush=True)


class _Worker:
    def __init__(self, src: Path, name: str):
        env = dict(os.environ, PYTHONPATH=str(src), DREAM2REAL_QUIET="1")
        self.p = subprocess.Popen([sys.executable, __file__, "--worker", name], stdin=subprocess.PIPE,
                                  stdout=subprocess.PIPE, text=True, env=env)
        self.info = self._reply()

    def _reply(self) -> dict:
        line = self.p.stdout.readline()
        if not line:
            raise RuntimeError(f"worker exited with {self.p.wait()}")
        return json.loads(line)

    def ask(self, cmd: str) -> dict:
        self.p.stdin.write(cmd + "\n")
        self.p.stdin.flush()
        return self._reply()

    def close(self) -> None:
        self.p.stdin.write("quit\n")
        self.p.stdin.close()
        self.p.wait()


def _agreement(name: str, masks: dict, effective: dict, n: int) -> dict:
    import numpy as np

    from dream2real.imagination.exact import exact_check

    model, mov, grid, cfg = _setup(name)
    idx = np.random.default_rng(0).choice(grid.size, min(n, grid.size), replace=False)
    ex = exact_check(model, mov, grid.rotation_of(idx), grid.translations(idx), cfg,
                     (grid.workspace.lo, grid.workspace.hi), effective=effective)
    return {f"agree_{k}": round(float((masks[k].reshape(-1)[idx] == ex[k]).mean()), 4)
            for k in ("valid", "colliding", "unsupported", "unstable")}


def bench(name: str, baseline: Path, repeats: int, exact: int, tmp: Path) -> dict:
    import numpy as np

    trees = {"baseline": baseline, "new": SRC}
    workers = {k: _Worker(src, name) for k, src in trees.items()}
    poses = workers["new"].info["poses"]
    times: dict[str, list[dict]] = {k: [] for k in trees}
    try:
        for i in range(repeats):
            for k in (list(trees) if i % 2 == 0 else list(trees)[::-1]):
                times[k].append(workers[k].ask("run"))
        mem = {k: w.ask("mem") for k, w in workers.items()}
        saved = {k: w.ask(f"save {tmp / f'{name}-{k}.npz'}") for k, w in workers.items()}
    finally:
        for w in workers.values():
            w.close()
    masks = {k: dict(np.load(tmp / f"{name}-{k}.npz")) for k in trees}
    row: dict = {"grid": name, "shape": workers["new"].info["grid"], "poses": poses,
                 "lattice": saved["new"]["lattice"], "repeats": repeats, "load_average": round(os.getloadavg()[0], 2)}
    for k in trees:
        wall = [t["wall"] for t in times[k]]
        row[k] = {"median_s": round(statistics.median(wall), 4), "best_s": round(min(wall), 4),
                  "median_cpu_s": round(statistics.median(t["cpu"] for t in times[k]), 4),
                  "poses_per_s": round(poses / statistics.median(wall)), "best_poses_per_s": round(poses / min(wall)),
                  "traced_peak_MB": round(mem[k]["traced_peak_MB"], 1), "rss_peak_MB": round(mem[k]["rss_peak_MB"], 1)}
    row["speedup_median"] = round(row["baseline"]["median_s"] / row["new"]["median_s"], 2)
    row["speedup_best"] = round(row["baseline"]["best_s"] / row["new"]["best_s"], 2)
    row["differing"] = {m: int((masks["baseline"][m] != masks["new"][m]).sum()) for m in MASKS}
    if exact:
        for k in trees:
            row[k].update(_agreement(name, masks[k], saved[k]["effective"], exact))
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--baseline", type=Path, default=Path("/tmp/wt-val-base/src"), help="the baseline tree's src")
    ap.add_argument("--grids", nargs="+", choices=list(GRIDS), default=list(GRIDS))
    ap.add_argument("--repeats", type=int, default=9, help="timed calls per tree and grid")
    ap.add_argument("--exact", type=int, default=0, help="candidates for the agreement with the exact check")
    ap.add_argument("--json", type=Path, default=None, help="write the rows here")
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        worker(args.worker)
        return 0
    if not (args.baseline / "dream2real").is_dir():
        print(f"no dream2real package under {args.baseline}; create the baseline with "
              "`git worktree add /tmp/wt-val-base <commit>` or pass --baseline", file=sys.stderr)
        return 2
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.grids:
            rows.append(bench(name, args.baseline, args.repeats, args.exact, Path(tmp)))
            print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    head = (f"{'grid':9} {'poses':>8} {'base M/s':>9} {'new M/s':>8} {'ratio':>6} {'best base':>9} {'best new':>8} "
            f"{'ratio':>6} {'base MB':>8} {'new MB':>7} {'new RSS':>8} {'same masks':>10}")
    print(head)
    for r in rows:
        b, n = r["baseline"], r["new"]
        print(f"{r['grid']:9} {r['poses']:>8} {b['poses_per_s'] / 1e6:>9.2f} {n['poses_per_s'] / 1e6:>8.2f} "
              f"{r['speedup_median']:>6.2f} {b['best_poses_per_s'] / 1e6:>9.2f} {n['best_poses_per_s'] / 1e6:>8.2f} "
              f"{r['speedup_best']:>6.2f} {b['traced_peak_MB']:>8.1f} {n['traced_peak_MB']:>7.1f} "
              f"{n['rss_peak_MB']:>8.1f} {str(not any(r['differing'].values())):>10}")
        if args.exact:
            print(f"{'':9} agreement with the exact check (baseline / new): " + ", ".join(
                f"{k[6:]} {b[k]:.3f} / {n[k]:.3f}" for k in b if k.startswith("agree_")))
    print(f"M/s: million poses per second (median of {args.repeats} calls, and best); MB: traced peak; RSS: the "
          f"process's peak resident set during a call; load average {os.getloadavg()[0]:.2f}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
