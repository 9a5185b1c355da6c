"""``dream2real bench``: run the paper's tasks x methods x repeats and print the success tables."""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

NAME = "bench"
HELP = "run the benchmark (open suite or the paper's tasks) and write success tables and a results store"
DESCRIPTION = (
    "Run the benchmark grid. The open suite (default) generates scenes and instructions from seeds across the "
    "spatial vocabulary (positions, supports, orientations, patterns, referring expressions; --split dev to "
    "work, --split test only to report) and judges each on the settled pose, in PyBullet, of the object the "
    "method moved; OUT/results.md has success per category, relation and way of naming, and failures by "
    "cause. The paper suite (--suite paper) runs the paper's 10 tasks x repeats (7 shopping, 5 pool, 10 "
    "shelf), each repeat a seeded shuffle and a fresh scan, judged by ground-truth 3D regions, with tables "
    "like the paper's Tables I and II. Every variant is method (Dream2Real, its ablations) x perception x "
    "scorer. Rows go to OUT/results.sqlite; a rerun skips rows already done, so an interrupted benchmark "
    "resumes. Also writes OUT/results.csv, OUT/success.png and per-run artefacts in OUT/runs/."
)
ORDER = 90


def _csv(text: str) -> list[str]:
    return [s.strip() for s in text.split(",") if s.strip()]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--suite", choices=["open", "paper"], default=None,
                        help="open: generated scenes and instructions across the spatial vocabulary (the default); "
                             "paper: the paper's 10 tasks (the default when --tasks names paper tasks or files)")
    parser.add_argument("--split", default="dev",
                        help="open suite: dev (look at it while working, default), dev2 (a second working split), "
                             "test (run only to report) or all")
    parser.add_argument("--scenes", type=int, default=None, metavar="N",
                        help="open suite: only the split's first N scenes (a quick slice)")
    parser.add_argument("--sensor", default="ideal",
                        help="scan with the ideal depth camera (default) or a realistic one (noise, holes, pose error)")
    parser.add_argument("--tasks", type=_csv, default=None,
                        help="paper suite: comma-separated task names, scene names, 'all', or task files (.yaml); "
                             "open suite: episode names or scene names (open-XXXX) of the split; default all")
    parser.add_argument("--methods", type=_csv, default=["d2r", "physics-only"],
                        help="comma-separated methods (see --list); default d2r,physics-only")
    parser.add_argument("--perception", type=_csv, default=["oracle-labels"],
                        help="comma-separated: oracle-labels (geometric masks + simulator labels, offline), "
                             "basic-labels (geometric masks + colour/shape names: no ground truth, offline), "
                             "learned (SAM + CLIP, needs weights), clip-labels (geometric + CLIP); "
                             "default oracle-labels")
    parser.add_argument("--scorers", type=_csv, default=["relations"],
                        help="comma-separated: relations (offline geometric), clip (needs weights); default relations")
    parser.add_argument("--repeats", type=int, default=None,
                        help="repeats per task (default: the task's, as in the paper)")
    parser.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    parser.add_argument("--backend", choices=["local", "ray"], default="local",
                        help="local worker processes, or Ray tasks (pip install ray)")
    parser.add_argument("--ray-address", default=None, help="Ray cluster address (default: start a local instance)")
    parser.add_argument("--execute", action="store_true", help="also pick and place in the simulator and judge it")
    parser.add_argument("--out", type=Path, default=Path("bench_out"), help="bench folder (default ./bench_out)")
    parser.add_argument("--seed", type=int, default=0, help="repeat r uses seed + r for its shuffle and scan")
    parser.add_argument("--views", type=int, default=16, help="scan views per repeat (default 16)")
    parser.add_argument("--width", type=int, default=480, help="scan image width (default 480)")
    parser.add_argument("--height", type=int, default=360, help="scan image height (default 360)")
    parser.add_argument("--camera", choices=["free", "arm"], default="free",
                        help="free: camera placed directly (fast, default); arm: the Panda's wrist camera")
    parser.add_argument("--grid", default="paper",
                        help="imagination grid: 'paper' (the paper's per scene), a preset, or NXxNYxNZ")
    parser.add_argument("--clip-model", metavar="PATH", default=None,
                        help="CLIP weights (local folder or hub id in the local cache) for the clip scorer and labels")
    parser.add_argument("--sam-model", metavar="PATH", default=None,
                        help="Segment Anything weights (local folder or cached hub id) for --perception learned")
    parser.add_argument("--set", dest="cfg_set", action="append", default=[], metavar="KEY=VALUE",
                        help="set a perception.* or imagination.* config key for every run, e.g. "
                             "imagination.search.fraction=0.02 (repeatable)")
    parser.add_argument("--rerun", action="store_true", help="recompute rows already in the store")
    parser.add_argument("--report-only", action="store_true", help="only rebuild the tables from the store")
    parser.add_argument("--reevaluate", action="store_true",
                        help="re-judge the stored goal poses against the task files' regions (no method is rerun), "
                             "then rebuild the tables")
    parser.add_argument("--list", action="store_true", help="list tasks, methods, perception and scorers, then exit")


