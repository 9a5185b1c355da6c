"""A 3D recording of a scan, its scene model and (for a run) the imagined goal, for the rerun viewer.

Entity tree (world frame of the scene model: z up, metres)::

    world/cameras/NNNN     camera pose, pinhole and (downsized, JPEG) colour image of each view
    world/support          fused background points (table, furniture segmented into it)
    world/levels/...       support surfaces found by perception (closed outlines at their height)
    world/objects/ID_NAME  each object's mesh, with its name on its bounding box
    world/candidates       a run's candidate scores: the best rotation's smoothed score per grid cell,
                           valid cells only, as a heat cloud (viridis: low dark, high yellow)
    world/goal             the chosen goal: the movable's mesh moved there, and the goal frame's axes
    world/execution        after `dream2real execute`: the tool point's trajectory and the settled pose

Why rerun: it writes a self-contained ``.rrd`` file a person can open later, on another machine, in the
native or the web viewer, and its own library reads the file back (used by the tests).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dream2real.errors import UserError

APP_ID = "dream2real"
IMAGE_SCALE = 0.25  # camera images are stored at a quarter of their size: a recording stays a few MB


def _rerun() -> Any:
    try:
        import rerun as rr
    except ImportError:
        raise UserError("`dream2real view` needs the rerun viewer: pip install 'dream2real[view]' "
                        "(scripts/setup.sh installs it)") from None
    return rr


@dataclass
class ViewInputs:
    """What a recording shows: a scene model, and optionally a run (its result, scores, execution)."""

    model: Any  # SceneModel
    scan_root: Path
    run_dir: Path | None = None
    result: dict[str, Any] | None = None
    scores: dict[str, np.ndarray] | None = None
    execution: dict[str, Any] | None = None
    notes: list[str] = field(default_factory=list)


def read_run(run_dir: Path) -> tuple[dict[str, Any], dict[str, np.ndarray] | None, dict[str, Any] | None]:
    """A run folder's result.json, scores.npz (None if absent) and execution.json (None if not executed)."""
    from dream2real.utils.io import read_json

    result = read_json(run_dir / "result.json", "run result")
    scores = None
    if (run_dir / "scores.npz").is_file():
        try:
            with np.load(run_dir / "scores.npz") as z:
                scores = {k: z[k] for k in z.files}
        except (OSError, ValueError) as exc:
            raise UserError(f"{run_dir / 'scores.npz'} is unreadable ({exc}); imagine the run again") from None
    execution = read_json(run_dir / "execution.json", "execution record") \
        if (run_dir / "execution.json").is_file() else None
    return result, scores, execution


def heat_cloud(scores: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) candidate centroid positions and (N,) scores in [0, 1]: per grid cell with a scored valid pose
    (the coarse-to-fine search leaves many cells unscored, NaN), the best such rotation's smoothed score, at
    the centroid that rotation puts the object (``zs - low``)."""
    s = np.asarray(scores.get("smoothed", scores["scores"]), float)
    valid = np.asarray(scores["valid"], bool)
    xs, ys, zs, low = (np.asarray(scores[k], float) for k in ("xs", "ys", "zs", "low"))
    masked = np.where(valid & np.isfinite(s), s, -np.inf)
    best_o = masked.argmax(axis=3)
    best = np.take_along_axis(masked, best_o[..., None], axis=3)[..., 0]
    i, j, k = np.nonzero(np.isfinite(best))
    if not len(i):
        return np.zeros((0, 3)), np.zeros(0)
    pos = np.stack([xs[i], ys[j], zs[k] - low[best_o[i, j, k]]], axis=1)
    val = best[i, j, k]
    span = val.max() - val.min()
    return pos, (val - val.min()) / span if span > 0 else np.ones_like(val)


def _moved(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Points (N, 3) under the rigid transform ``T`` (4, 4)."""
    return np.asarray(p, float) @ T[:3, :3].T + T[:3, 3]


def _colormap(v: np.ndarray) -> np.ndarray:
    from matplotlib import colormaps

    return (colormaps["viridis"](np.clip(v, 0, 1))[:, :3] * 255).astype(np.uint8)


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name).strip("_") or "object"


