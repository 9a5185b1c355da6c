"""Running the grid: tasks x variants x repeats, in K local worker processes or on Ray.

Work is grouped by (scene, repeat): each group shuffles the scene with the
repeat's seed, scans it once (a fresh scan per repeat, shared by every task and
method of that scene and repeat so methods are compared on identical input),
builds the scene model once per perception choice, then runs each of its
(task, variant) pairs. Rows go to the results store as each run finishes, so an
interrupted benchmark loses at most the runs in flight, and a rerun skips every
row already stored with status ``ok``.
"""

from __future__ import annotations

import importlib
import os
import shutil
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dream2real.benchmark.methods import METHODS, Variant, run_config
from dream2real.benchmark.store import ResultsStore, RunRow
from dream2real.benchmark.success import evaluate, gt_object, predicted_true_pose
from dream2real.benchmark.tasks import TaskDef
from dream2real.errors import UserError, WeightsNotFoundError

DEFAULT_JOB = "dream2real.benchmark.runner:run_group"
STORE_NAME = "results.sqlite"


@dataclass
class ScanSettings:
    """How each repeat's scene is scanned (smaller and faster than `dream2real scan`'s defaults)."""

    views: int = 16
    width: int = 480  # below this, geometric segmentation splits thin objects (plant leaves) into pieces
    height: int = 360
    camera: str = "free"  # free: camera placed directly (fast); arm: the Panda's wrist camera by IK
    shadows: bool = True
    # gap kept between shuffled objects' footprints; 3 cm keeps geometric segmentation from merging neighbours
    shuffle_margin: float = 0.03
    sensor: str = "ideal"  # ideal | realistic (dream2real.sim.sensor): depth noise, holes and camera pose error


@dataclass
class RunSpec:
    task: TaskDef
    variant: Variant
    repeat: int
    seed: int

    @property
    def key(self) -> tuple[Any, ...]:
        v = self.variant
        return (self.task.name, v.method, v.perception, v.scorer, self.repeat, self.seed)


@dataclass
class GroupJob:
    """All runs that share one scan: one scene, one repeat."""

    scene: str
    repeat: int
    seed: int
    runs: list[RunSpec]
    out: str  # bench folder (scans/ and runs/ are inside)
    scan: ScanSettings = field(default_factory=ScanSettings)
    grid: str = "paper"
    imagine_overrides: dict[str, Any] = field(default_factory=dict)
    perception_overrides: dict[str, Any] = field(default_factory=dict)
    execute: bool = False
    execution_overrides: dict[str, Any] = field(default_factory=dict)


@dataclass
class BenchConfig:
    tasks: list[TaskDef]
    variants: list[Variant]
    out: Path
    repeats: int | None = None  # None: each task's default (the paper's)
    seed: int = 0  # repeat r uses seed + r
    workers: int = 1
    backend: str = "local"  # local | ray
    ray_address: str | None = None
    execute: bool = False
    scan: ScanSettings = field(default_factory=ScanSettings)
    grid: str = "paper"
    imagine_overrides: dict[str, Any] = field(default_factory=dict)  # e.g. clip_model
    perception_overrides: dict[str, Any] = field(default_factory=dict)  # e.g. sam_model, clip_model
    execution_overrides: dict[str, Any] = field(default_factory=dict)  # e.g. hand (rows do not key on it: one OUT each)
    rerun: bool = False  # recompute rows already stored
    job: str = DEFAULT_JOB  # "module:function" run per group (tests swap in a stub)


def plan_groups(cfg: BenchConfig, done: set[tuple[Any, ...]] | None = None) -> tuple[list[GroupJob], int]:
    """Group the grid's runs by (scene, repeat); return the groups with work left and the skipped count."""
    done = done or set()
    groups: dict[tuple[str, int], GroupJob] = {}
    skipped = 0
    for t in cfg.tasks:
        for r in range(cfg.repeats or t.repeats):
            seed = cfg.seed + r
            for v in cfg.variants:
                spec = RunSpec(t, v, r, seed)
                if spec.key in done and not cfg.rerun:
                    skipped += 1
                    continue
                g = groups.setdefault((t.scene, r), GroupJob(t.scene, r, seed, [], str(cfg.out), cfg.scan, cfg.grid,
                                                             cfg.imagine_overrides, cfg.perception_overrides,
                                                             cfg.execute, cfg.execution_overrides))
                g.runs.append(spec)
    # the biggest groups first, so K workers finish together
    return sorted(groups.values(), key=lambda g: (-len(g.runs), g.scene, g.repeat)), skipped


