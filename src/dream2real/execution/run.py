"""Execute the result of ``imagine`` (RUN/result.json) in the simulated world of its scan."""

from __future__ import annotations

import html
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dream2real.errors import UserError
from dream2real.execution.config import ExecutionConfig
from dream2real.execution.pick_place import PickPlace
from dream2real.execution.result import ExecutionResult, Outcome
from dream2real.execution.symmetry import Symmetry, turned_goals
from dream2real.execution.views import overview_camera
from dream2real.utils.io import read_json, replace_file, require_dir


@dataclass
class RunInput:
    goals: list[np.ndarray]  # goal transforms, best first (the chosen goal first)
    scores: list[float | None]  # each goal's score from imagine (None: not recorded)
    movable_id: int
    movable_name: str
    instruction: str | None
    task_name: str | None


def _matrix(value: Any, where: str) -> np.ndarray:
    if isinstance(value, dict):
        value = value.get("transform")
    try:
        T = np.asarray(value, float)
    except (TypeError, ValueError):
        raise UserError(f"{where} is not a 4x4 matrix") from None
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise UserError(f"{where} must be a finite 4x4 matrix, got shape {T.shape}")
    R = T[:3, :3]
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-3 or np.linalg.det(R) < 0 or not np.allclose(T[3], [0, 0, 0, 1]):
        raise UserError(f"{where} is not a rigid transform")
    return T


def _pose(entry: Any, where: str) -> np.ndarray:
    """A 4x4 from a matrix, ``{transform: 4x4}`` or ``{position, quaternion}``."""
    if isinstance(entry, dict) and "transform" not in entry and "position" in entry and "quaternion" in entry:
        from scipy.spatial.transform import Rotation

        try:
            T = np.eye(4)
            T[:3, :3] = Rotation.from_quat(np.asarray(entry["quaternion"], float)).as_matrix()
            T[:3, 3] = np.asarray(entry["position"], float)
        except (TypeError, ValueError) as exc:
            raise UserError(f"{where} has a bad position/quaternion ({exc})") from None
        return T
    return _matrix(entry, where)


def read_result(run_dir: Path) -> RunInput:
    """Parse RUN/result.json written by ``imagine``; one-line UserError when it is unusable.

    The executed quantity is the rigid *motion* of the object (scanned -> goal). ``imagine``
    writes ``goal.motion`` and, as ``goal.transform`` / ``candidates[*]`` / ``top[*]``, the goal *pose* of the object
    frame (world axes at ``goal.scanned_centroid``); motion = pose @ inv(scanned frame). Without a
    scanned centroid, ``transform`` and ``topk`` entries are taken as motions.
    """
    res = read_json(Path(run_dir) / "result.json", "imagine result (run `dream2real imagine` first)")
    where = f"{Path(run_dir) / 'result.json'}"
    if not isinstance(res, dict) or not isinstance(res.get("goal"), dict) or \
            not ({"transform", "motion"} & set(res["goal"])):
        raise UserError(f"{where} has no goal.transform; re-run `dream2real imagine`")
    mov = res.get("movable")
    if not isinstance(mov, dict) or "id" not in mov:
        raise UserError(f"{where} has no movable {{id, name}}; re-run `dream2real imagine`")
    goal = res["goal"]
    scan_frame = None
    if goal.get("scanned_centroid") is not None:
        scan_frame = np.eye(4)
        try:
            scan_frame[:3, 3] = np.asarray(goal["scanned_centroid"], float).reshape(3)
        except (TypeError, ValueError):
            raise UserError(f"{where}: goal.scanned_centroid must be 3 numbers") from None

    def motion(pose: np.ndarray) -> np.ndarray:
        return pose @ np.linalg.inv(scan_frame) if scan_frame is not None else pose

    scores: list[float | None] = [_score(res.get("score"))]
    if "motion" in goal:
        goals = [_matrix(goal["motion"], f"{where}: goal.motion")]
        if "transform" in goal:
            _matrix(goal["transform"], f"{where}: goal.transform")
    else:
        goals = [motion(_matrix(goal["transform"], f"{where}: goal.transform"))]
    # the goal candidates imagine lists for execution (best first), else the distinct top-k of older runs
    key = next((k for k in ("candidates", "topk", "top") if res.get(k)), "top")
    for i, t in enumerate(res.get(key) or []):
        T = motion(_pose(t, f"{where}: {key}[{i}]"))
        if not any(np.allclose(T, G, atol=1e-5) for G in goals):
            goals.append(T)
            scores.append(_score(t.get("score")) if isinstance(t, dict) else None)
    task = res.get("task") if isinstance(res.get("task"), dict) else {}
    instruction = res.get("instruction") or task.get("instruction")
    task_name = res.get("task_name") or task.get("name") or instruction
    return RunInput(goals, scores, int(mov["id"]), str(mov.get("name", "")), instruction, task_name)