def _given(args: argparse.Namespace) -> dict:
    """--set KEY=VALUE options, checked against the config tree (perception, imagination and execution keys)."""
    from dream2real.config import Dream2RealConfig
    from dream2real.errors import UserError
    from dream2real.utils.config import apply, options_given

    given = options_given(args)
    bad = [k for k in given if not k.startswith(("perception.", "imagination.", "execution."))]
    if bad:
        raise UserError(f"--set {bad[0]}: the benchmark takes perception.*, imagination.* and execution.* keys (the "
                        "parser is the rules parser)")
    apply(Dream2RealConfig(), given)  # unknown keys and bad values fail now, not in every run
    return given


def _section(given: dict, name: str) -> dict:
    return {k[len(name) + 1:]: v for k, v in given.items() if k.startswith(name + ".")}


def _list() -> None:
    from dream2real.benchmark.methods import METHODS, PERCEPTIONS, SCORERS
    from dream2real.benchmark.open.episodes import CATEGORIES
    from dream2real.benchmark.open.suite import SPLITS
    from dream2real.benchmark.tasks import builtin_tasks

    print("open suite (--suite open, the default): categories " + ", ".join(CATEGORIES) + "; splits "
          + ", ".join(f"{k} (scene seeds {v.start}-{v.stop - 1})" for k, v in SPLITS.items()))
    print("paper suite (--suite paper) tasks:")
    for t in builtin_tasks():
        print(f"  {t.name:22s} {t.scene:9s} x{t.repeats:<3d} {t.instruction}")
    print("methods:")
    for m in METHODS.names():
        print(f"  {m:22s} {METHODS.create(m).description}")
    print("perception: " + ", ".join(PERCEPTIONS))
    print("scorers: " + ", ".join(SCORERS))


# what a bench folder holds (written by the benchmark): anything else in --out is the user's
BENCH_ENTRIES = frozenset({"suite", "scans", "runs", "results.sqlite", "results.csv", "results.md", "success.png",
                           "results.sqlite-journal", "results.sqlite-wal", "results.sqlite-shm"})