def all_keys(cfg: BenchConfig) -> list[tuple[Any, ...]]:
    return [RunSpec(t, v, r, cfg.seed + r).key for t in cfg.tasks for r in range(cfg.repeats or t.repeats)
            for v in cfg.variants]


def _resolve(path: str) -> Callable[..., list[RunRow]]:
    mod, _, fn = path.partition(":")
    return getattr(importlib.import_module(mod), fn)


def _init_worker(threads: int) -> None:
    # K workers share the cores: keep each one's math libraries from oversubscribing them
    os.environ["OMP_NUM_THREADS"] = str(threads)
    os.environ["DREAM2REAL_QUIET"] = "1"
    try:
        import torch

        torch.set_num_threads(threads)
    except ImportError:  # pragma: no cover
        pass


def _run_job(job_path: str, job: GroupJob, store_path: str | None) -> list[RunRow]:
    return _resolve(job_path)(job, store_path)


def run_benchmark(cfg: BenchConfig, on_row: Callable[[RunRow], None] | None = None) -> dict[str, Any]:
    """Run every row of the grid not yet in the store; return counts and the wall time."""
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    store_path = out / STORE_NAME
    t0 = time.perf_counter()
    with ResultsStore(store_path) as store:
        groups, skipped = plan_groups(cfg, store.done_keys())
    total = sum(len(g.runs) for g in groups)
    rows: list[RunRow] = []

    def got(batch: list[RunRow]) -> None:
        rows.extend(batch)
        if on_row:
            for r in batch:
                on_row(r)

    if groups:
        if cfg.backend == "ray":
            from dream2real.benchmark.ray_backend import run_groups_on_ray

            with ResultsStore(store_path) as store:
                for batch in run_groups_on_ray(cfg.job, groups, cfg.ray_address, cfg.workers):
                    for r in batch:
                        store.put(r)  # the driver writes: Ray workers may be on other machines
                    got(batch)
        elif cfg.backend != "local":
            raise UserError(f"unknown back-end {cfg.backend!r}; use local or ray")
        elif cfg.workers <= 1:
            for g in groups:
                got(_run_job(cfg.job, g, str(store_path)))
        else:
            _run_local_pool(cfg, groups, str(store_path), got)
    return {"runs": total, "skipped": skipped, "wall_s": time.perf_counter() - t0, "rows": rows,
            "store": store_path}