def _score(value: Any) -> float | None:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return None
    return v if np.isfinite(v) else None


def goals_worth_executing(inp: RunInput, min_ratio: float) -> list[np.ndarray]:
    """The goal and the candidates that score at least ``min_ratio`` of its score.

    A candidate far below the chosen goal does not do what was asked as well (a bottle stood on its cap scores
    a fifth of one stood on its base): reaching it instead is not a success. Without comparable scores (none
    recorded, or a best score <= 0) every candidate is kept."""
    best = inp.scores[0] if inp.scores else None
    if best is None or best <= 0 or min_ratio <= 0:
        return list(inp.goals)
    return [G for G, s in zip(inp.goals, inp.scores, strict=True) if s is None or s >= min_ratio * best]


def goals_to_execute(inp: RunInput, sym: Symmetry | None, cfg: ExecutionConfig) -> list[np.ndarray]:
    """The goal motions an execution tries, in order: those worth executing, each also turned about the
    object's axis of revolution when it has one."""
    goals = goals_worth_executing(inp, cfg.min_goal_score_ratio)
    if sym is not None and sym.axis is not None and cfg.axis_turns > 1:
        goals = turned_goals(goals, *sym.axis, steps=cfg.axis_turns)
    return goals


def load_movable_surface(scan_root: Path, movable_id: int,
                         movable_name: str) -> tuple[np.ndarray, np.ndarray, Symmetry]:
    """The perceived object's fused surface points and normals (the robot's view, not ground truth), and its
    symmetry (the axis it is round about, or a ball)."""
    from dream2real.execution.symmetry import object_symmetry

    obj = movable_of(load_scene_model(scan_root), scan_root, movable_id, movable_name)
    if len(obj.points) == 0:
        raise UserError(f"object {obj.id} ({obj.name}) has no fused surface points; rebuild the scene model")
    points, normals = with_underside(obj)
    return points, normals, object_symmetry(obj)


def with_underside(obj) -> tuple[np.ndarray, np.ndarray]:
    """The observed surface points and normals plus the solid's unseen underside (its field's zero level set
    below them, normals from the field's gradient): the two fingers close on the sides of a banana or a can
    lying on the table where the cameras, looking down, saw little."""
    from dream2real.perception.model import solid_points

    pts = np.asarray(obj.points, np.float64)
    nrm = np.asarray(obj.normals, np.float64)
    if obj.sdf is None:
        return pts, nrm
    extra = solid_points(obj)[len(pts):].astype(np.float64)
    if not len(extra):
        return pts, nrm
    h = 0.5 * obj.sdf.voxel_size
    grad = np.stack([obj.sdf.query(extra + h * e) - obj.sdf.query(extra - h * e) for e in np.eye(3)], 1)
    norm = np.linalg.norm(grad, axis=1)
    ok = norm > 1e-9
    return np.concatenate([pts, extra[ok]]), np.concatenate([nrm, grad[ok] / norm[ok, None]])


_LOADED: dict[tuple[str, float], Any] = {}  # the last scene model read from disk, by folder and file time


def load_scene_model(scan_root: Path):
    """The scene model imagine used (cached in SCAN/scene_model), else perceived now.

    One execution reads it twice (the movable's surface, then the closed loop's background): the second read
    is the first one's, while model.json is unchanged."""
    from dream2real.perception.model import SceneModel

    folder = Path(scan_root) / "scene_model"
    if (folder / "model.json").is_file():
        # the model imagine used, as cached: rebuilding with other settings could renumber the objects
        key = (str(folder.resolve()), (folder / "model.json").stat().st_mtime)
        if key not in _LOADED:
            _LOADED.clear()
            _LOADED[key] = SceneModel.load(folder, scan_root)
        model = _LOADED[key]
    else:
        try:
            from dream2real.perception import load_or_build
        except ImportError:
            raise UserError(f"no scene model in {folder}; run `dream2real perceive {scan_root}` first") from None
        model = load_or_build(scan_root)
    return model