def _colours(c: np.ndarray) -> np.ndarray:
    c = np.asarray(c)
    return (np.clip(c, 0, 1) * 255).astype(np.uint8) if c.dtype.kind == "f" else c.astype(np.uint8)


def _log_cameras(rec: Any, rr: Any, model: Any, scan: Any) -> None:
    intr = model.intrinsics
    w, h = max(1, int(intr.width * IMAGE_SCALE)), max(1, int(intr.height * IMAGE_SCALE))
    from PIL import Image

    for v, T in enumerate(model.poses):
        path = f"world/cameras/{v:04d}"
        rec.log(path, rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]), static=True)
        rec.log(path, rr.Pinhole(focal_length=[intr.fx * IMAGE_SCALE, intr.fy * IMAGE_SCALE],
                                 principal_point=[intr.cx * IMAGE_SCALE, intr.cy * IMAGE_SCALE],
                                 width=w, height=h, image_plane_distance=0.05,
                                 camera_xyz=rr.ViewCoordinates.RDF), static=True)  # OpenCV axes
        if scan is not None and v < len(scan.poses):
            small = np.asarray(Image.fromarray(scan.rgb(v)).resize((w, h), Image.Resampling.BILINEAR))
            rec.log(path, rr.Image(small).compress(jpeg_quality=85), static=True)


def _log_model(rec: Any, rr: Any, model: Any) -> None:
    from dream2real.perception.supports import scene_levels

    sup = model.support
    if len(sup.points):
        rec.log("world/support", rr.Points3D(sup.points, colors=_colours(sup.colors), radii=0.002), static=True)
    for o in model.objects:
        path = f"world/objects/{o.id:03d}_{_slug(o.name)}"
        if len(o.mesh_triangles):
            rec.log(f"{path}/mesh", rr.Mesh3D(vertex_positions=o.mesh_vertices, triangle_indices=o.mesh_triangles,
                                              vertex_colors=_colours(o.mesh_colors) if len(o.mesh_colors) else None),
                    static=True)
        else:
            rec.log(f"{path}/points", rr.Points3D(o.points, colors=_colours(o.colors), radii=0.002), static=True)
        lo, hi = o.bbox
        rec.log(f"{path}/box", rr.Boxes3D(centers=[(lo + hi) / 2], half_sizes=[(hi - lo) / 2],
                                           labels=[f"{o.id}: {o.name}"]), static=True)
    for oid, levels in sorted(scene_levels(model).items()):
        for n, lv in enumerate(levels):
            loop = np.concatenate([lv.hull, lv.hull[:1]])
            strip = np.column_stack([loop, np.full(len(loop), lv.z)])
            owner = "background" if oid < 0 else f"{oid:03d}"
            rec.log(f"world/levels/{owner}_{n}", rr.LineStrips3D([strip], radii=0.0015,
                                                                 labels=[f"level z={lv.z:.3f} m"
                                                                         + (" (covered)" if lv.covered else "")]),
                    static=True)


def _log_run(rec: Any, rr: Any, inp: ViewInputs) -> None:
    model, result = inp.model, inp.result or {}
    if inp.scores is not None:
        pos, val = heat_cloud(inp.scores)
        if len(pos):
            rec.log("world/candidates", rr.Points3D(pos, colors=_colormap(val), radii=0.003), static=True)
    goal = result.get("goal")
    movable = result.get("movable") or {}
    if goal:
        G = np.asarray(goal["transform"], float)
        rec.log("world/goal", rr.Transform3D(translation=G[:3, 3], mat3x3=G[:3, :3]), static=True)
        rec.log("world/goal/axes", rr.TransformAxes3D(axis_length=0.05), static=True)
        try:
            o = model.object(int(movable.get("id")))
        except (KeyError, TypeError, ValueError):
            inp.notes.append(f"the run's movable object {movable} is not in the scene model; goal drawn as axes only")
        else:
            if len(o.mesh_triangles):
                verts = _moved(np.asarray(goal["motion"], float), o.mesh_vertices)
                rec.log("world/goal_object", rr.Mesh3D(vertex_positions=verts, triangle_indices=o.mesh_triangles,
                                                       albedo_factor=[255, 120, 0, 160]), static=True)
            rec.log("world/goal_label", rr.Points3D([G[:3, 3]], radii=0.006, colors=[[255, 120, 0]],
                                                    labels=[f"goal: {o.name} (score {result.get('score', 0):.3f})"]),
                    static=True)
    ex = inp.execution
    if ex:
        to_model = np.asarray(model.scan_to_model, float)  # execution ran in the simulator's (the scan's) frame
        path = np.asarray(ex.get("tool_path") or [], float).reshape(-1, 3)
        if len(path):
            rec.log("world/execution/tool_path", rr.LineStrips3D([_moved(to_model, path)], radii=0.002,
                                                                 colors=[[230, 25, 75]],
                                                                 labels=[f"tool path ({ex.get('outcome')})"]),
                    static=True)
        else:
            inp.notes.append("execution.json has no tool path (executed by an older version); run "
                             "`dream2real execute` again to see the arm's trajectory")
        ach = (ex.get("achieved_pose") or {}).get("position")
        if ach is not None:
            rec.log("world/execution/settled", rr.Points3D(_moved(to_model, [ach]), radii=0.006, colors=[[230, 25, 75]],
                                                           labels=["settled"]), static=True)