def run(args: argparse.Namespace) -> int:
    from dream2real.benchmark.methods import make_variants
    from dream2real.benchmark.report import bar_chart, markdown_report, write_csv
    from dream2real.benchmark.runner import BenchConfig, ScanSettings, all_keys, reevaluate, run_benchmark
    from dream2real.benchmark.store import ResultsStore
    from dream2real.benchmark.tasks import select_tasks
    from dream2real.errors import UserError
    from dream2real.utils.io import check_output_dir

    if args.list:
        _list()
        return 0
    if args.repeats is not None and args.repeats < 1:
        raise UserError("--repeats must be at least 1")
    if args.workers < 1:
        raise UserError("--workers must be at least 1")
    if args.views < 1 or args.width < 16 or args.height < 16:
        raise UserError("--views must be >= 1 and --width/--height >= 16")
    given = _given(args)
    from dream2real.sim.sensor import SensorConfig

    SensorConfig.preset(args.sensor)  # an unknown sensor fails now
    variants = make_variants(args.methods, args.perception, args.scorers)
    if args.grid != "paper":
        from dream2real.imagination.config import parse_grid

        parse_grid(args.grid)
    out: Path = args.out
    if out.exists() and not out.is_dir():
        check_output_dir(out, False)
    # a bench folder is resumed; any other non-empty folder is the user's, and the bench does not write into it
    foreign = sorted(p.name for p in out.iterdir() if p.name not in BENCH_ENTRIES) if out.is_dir() else []
    if foreign:
        raise UserError(f"--out {out} is not a benchmark folder (it holds {', '.join(foreign[:3])}"
                        f"{', ...' if len(foreign) > 3 else ''}); choose a new or empty folder, or a bench folder to "
                        "resume")
    if not out.resolve().parent.is_dir():
        raise UserError(f"parent folder {out.resolve().parent} of --out does not exist; create it first")
    if (args.report_only or args.reevaluate) and not (out / "results.sqlite").is_file():
        raise UserError(f"no results store in {out}; run the benchmark first (without --report-only/--reevaluate)")
    suite = args.suite or ("paper" if args.tasks and not all(t.startswith("open-") for t in args.tasks) else "open")
    if suite == "open":
        from dream2real.benchmark.open.suite import build_suite, select_episodes

        if args.scenes is not None and args.scenes < 1:
            raise UserError("--scenes must be at least 1")
        tasks = select_episodes(build_suite(args.split, args.out / "suite" / args.split, args.scenes), args.tasks)
    else:
        tasks = select_tasks(args.tasks)
    cfg = BenchConfig(tasks, variants, out, repeats=args.repeats, seed=args.seed, workers=args.workers,
                      backend=args.backend, ray_address=args.ray_address, execute=args.execute,
                      scan=ScanSettings(args.views, args.width, args.height, args.camera, sensor=args.sensor),
                      grid=args.grid,
                      rerun=args.rerun,
                      imagine_overrides={**({"clip.model": args.clip_model} if args.clip_model else {}),
                                         **_section(given, "imagination")},
                      perception_overrides={**{k: v for k, v in (("clip.model", args.clip_model),
                                                                 ("sam.model", args.sam_model)) if v},
                                            **_section(given, "perception")},
                      execution_overrides=_section(given, "execution"))
    wall = None
    if args.reevaluate:
        if not (out / "results.sqlite").is_file():
            raise UserError(f"no results store in {out}; run the benchmark first")
        print(f"bench: re-judged {reevaluate(cfg)} stored goal poses", file=sys.stderr)
    elif not args.report_only:
        n_done = [0]

        def on_row(r) -> None:
            n_done[0] += 1
            state = "ok " if r.success else ("ERR" if r.status != "ok" else "no ")
            total = r.timings.get("total", 0.0)
            print(f"[{n_done[0]}] {state} {r.task} {r.method} ({r.perception}, {r.scorer}) repeat {r.repeat} "
                  f"{total:.1f} s" + (f": {r.message}" if r.status != "ok" else ""), file=sys.stderr, flush=True)

        t0 = time.perf_counter()
        res = run_benchmark(cfg, on_row)
        wall = time.perf_counter() - t0
        print(f"bench: {res['runs']} runs done, {res['skipped']} already in the store, "
              f"{wall / 60:.1f} min", file=sys.stderr)
    if not (out / "results.sqlite").is_file():
        raise UserError(f"no results store in {out}; run the benchmark first (without --report-only)")
    with ResultsStore(out / "results.sqlite") as store:
        rows = store.rows(all_keys(cfg))
    if not rows:
        raise UserError(f"the store in {out} has no rows for this selection of tasks and methods")
    argv = ["dream2real", "bench", *sys.argv[2:]] if sys.argv[1:2] == ["bench"] else None
    md = markdown_report(rows, tasks, wall, " ".join(shlex.quote(a) for a in argv) if argv else None)
    (out / "results.md").write_text(md)
    chart = bar_chart(rows, tasks, out / "success.png")
    write_csv(rows, out / "results.csv")
    print(md)
    print(f"wrote {out / 'results.md'}, {out / 'results.csv'}"
          + (f", {chart}" if chart else " (no chart: matplotlib is not installed)")
          + f" and {out / 'results.sqlite'}", file=sys.stderr)
    return 0