def movable_of(model, scan_root: Path, movable_id: int, movable_name: str):
    """The run's movable object in ``model`` (by id, else by name)."""
    try:
        return model.object(movable_id)
    except KeyError:
        try:
            return model.find(movable_name)
        except KeyError:
            raise UserError(f"the scene model of {scan_root} has no object {movable_id} ({movable_name!r}); "
                            "was the run imagined on another scan?") from None


def _png(rgb: np.ndarray) -> bytes:
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(rgb).save(buf, format="PNG")
    return buf.getvalue()


def _gif(frames: list[np.ndarray], fps: int = 12) -> bytes:
    import io

    from PIL import Image

    buf = io.BytesIO()
    ims = [Image.fromarray(f) for f in frames]
    ims[0].save(buf, format="GIF", save_all=True, append_images=ims[1:], duration=int(1000 / fps), loop=0)
    return buf.getvalue()


def execute_run(scan_root: Path, run_dir: Path, cfg: ExecutionConfig | None = None,
                gif: bool = True) -> dict[str, Any]:
    """Run pick-and-place for RUN's goal in the world of SCAN; write the outputs into RUN."""
    from dream2real.benchmark.judge import judge
    from dream2real.scan.format import load_scan
    from dream2real.sim.scene import scene_from_ground_truth
    from dream2real.sim.world import SimWorld

    cfg = cfg or ExecutionConfig()
    scan_root, run_dir = Path(scan_root), Path(run_dir)
    require_dir(run_dir, "run folder", "create it with `dream2real imagine SCAN \"...\" --out RUN`")
    if not os.access(run_dir, os.W_OK):
        raise UserError(f"cannot write in run folder {run_dir}")
    scan = load_scan(scan_root, check_images=False)
    if not scan.has_ground_truth:
        raise UserError(f"{scan_root} has no scene.json: execution runs in the simulator, so it needs a "
                        "simulated scan (`dream2real scan`)")
    inp = read_result(run_dir)
    points, normals, sym = load_movable_surface(scan_root, inp.movable_id, inp.movable_name)
    goals = goals_to_execute(inp, sym, cfg)
    gt = scan.ground_truth()
    if gif and not cfg.gif_every:
        from dataclasses import replace

        cfg = replace(cfg, gif_every=48)  # about 5 frames a second of simulated time (each costs ~45 ms)
    with SimWorld(scene_from_ground_truth(gt)) as world:
        intr, cam = overview_camera(scan=world.scene.scan)
        before = world.render(intr, cam)[0]
        pick = PickPlace(world, cfg)
        pick.symmetry = sym
        result = pick.run(points, normals, goals)
        if cfg.regrasp and result.outcome == Outcome.NO_REACHABLE_GRASP:
            result = _regrasp(pick, result, scan_root, inp, points, normals, goals)
        if cfg.side_grasps_for_goals and result.no_goal_reached and not result.executed:
            result = _from_the_side(pick, result, points, normals, goals)
        if cfg.closed_loop and result.executed and result.goal_index is not None:
            result = _closed_loop(pick, result, scan_root, inp, points, normals, goals)
        after = world.render(intr, cam)[0]
        # EVALUATION (privileged ground truth): the task's success region (benchmark/success.py), if one is defined;
        # the simulated bodies are the true meshes, so the moved body's pose is the true achieved pose
        moved = [n for n, o in world.objects.items() if o.body == result.object_body]
        region = judge(inp.instruction or inp.task_name, gt, moved[0], *world.object_pose(moved[0])) \
            if moved else None
    record = build_record(result, inp, region)
    replace_file(run_dir / "before.png", _png(before))
    replace_file(run_dir / "after.png", _png(after))
    if result.frames and gif:
        replace_file(run_dir / "motion.gif", _gif(result.frames))
        record["files"]["motion"] = "motion.gif"
    replace_file(run_dir / "execution.json", (json.dumps(record, indent=2) + "\n").encode())
    write_report_section(run_dir, record)
    return record


