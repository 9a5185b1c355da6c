"""``dream2real demo``: the whole pipeline end to end, offline: scan, perceive, parse, imagine, execute."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

NAME = "demo"
HELP = "run everything end to end offline on a simulated scene: scan, perceive, parse, imagine, execute, report"
DESCRIPTION = (HELP + ". Writes OUT/scan (the RGB-D scan and scene model) and OUT/run (goal pose, score heatmap, "
               "before/after images, motion.gif, report.html).")
ORDER = 5
INPUTS = ("scene", "config")  # paths it reads (no output may touch them)

DEFAULT_INSTRUCTION = {
    "shopping": "put the apple inside the blue and white bowl",
    "pool": "complete the triangle with the black ball",
    "pool-x": "put the black ball so the balls form an X",
    "shelf": "stand the lying bottle upright to make a row with the other bottles",
}


# the default scan: the benchmarks' (16 views at 480x360, where every figure of docs/RESULTS.md was measured)
SCAN_VIEWS, SCAN_SIZE = 16, (480, 360)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from dream2real.config import Dream2RealConfig
    from dream2real.utils.config import add_options

    parser.add_argument("instruction", nargs="?", default=None,
                        help=f"what to do (default for shopping: {DEFAULT_INSTRUCTION['shopping']!r})")
    parser.add_argument("--scene", default="shopping", help="built-in scene name or scene file (default shopping)")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default ./runs/demo-SCENE)")
    parser.add_argument("--views", type=int, default=None, help=f"scan views (default {SCAN_VIEWS}, 8 with --fast)")
    parser.add_argument("--width", type=int, default=None,
                        help=f"scan image width (default {SCAN_SIZE[0]}, 320 with --fast)")
    parser.add_argument("--height", type=int, default=None,
                        help=f"scan image height (default {SCAN_SIZE[1]}, 240 with --fast)")
    parser.add_argument("--fast", action="store_true", help="fewer, smaller views and no shadows (a quick look)")
    parser.add_argument("--no-gif", action="store_true", help="do not record motion.gif")
    parser.add_argument("--overwrite", action="store_true", help="replace a non-empty output folder")
    add_options(parser, Dream2RealConfig, ("perception", "language", "imagination", "execution"))


def _stage(msg: str) -> None:
    print(f"[demo] {msg}", flush=True)


def _index_html(run_dir: Path, summary: list[str]) -> None:
    """Make sure report.html exists and links every image of the run."""
    import html

    from dream2real.utils.io import replace_file

    report = run_dir / "report.html"
    images = sorted(p.name for p in run_dir.iterdir() if p.suffix.lower() in (".png", ".gif", ".jpg"))
    empty = "<!doctype html><html><body><h1>Dream2Real demo</h1></body></html>"
    text = report.read_text() if report.is_file() else empty
    unlinked = [n for n in images if n not in text]
    block = ['<section id="demo"><h2>Summary</h2><ul>'] + [f"<li>{html.escape(s)}</li>" for s in summary] + ["</ul>"]
    if unlinked:
        block += ["<h3>All images</h3><p>"] + [f'<a href="{n}"><img src="{n}" alt="{n}" style="max-width:320px">'
                                               f"</a>" for n in unlinked] + ["</p>"]
    block.append("</section>")
    section = "\n".join(block)
    text = text.replace("</body>", section + "\n</body>", 1) if "</body>" in text else text + section
    replace_file(report, text.encode())


def _figures_meanwhile(pipe, result, run_dir: Path):
    """Render the run's figures (heatmap, best, top-k) in a forked process while the robot acts, where there is
    a second core; returns the function that waits for them (and renders them here if the child failed).

    The figures need the point renderer, and so torch (about 2 s to import here); execution needs neither.
    """
    import multiprocessing as mp

    from dream2real.imagination.output import FIGURES
    from dream2real.utils.fork import fork_helps

    def here() -> None:
        pipe.write_figures(result, run_dir)

    if not fork_helps():
        here()
        return lambda: None
    child = mp.get_context("fork").Process(target=here, daemon=True)
    child.start()

    def wait() -> None:
        child.join(120.0)
        if child.is_alive():
            child.kill()
            child.join()
        if child.exitcode != 0 or not all((run_dir / name).is_file() for name in FIGURES):
            here()

    return wait


def _view(pipe, scan_dir: Path, run_dir: Path) -> bool:
    """The run's 3D recording, where the rerun viewer's library is installed (the `view` extra)."""
    import importlib.util

    if importlib.util.find_spec("rerun") is None:
        return False
    pipe.view(scan_dir, run_dir / "view.rrd", run_dir)
    return True


def run(args: argparse.Namespace) -> int:
    from dream2real.config import Dream2RealConfig
    from dream2real.errors import UserError
    from dream2real.execution import Outcome
    from dream2real.pipeline import Pipeline
    from dream2real.sim.scanner import ScanConfig, scan_scene
    from dream2real.sim.scene import load_scene
    from dream2real.sim.world import RenderConfig
    from dream2real.utils.config import from_args
    from dream2real.utils.io import atomic_output_dir, check_output_dir

    scene = load_scene(args.scene)
    if args.instruction is not None and not args.instruction.strip():
        raise UserError("the instruction is empty; say what to move and where, or leave it out for the scene's "
                        "default")
    instruction = args.instruction or DEFAULT_INSTRUCTION.get(scene.name)
    if not instruction:
        raise UserError(f"scene {scene.name!r} has no default instruction; give one, e.g. "
                        f"dream2real demo --scene {args.scene} \"put the ... inside the ...\"")
    views = args.views if args.views is not None else (8 if args.fast else SCAN_VIEWS)
    if views < 1:
        raise UserError("--views must be at least 1")
    size = (args.width or (320 if args.fast else SCAN_SIZE[0]), args.height or (240 if args.fast else SCAN_SIZE[1]))
    if not all(16 <= v <= 4096 for v in size):
        raise UserError(f"--width and --height must be between 16 and 4096 pixels, not {size[0]}x{size[1]}")
    out = args.out or Path("runs") / f"demo-{scene.name}"
    if args.out is None:
        out.parent.mkdir(parents=True, exist_ok=True)
    check_output_dir(out, args.overwrite)
    cfg, chosen = from_args(Dream2RealConfig, args)
    # object names: the configured labeller (auto: CLIP where its weights are present, else names measured from
    # shape and colour, grounded through the lexicon); never the simulator's unless --labels oracle says so
    pipe = Pipeline(cfg, chosen | {"perception.labels"})

    t_all = time.perf_counter()
    with atomic_output_dir(out, args.overwrite) as tmp:
        scan_dir, run_dir = tmp / "scan", tmp / "run"
        t0 = time.perf_counter()
        _stage(f"1/5 scanning scene {scene.name!r} with {views} views at {size[0]}x{size[1]} ...")
        scan_scene(scene, scan_dir, ScanConfig(views=views, width=size[0], height=size[1],
                                               render=RenderConfig(shadows=not args.fast)))
        _stage(f"    scan done in {time.perf_counter() - t0:.1f} s")
        t0 = time.perf_counter()
        labels = pipe.config.perception.labels
        _stage(f"2/5 building the scene model (segmentation, association, geometry; labels: {labels}"
               + (", privileged simulator names" if labels == "oracle" else "") + ") ...")
        model = pipe.perceive(scan_dir)
        labels = str(model.config.get("labeler", labels))
        _stage(f"    {len(model.objects)} objects in {time.perf_counter() - t0:.1f} s, named by {labels}"
               + {"oracle": " (privileged: the simulator's names)",
                  "basic": " (measured shape and colour; nouns grounded through the lexicon)"}.get(labels, "")
               + ": " + ", ".join(o.name for o in model.objects))
        _stage(f"3/5 parsing {instruction!r} ...")
        task = pipe.parse(model, instruction)
        t0 = time.perf_counter()
        _stage("4/5 imagining rearrangements and scoring them ...")
        result = pipe.imagine(model, task)
        pipe.write(result, run_dir, out / "scan", instruction, figures=False)
        _stage(f"    goal pose in {time.perf_counter() - t0:.1f} s")
        figures = _figures_meanwhile(pipe, result, run_dir)
        t0 = time.perf_counter()
        _stage("5/5 executing with the simulated Panda (grasp, IK, RRT-Connect, place) ...")
        rec = pipe.execute(scan_dir, run_dir, gif=not args.no_gif)
        _stage(f"    executed in {time.perf_counter() - t0:.1f} s")
        figures()
        viewed = _view(pipe, scan_dir, run_dir)
        from dream2real.cli.commands.execute import add_execution_summary

        summary = [f"instruction: {instruction}", f"scene: {scene.name}, {views} views at {size[0]}x{size[1]}",
                   f"object names: {labels}" + (" (privileged: the simulator's names)" if labels == "oracle" else ""),
                   add_execution_summary(rec), f"total time {time.perf_counter() - t_all:.0f} s"]
        _index_html(run_dir, summary)
    print("\n".join(summary))
    print(f"report: {out / 'run' / 'report.html'}")
    if viewed:
        from dream2real.cli.commands.view import viewer_binary

        rrd = out / "run" / "view.rrd"
        print(f"3D view: {rrd} (open with: {viewer_binary() or 'rerun'} {rrd})")
    sys.stdout.flush()
    return 0 if rec["outcome"] == Outcome.SUCCESS else 1
