"""Start-up time of the command line: ``dream2real --help``, this checkout against a baseline checkout's ``src``
in the same run (this machine is shared and noisy, so only the ratio and the minima are meaningful).

    python benchmarks/startup_bench.py [--baseline-src /tmp/wt-base/src] [--repeats 15]

Target (issue 19): under 0.5 s. The baseline is optional: a frozen worktree of an older commit
(``git worktree add /tmp/wt-base <commit>``).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"


def help_times(src: Path, repeats: int) -> list[float]:
    env = {**os.environ, "PYTHONPATH": str(src)}
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        subprocess.run([sys.executable, "-m", "dream2real", "--help"], env=env, check=True, stdout=subprocess.DEVNULL)
        out.append(time.perf_counter() - t)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline-src", type=Path, help="the src folder of a baseline checkout")
    ap.add_argument("--repeats", type=int, default=15)
    args = ap.parse_args()
    rows = [("this checkout", SRC)] + ([("baseline", args.baseline_src)] if args.baseline_src else [])
    # interleave the two so that load changes hit both alike
    times: dict[str, list[float]] = {name: [] for name, _ in rows}
    for _ in range(args.repeats):
        for name, src in rows:
            times[name] += help_times(src, 1)
    print(f"{'dream2real --help':18s} {'min s':>7s} {'median s':>9s}")
    for name, _ in rows:
        print(f"{name:18s} {min(times[name]):7.3f} {statistics.median(times[name]):9.3f}")
    if args.baseline_src:
        ratio = statistics.median(times["baseline"]) / statistics.median(times["this checkout"])
        print(f"speed-up (median): {ratio:.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