def _regrasp(pick: PickPlace, direct: ExecutionResult, scan_root: Path, inp: RunInput, points: np.ndarray,
             normals: np.ndarray, goals: list[np.ndarray]) -> ExecutionResult:
    """The goal through an intermediate resting pose; the direct attempt's result when none helps."""
    from dream2real.execution.closed_loop import look
    from dream2real.execution.regrasp import regrasp
    from dream2real.imagination.validity import background_union

    cfg = pick.cfg
    model = load_scene_model(scan_root)
    bg = background_union(model, movable_of(model, scan_root, inp.movable_id, inp.movable_name).id)
    res = regrasp(pick, points, normals, goals, lambda M: look(pick, points, bg, M, cfg.retry_tol_m),
                  cfg.regrasp_tries, cfg.regrasp_budget)
    if res is None:
        direct.message += "; no intermediate resting pose makes it reachable either"
        return direct
    return res


def _from_the_side(pick: PickPlace, direct: ExecutionResult, points: np.ndarray, normals: np.ndarray,
                   goals: list[np.ndarray]) -> ExecutionResult:
    """A grasp from above is reachable but no goal is with it, nor through an intermediate pose: one on the
    object's side may be (a can stood on a far shelf level, reached level; a cup held by its side and turned over
    about the hand's own axis). The first result stands if none is."""
    side = pick.run(points, normals, goals, side=True)
    if side.outcome in (Outcome.NO_REACHABLE_GRASP, Outcome.NO_GRASP_CANDIDATES):
        return direct
    side.message = f"{direct.message}; from the object's side: {side.message}"
    return side


def _closed_loop(pick: PickPlace, first: ExecutionResult, scan_root: Path, inp: RunInput, points: np.ndarray,
                 normals: np.ndarray, goals: list[np.ndarray]) -> ExecutionResult:
    """Look with the wrist camera; if the object is not at the goal, one more attempt from where it is seen."""
    from dream2real.execution.closed_loop import look
    from dream2real.imagination.validity import background_union

    cfg = pick.cfg
    model = load_scene_model(scan_root)
    obj = movable_of(model, scan_root, inp.movable_id, inp.movable_name)
    G = goals[first.goal_index]
    q_home = np.array(pick.home_joints, float)
    seen = look(pick, points, background_union(model, obj.id), G, cfg.success_tol_m)
    first.sighting = seen.to_dict()
    # the registration is good to about a centimetre: only an object clearly off its goal (rolled, tipped over,
    # pushed) is taken again; retrying a near miss risks more than it can gain
    if seen.motion is None or seen.error_m is None or seen.error_m <= cfg.retry_tol_m:
        pick.move_to(q_home)
        return first
    pick.move_to(q_home)
    M = seen.motion  # where the robot sees the object now, from its scan pose
    # the object's points moved to where it is seen, and each goal as the motion from there
    again = pick.run(points @ M[:3, :3].T + M[:3, 3], normals @ M[:3, :3].T,
                     [Gk @ np.linalg.inv(M) for Gk in goals])
    if again.executed and again.goal_index is not None:  # a last look, to report (goals[k] = goals2[k] @ M)
        pick.measure_from_scan(again, goals[again.goal_index])
        again.sighting = look(pick, points, background_union(model, obj.id), goals[again.goal_index],
                              cfg.success_tol_m).to_dict()
        pick.move_to(q_home)
    if not again.executed:  # the object was not touched again: it is where the first attempt left it
        first.attempts = [first.summary(), again.summary()]
        first.message = f"{first.message}; a second attempt ({seen.message}) was not possible: {again.message}"
        return first
    again.attempts = [*(first.attempts or [first.summary()]), again.summary()]
    again.regrasp = first.regrasp
    again.message = f"second attempt ({seen.message} after the first): {again.message}"
    again.frames = pick.frames
    again.tool_path = pick.tool_path
    return again


def build_record(result: ExecutionResult, inp: RunInput, region: dict[str, Any] | None) -> dict[str, Any]:
    d = result.to_dict()
    d.pop("object_body", None)
    d["movable"] = {"id": inp.movable_id, "name": inp.movable_name}
    d["instruction"] = inp.instruction
    d["success_region"] = region
    d["in_success_region"] = None if region is None else bool(region["inside"])
    d["files"] = {"before": "before.png", "after": "after.png"}
    return d