def _run_local_pool(cfg: BenchConfig, groups: list[GroupJob], store_path: str,
                    got: Callable[[list[RunRow]], None]) -> None:
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    # spawn: fresh interpreters (PyBullet, torch and OpenMP do not survive fork reliably)
    ctx = mp.get_context("spawn")
    threads = max(1, (os.cpu_count() or 1) // cfg.workers)
    pool = ProcessPoolExecutor(max_workers=cfg.workers, mp_context=ctx, initializer=_init_worker,
                               initargs=(threads,))
    try:
        pending = {pool.submit(_run_job, cfg.job, g, store_path) for g in groups}
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in finished:
                got(f.result())
    except BrokenProcessPool:
        pool.shutdown(wait=False, cancel_futures=True)
        raise UserError("a benchmark worker process died (out of memory or a crash in a native library); the "
                        "runs it finished are stored: rerun the same command to resume") from None
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def reevaluate(cfg: BenchConfig) -> int:
    """Re-judge stored goal poses against the (possibly edited) task regions, without rerunning methods.

    Uses each row's stored world motion and its repeat's scan ground truth; returns the rows updated.
    """
    by_key = {RunSpec(t, v, r, cfg.seed + r).key: t for t in cfg.tasks for r in range(cfg.repeats or t.repeats)
              for v in cfg.variants}
    n = 0
    gts: dict[Path, dict[str, Any]] = {}
    settlers: dict[Path, Any] = {}
    try:
        with ResultsStore(Path(cfg.out) / STORE_NAME) as store:
            n = _reevaluate_rows(cfg, store, by_key, gts, settlers)
    finally:
        for s in settlers.values():
            s.close()
    return n


def _rejudge_episode(task: TaskDef, gt: dict[str, Any], row: RunRow, settlers: dict[Path, Any],
                     root: Path) -> tuple[bool, dict[str, Any]]:
    from dream2real.benchmark.open.judge import judge_motion
    from dream2real.benchmark.open.physics import Settler

    if root not in settlers:
        settlers[root] = Settler(gt)
    keep = {k: row.detail[k] for k in ("moved_object", "match_fraction", "expected") if k in row.detail}
    return judge_motion(task, gt, row.detail.get("moved_object"), np.asarray(row.goal_motion), settlers[root], keep)


def _reevaluate_rows(cfg: BenchConfig, store: ResultsStore, by_key: dict[tuple[Any, ...], TaskDef],
                     gts: dict[Path, dict[str, Any]], settlers: dict[Path, Any]) -> int:
    from dream2real.scan.format import load_scan

    n = 0
    for row in store.rows(by_key):
        if row.status != "ok" or row.goal_motion is None:
            continue
        task = by_key[row.key]
        root = scan_dir(cfg.out, row.scene, row.seed, cfg.scan)
        if root not in gts:
            gts[root] = load_scan(root, check_images=False).ground_truth()
        gt = gts[root]
        if task.category:  # an open episode: settle the moved object again and test the (edited) predicate
            row.success, row.detail = _rejudge_episode(task, gt, row, settlers, root)
            row.settings = {**row.settings, "task": task.to_dict()}
            store.put(row)
            n += 1
            continue
        movable = gt_object(gt, task.movable)
        pos, quat = predicted_true_pose(movable, np.asarray(row.goal_motion))
        outcome = evaluate(task.success, gt, task.movable, pos, quat)
        keep = {k: row.detail[k] for k in ("already_satisfied", "moved_object", "moved_true", "execution")
                if k in row.detail}
        row.success, row.detail = outcome.success, {**outcome.to_dict(), **keep}
        if row.detail.get("moved_true", task.movable) != task.movable:
            row.success, row.detail["cause"] = False, "wrong object"
        row.settings = {**row.settings, "task": task.to_dict()}
        store.put(row)
        n += 1
    return n


# ---------------------------------------------------------------------------- one group (in a worker)
def scan_dir(out: str | Path, scene: str, seed: int, settings: ScanSettings) -> Path:
    s = settings
    name = f"{Path(scene).stem}-seed{seed}-{s.camera}-{s.views}v-{s.width}x{s.height}-m{round(s.shuffle_margin * 1000)}"
    if s.sensor != "ideal":
        name += f"-{s.sensor}"
    return Path(out) / "scans" / name


def ensure_scan(job: GroupJob) -> tuple[Path, float]:
    """The repeat's shuffled scene, scanned once (reused when already on disk)."""
    from dream2real.scan.format import load_scan
    from dream2real.sim.scanner import ScanConfig, scan_scene
    from dream2real.sim.scene import load_scene
    from dream2real.sim.shuffle import shuffle_scene
    from dream2real.sim.world import RenderConfig

    root = scan_dir(job.out, job.scene, job.seed, job.scan)
    if (root / "scene.json").is_file():
        try:
            load_scan(root, check_images=False)
            return root, 0.0
        except UserError:
            shutil.rmtree(root, ignore_errors=True)
    root.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    scene = shuffle_scene(load_scene(job.scene), seed=job.seed, margin=job.scan.shuffle_margin)
    s = job.scan
    from dream2real.sim.sensor import SensorConfig

    cfg = ScanConfig(views=s.views, width=s.width, height=s.height, camera=s.camera, seed=job.seed,
                     render=RenderConfig(shadows=s.shadows), sensor=SensorConfig.preset(s.sensor))
    scan_scene(scene, root, cfg, overwrite=True)
    return root, time.perf_counter() - t0


def run_group(job: GroupJob, store_path: str | None = None) -> list[RunRow]:
    """Scan once, perceive once per perception choice, then run and store each (task, variant)."""
    store = ResultsStore(store_path) if store_path else None
    rows: list[RunRow] = []

    def emit(row: RunRow) -> None:
        rows.append(row)
        if store is not None:
            store.put(row)

    try:
        try:
            scan_root, scan_s = ensure_scan(job)
        except Exception as exc:  # every run of the group fails the same way
            for spec in job.runs:
                emit(_error_row(job, spec, "scan", exc))
            return rows
        from dream2real.scan.format import load_scan

        gt = load_scan(scan_root, check_images=False).ground_truth()
        models: dict[str, Any] = {}
        try:
            for spec in job.runs:
                emit(run_one(job, spec, scan_root, gt, models, scan_s))
                scan_s = 0.0  # counted once, on the group's first run
        finally:
            if SETTLER in models:
                models[SETTLER].close()
    finally:
        if store is not None:
            store.close()
    return rows


def _error_row(job: GroupJob, spec: RunSpec, stage: str, exc: BaseException) -> RunRow:
    msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    if not isinstance(exc, UserError):
        msg = f"{type(exc).__name__}: {msg}"
        print(f"bench: {spec.task.name} {spec.variant.label} repeat {spec.repeat} failed in {stage}:\n"
              + "".join(traceback.format_exception(exc)[-3:]), file=sys.stderr)
    return RunRow(*spec.key[:4], spec.repeat, spec.seed, job.scene, status="error",
                  message=f"{stage}: {msg}", settings=_settings(job, spec))


def _settings(job: GroupJob, spec: RunSpec, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    return {"task": spec.task.to_dict(), "method": METHODS.create(spec.variant.method).to_dict(),
            "variant": asdict(spec.variant), "scan": asdict(job.scan), "grid": job.grid,
            "imagine_overrides": job.imagine_overrides, "perception_overrides": job.perception_overrides,
            "execute": job.execute, "execution_overrides": job.execution_overrides, **(extra or {})}


def _model_for(pipe: Any, scan_root: Path, models: dict[str, Any]) -> tuple[Any, float]:
    """The scene model of the pipeline's perception config, perceived once per scan (and cached on disk)."""
    key = repr(sorted(pipe.config.perception.cache_key().items()))
    if key in models:
        if isinstance(models[key], BaseException):
            raise models[key]  # the same config failed on this scan already: don't rebuild for every run
        return models[key], 0.0
    t0 = time.perf_counter()
    try:
        model = pipe.perceive(scan_root)
    except Exception as exc:
        models[key] = exc
        raise
    models[key] = model
    return model, time.perf_counter() - t0


SETTLER = "__settler__"  # the group's physics world for judging, kept beside its scene models


def _settler(models: dict[str, Any], gt: dict[str, Any]) -> Any:
    if SETTLER not in models:
        from dream2real.benchmark.open.physics import Settler

        models[SETTLER] = Settler(gt)
    return models[SETTLER]


def run_one(job: GroupJob, spec: RunSpec, scan_root: Path, gt: dict[str, Any], models: dict[str, Any],
            scan_s: float = 0.0) -> RunRow:
    from dream2real.pipeline import Pipeline

    task, variant = spec.task, spec.variant
    timings: dict[str, float] = {"scan": scan_s}
    stage = "perception"
    t_start = time.perf_counter()
    extra: dict[str, Any] = {}
    try:
        method = METHODS.create(variant.method)
        config = run_config(variant, job.scene, spec.seed, job.grid, job.imagine_overrides, job.perception_overrides,
                            job.execution_overrides)
        pipe = Pipeline(config, chosen={"perception"})  # the variant's perception, not whatever the scan holds
        model, perceive_s = _model_for(pipe, scan_root, models)
        timings["perceive"] = perceive_s
        extra["perception"] = pipe.config.perception.to_dict()
        stage = "language"
        t0 = time.perf_counter()
        taskspec = pipe.parse(model, task.instruction)
        timings["parse"] = time.perf_counter() - t0
        extra["taskspec"] = taskspec.to_dict()
        stage = "imagination"
        extra["imagine"] = pipe.config.imagination.to_dict()
        t0 = time.perf_counter()
        result = pipe.imagine(model, taskspec, method.predictor)
        timings["imagine"] = time.perf_counter() - t0
        stage = "evaluation"
        G = world_motion(result)
        run_rel = Path("runs") / task.name / variant.slug / f"r{spec.repeat:02d}-seed{spec.seed}"
        if task.category:  # an open-benchmark episode: judged on the settled pose of the object moved
            from dream2real.benchmark.open.judge import judge_episode

            ok, detail = judge_episode(task, gt, model, taskspec.movable, G, _settler(models, gt))
            _write_artefacts(Path(job.out) / run_rel, pipe, result, scan_root, task.instruction)
            exec_ok = None
            if job.execute:  # the achieved pose of the object the robot moved, judged by the same predicate
                stage = "execution"
                t0 = time.perf_counter()
                exec_ok, detail["execution"] = _execute(pipe, scan_root, Path(job.out) / run_rel, task, gt)
                exec_ok = exec_ok and detail.get("moved_object") == task.movable
                timings["execute"] = time.perf_counter() - t0
            timings["total"] = time.perf_counter() - t_start + scan_s
            settled = detail.get("settled_position"), detail.get("settled_quaternion")
            return RunRow(*spec.key[:4], spec.repeat, spec.seed, job.scene, status="ok", success=ok,
                          exec_success=exec_ok, goal_position=settled[0], goal_quaternion=settled[1],
                          goal_motion=np.round(G, 8).tolist(), detail=detail, timings=timings,
                          settings=_settings(job, spec, extra), artefacts=str(run_rel))
        from dream2real.benchmark.open.judge import moved_object

        movable = gt_object(gt, task.movable)
        pos, quat = predicted_true_pose(movable, G)
        outcome = evaluate(task.success, gt, task.movable, pos, quat)
        before = evaluate(task.success, gt, task.movable, np.asarray(movable["position"]),
                          np.asarray(movable["quaternion"]))
        moved = moved_object(model, taskspec.movable, gt)[0]
        detail = {**outcome.to_dict(), "already_satisfied": before.success,
                  "moved_object": taskspec.name(taskspec.movable), "moved_true": moved}
        if moved != task.movable:  # the goal was for another object: a failure, whatever the pose
            outcome.success = False
            detail.update(success=False, cause="wrong object")
        _write_artefacts(Path(job.out) / run_rel, pipe, result, scan_root, task.instruction)
        exec_success = None
        if job.execute:
            stage = "execution"
            t0 = time.perf_counter()
            exec_success, exec_detail = _execute(pipe, scan_root, Path(job.out) / run_rel, task, gt)
            timings["execute"] = time.perf_counter() - t0
            detail["execution"] = exec_detail
        timings["total"] = time.perf_counter() - t_start + scan_s
        return RunRow(*spec.key[:4], spec.repeat, spec.seed, job.scene, status="ok", success=outcome.success,
                      exec_success=exec_success, goal_position=np.round(pos, 6).tolist(),
                      goal_quaternion=np.round(quat, 8).tolist(), goal_motion=np.round(G, 8).tolist(),
                      detail=detail, timings=timings, settings=_settings(job, spec, extra),
                      artefacts=str(run_rel))
    except WeightsNotFoundError:
        raise  # the same for every run: stop the benchmark with the message that says how to get them
    except Exception as exc:
        row = _error_row(job, spec, stage, exc)
        row.timings = timings
        row.settings = _settings(job, spec, extra)
        if task.category:
            from dream2real.benchmark.open.judge import cause_of_error

            # a refusal (or a stage's clear error) is a failed episode, not a broken benchmark; a crash stays an
            # error row (retried on a rerun) and counts as a failure in the tables either way
            if isinstance(exc, UserError):
                row.status, row.success = "ok", False
            row.detail = {"cause": cause_of_error(stage, row.message or ""), "stage": stage}
        return row


def world_motion(result: Any) -> np.ndarray:
    """The world-frame motion taking the scanned movable to its goal.

    ImagineResult has ``goal_motion``; its ``goal_transform`` is the pose of the object
    frame (origin at the scanned centroid, world axes), so motion = transform @ inv(T(centroid)).
    """
    if getattr(result, "goal_motion", None) is not None:
        return np.asarray(result.goal_motion, float)
    T = np.asarray(result.goal_transform, float)
    centroid = getattr(getattr(result, "grid", None), "centroid", None)
    if centroid is None:
        return T  # a plug-in predictor without a grid gives the motion directly
    C = np.eye(4)
    C[:3, 3] = -np.asarray(centroid, float)
    return T @ C


def _write_artefacts(folder: Path, pipe: Any, result: Any, scan_root: Path, instruction: str) -> None:
    """The run's own folder, as `dream2real imagine` writes it (heatmap, renders, result.json, config.yaml)."""
    if folder.exists():
        shutil.rmtree(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    pipe.write(result, folder, scan_root, instruction)


def _execute(pipe: Any, scan_root: Path, run_dir: Path, task: TaskDef,
             gt: dict[str, Any]) -> tuple[bool, dict[str, Any]]:
    """Pick and place in the simulator rebuilt from scene.json; judge the achieved pose by the same region."""
    rec = pipe.execute(scan_root, run_dir, gif=False)
    rec = rec if isinstance(rec, dict) else getattr(rec, "to_dict", lambda: {})()
    achieved = rec.get("achieved_pose")
    info = {"outcome": rec.get("outcome", "unknown"), "message": rec.get("message", ""),
            "position_error_m": rec.get("position_error_m"), "attempts": max(1, len(rec.get("attempts") or [])),
            "regrasp": rec.get("regrasp") is not None}
    if not achieved:
        return False, info
    # the simulated bodies are the true meshes, so the achieved body pose is the true pose
    outcome = evaluate(task.success, gt, task.movable, np.asarray(achieved["position"], float),
                       np.asarray(achieved["quaternion"], float))
    return outcome.success, {**info, **outcome.to_dict()}