def write_recording(inp: ViewInputs, out: Path) -> Path:
    """Write ``out`` (.rrd), replacing it only once the whole recording is written."""
    rr = _rerun()
    from dream2real.scan.format import load_scan

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.partial")
    scan = load_scan(inp.scan_root, check_images=False)
    rec = rr.RecordingStream(APP_ID)
    try:
        rec.save(str(tmp))
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        _log_cameras(rec, rr, inp.model, scan)
        _log_model(rec, rr, inp.model)
        if inp.result is not None:
            _log_run(rec, rr, inp)
        rec.log("notes", rr.TextDocument(_summary(inp)), static=True)
        rec.flush()
    except BaseException:
        rec.disconnect()
        tmp.unlink(missing_ok=True)  # no half-written recording left behind
        raise
    rec.disconnect()
    tmp.replace(out)
    return out


def _summary(inp: ViewInputs) -> str:
    lines = [f"scan: {inp.scan_root}", "objects: " + ", ".join(f"{o.id}: {o.name}" for o in inp.model.objects)]
    if inp.result is not None:
        task = inp.result.get("task") or {}
        lines += [f"run: {inp.run_dir}", f"instruction: {task.get('instruction', '')}",
                  f"scorer: {inp.result.get('scorer')}, score {inp.result.get('score')}"]
    if inp.execution is not None:
        lines.append(f"execution: {inp.execution.get('outcome')} ({inp.execution.get('message')})")
    return "\n".join(lines + inp.notes)


def recording_entities(path: Path) -> dict[str, list[str]]:
    """Entity path -> component column names of a recording, read back with rerun's own reader."""
    _rerun()
    from rerun.chunk import RrdReader

    store = RrdReader(str(path)).store()
    schema = store.schema()
    return {e: schema.column_names_for(entity_path=e) for e in schema.entity_paths()}


def run_scan(run_dir: Path) -> Path:
    """The scan a run was imagined from (its config.yaml's inputs)."""
    import yaml

    from dream2real.pipeline import CONFIG_FILE

    cfg = run_dir / CONFIG_FILE
    try:
        data = yaml.safe_load(cfg.read_text()) or {}
        scan = Path(data["inputs"]["scan"])
    except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
        raise UserError(f"{cfg} does not name the run's scan ({exc}); pass it with --scan SCAN") from None
    if not scan.is_dir():
        raise UserError(f"the scan of run {run_dir} ({scan}) is not there any more; pass it with --scan SCAN")
    return scan


def describe(path: Path) -> str:
    """One line: what a written recording holds."""
    ents = recording_entities(path)
    cams = sum(1 for e in ents if e.startswith("/world/cameras/"))
    objs = len({e.split("/")[3] for e in ents if e.startswith("/world/objects/")})
    extra = [name for name, key in (("candidates", "/world/candidates"), ("goal", "/world/goal"),
                                    ("tool path", "/world/execution/tool_path")) if key in ents]
    size = path.stat().st_size / 1e6
    return (f"{path} ({size:.1f} MB): {cams} cameras, {objs} objects"
            + (", " + ", ".join(extra) if extra else ""))