def _fmt(v: Any, scale: float = 1.0, unit: str = "", nd: int = 1) -> str:
    return "n/a" if v is None else f"{v * scale:.{nd}f}{unit}"


def report_lines(rec: dict[str, Any]) -> list[tuple[str, str]]:
    plan = ", ".join(f"{p['segment']} {p['status']} {p['time_s'] * 1000:.0f} ms" for p in rec["planning"]) or "n/a"
    rows = [("outcome", f"{rec['outcome']}: {rec['message']}"),
            ("goal candidates", f"{rec['goals_considered']} considered, {rec['goals_unreachable']} unreachable with "
                                f"the chosen grasp removed; executed #{rec['goal_index']}"
                                + (f", released {rec['place_raise_m'] * 1000:.0f} mm above it"
                                   if rec.get("place_raise_m") else "")
                                + ("; the way in grazes what it rests against (no goal was reached without)"
                                   if rec.get("way_in_grazes") else "")),
            ("grasp", "none" if not rec["grasp"] else
             f"quality {rec['grasp']['quality']:.2f} at {rec['grasp']['position']}, "
             f"approach {rec['grasp']['approach']}"),
            ("motion planning (RRT-Connect)", plan),
            ("position error", _fmt(rec["position_error_m"], 100, " cm", 2)),
            ("orientation error", _fmt(rec["orientation_error_deg"], 1, " deg", 1)),
            ("arm at the end", rec["final_arm"])]
    if rec.get("regrasp"):
        steps = rec["regrasp"]["steps"]
        rows.append(("regrasp", f"{len(steps)} intermediate resting pose{'s' if len(steps) > 1 else ''} ("
                     + "; ".join(f"{st['turn_left_deg']:.0f} deg left to turn, put down: {st['outcome']}"
                                 for st in steps)
                     + f"), {rec['regrasp']['seconds']:.1f} s"))
    if rec.get("sighting"):
        rows.append(("closed loop (wrist camera)", rec["sighting"]["message"] +
                     (f"; {len(rec['attempts'])} attempts" if rec.get("attempts") else "")))
    if rec["success_region"] is not None:
        rows.append(("ground-truth success region (evaluation)",
                     f"{rec['success_region']['region']}: {'inside' if rec['in_success_region'] else 'outside'}"))
    return rows


def write_report_section(run_dir: Path, rec: dict[str, Any]) -> None:
    """Write execution.md / execution.html and add an execution section to report.html / report.md if present."""
    rows = report_lines(rec)
    imgs = [("before", rec["files"]["before"]), ("after", rec["files"]["after"])]
    if "motion" in rec["files"]:
        imgs.append(("motion", rec["files"]["motion"]))
    md = ["## Execution", ""] + [f"- **{k}**: {v}" for k, v in rows] + [""] + [f"![{n}]({f})" for n, f in imgs] + [""]
    sec = ['<section id="execution"><h2>Execution</h2><table>']
    sec += [f"<tr><th>{html.escape(k)}</th><td>{html.escape(str(v))}</td></tr>" for k, v in rows]
    sec += ["</table><p>"] + [f'<figure style="display:inline-block"><img src="{f}" alt="{n}"><figcaption>{n}'
                               f"</figcaption></figure>" for n, f in imgs] + ["</p></section>"]
    section = "\n".join(sec)
    replace_file(run_dir / "execution.md", ("# Execution\n\n" + "\n".join(md[2:])).encode())
    replace_file(run_dir / "execution.html", f"<!doctype html><html><body>{section}</body></html>\n".encode())
    for name, text, marker in (("report.html", section, "<section id=\"execution\">"),
                               ("report.md", "\n".join(md), "## Execution")):
        path = run_dir / name
        if not path.is_file():
            continue
        old = path.read_text()
        if marker in old:  # re-running execute replaces its own section
            cut = old.index(marker)
            end = old.find("</section>", cut) + len("</section>") if name.endswith("html") else len(old)
            old = old[:cut] + old[end:]
        if name.endswith("html") and "</body>" in old:
            new = old.replace("</body>", section + "\n</body>", 1)
        else:
            new = old.rstrip("\n") + "\n\n" + text + "\n"
        replace_file(path, new.encode())
