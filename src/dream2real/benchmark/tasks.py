"""Benchmark tasks as data: one YAML file per scene (or per task), validated on load.

A task file has optional file-level defaults (``scene``, ``repeats``) and a list
of ``tasks``, each with a unique ``name``, the ``instruction`` given to the
method, the ``movable`` object's name in the scene, and a ``success`` region
(see :mod:`dream2real.benchmark.success`). The built-in files live in
``dream2real/benchmark/tasks/``; users pass their own with ``--tasks FILE.yaml``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from dream2real.benchmark.success import OBJECT_PARAMS, PARAMS, RELATIONS, TaskError, pattern_template

_FILE_KEYS = {"scene", "repeats", "tasks", "description"}
_TASK_KEYS = {"name", "scene", "repeats", "instruction", "movable", "success", "description", "category", "meta"}


@dataclass(frozen=True)
class TaskDef:
    name: str
    scene: str  # built-in scene name or scene file path
    instruction: str
    movable: str
    success: dict[str, Any] = field(hash=False)
    repeats: int = 5  # default number of repeats (the paper's: 7 shopping, 5 pool, 10 shelf)
    source: str = ""
    # the open benchmark's episodes: their category (reported separately) and what the generator recorded;
    # an episode with a category is judged on the settled pose of the object the method moved
    category: str = ""
    meta: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "scene": self.scene, "instruction": self.instruction, "movable": self.movable,
                "success": self.success, "repeats": self.repeats, "source": self.source, "category": self.category,
                "meta": self.meta}


def _validate_task(t: dict[str, Any], defaults: dict[str, Any], source: str, i: int) -> TaskDef:
    where = f"{source}: tasks[{i}]"
    if not isinstance(t, dict):
        raise TaskError(f"{where} must be a mapping")
    bad = set(t) - _TASK_KEYS
    if bad:
        raise TaskError(f"{where}: unknown key(s) {sorted(bad)}; allowed: {sorted(_TASK_KEYS)}")
    merged = {**defaults, **t}
    for key in ("name", "scene", "instruction", "movable", "success"):
        if key not in merged:
            raise TaskError(f"{where}: missing {key!r}")
    name = str(merged["name"])
    where = f"{source}: task {name!r}"
    succ = merged["success"]
    if not isinstance(succ, dict) or succ.get("type") not in PARAMS:
        raise TaskError(f"{where}: success needs a 'type' out of {', '.join(sorted(PARAMS))}")
    bad = set(succ) - PARAMS[succ["type"]]
    if bad:
        raise TaskError(f"{where}: success type {succ['type']!r} has no parameter(s) {sorted(bad)}; "
                        f"allowed: {sorted(PARAMS[succ['type']] - {'type'})}")
    try:
        repeats = int(merged.get("repeats", 5))
    except (TypeError, ValueError):
        raise TaskError(f"{where}: repeats must be an integer") from None
    if repeats < 1:
        raise TaskError(f"{where}: repeats must be at least 1")
    return TaskDef(name, str(merged["scene"]), str(merged["instruction"]), str(merged["movable"]), dict(succ),
                   repeats, source, str(merged.get("category", "")), dict(merged.get("meta") or {}))


def check_against_scene(task: TaskDef) -> None:
    """Check that the objects, tags and parameters a task names exist in its scene."""
    from dream2real.sim.scene import load_scene

    scene = load_scene(task.scene)
    names = {o.name for o in scene.objects}
    where = f"{task.source}: task {task.name!r}"
    if task.movable not in names:
        raise TaskError(f"{where}: scene {scene.name!r} has no object {task.movable!r} (movable); "
                        f"objects: {', '.join(sorted(names))}")
    s = task.success
    for region in _regions(s, where):
        for key in OBJECT_PARAMS:
            if key in region and region[key] not in names and not (key == "support" and region[key] == "table"):
                raise TaskError(f"{where}: success.{key} {region[key]!r} is not an object of scene {scene.name!r}")
        for ref in region.get("references", []) if isinstance(region.get("references"), list) else []:
            if ref not in names:
                raise TaskError(f"{where}: success.references names {ref!r}, not an object of scene {scene.name!r}")
    required = {"inside": ["container"], "beside": ["reference"], "pattern_gap": ["tag", "template"],
                "upright_on": ["support"]}.get(s["type"], [])
    for key in required:
        if key not in s:
            raise TaskError(f"{where}: success type {s['type']!r} needs {key!r}")
    tags = {t for o in scene.objects for t in o.tags}
    for key in ("tag", "reference_tag"):
        if key in s and s[key] not in tags:
            raise TaskError(f"{where}: no object of scene {scene.name!r} is tagged {s[key]!r}")
    if s["type"] == "pattern_gap":
        pattern_template(s["template"])
    if s["type"] == "upright_on":
        rel = s.get("relation", "none")
        if rel not in RELATIONS:
            raise TaskError(f"{where}: relation {rel!r} is unknown; use one of {', '.join(RELATIONS)}")
        if rel != "none" and "reference" not in s and "reference_tag" not in s:
            raise TaskError(f"{where}: relation {rel!r} needs 'reference' or 'reference_tag'")


def _regions(success: dict[str, Any], where: str) -> list[dict[str, Any]]:
    """The region and, for an ``all`` region, every sub-region (checked to be known types with known parameters)."""
    if success.get("type") != "all":
        return [success]
    from dream2real.benchmark.predicates import check_subpredicates

    try:
        subs = check_subpredicates(success)
    except TaskError as exc:
        raise TaskError(f"{where}: {exc}") from None
    return [success] + [r for sub in subs for r in _regions(sub, where)]


def parse_task_file(data: Any, source: str) -> list[TaskDef]:
    if not isinstance(data, dict) or not isinstance(data.get("tasks"), list) or not data["tasks"]:
        raise TaskError(f"{source}: a task file must be a mapping with a non-empty 'tasks' list")
    bad = set(data) - _FILE_KEYS
    if bad:
        raise TaskError(f"{source}: unknown key(s) {sorted(bad)}; allowed: {sorted(_FILE_KEYS)}")
    defaults = {k: data[k] for k in ("scene", "repeats") if k in data}
    return [_validate_task(t, defaults, source, i) for i, t in enumerate(data["tasks"])]


def load_task_file(path: str | Path, text: str | None = None, check: bool = True) -> list[TaskDef]:
    """Load (and by default check against its scene) a task file; ``text`` overrides reading ``path``."""
    path = Path(path)
    source = path.name if text is not None else str(path)
    if text is None:
        if not path.is_file():
            raise TaskError(f"task file {path} not found")
        try:
            text = path.read_text()
        except (OSError, UnicodeDecodeError) as exc:
            raise TaskError(f"cannot read task file {path}: {exc}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        loc = f" at line {mark.line + 1}" if mark is not None else ""
        raise TaskError(f"task file {path} is not valid YAML{loc}") from None
    tasks = parse_task_file(data, source)
    if check:
        for t in tasks:
            check_against_scene(t)
    return tasks


def builtin_task_files() -> list[str]:
    files = resources.files("dream2real.benchmark").joinpath("tasks")
    return sorted(p.name for p in files.iterdir() if p.name.endswith(".yaml"))


def builtin_tasks(check: bool = False) -> list[TaskDef]:
    """The paper's 10 tasks, in file order (shopping, pool, shelf)."""
    out: list[TaskDef] = []
    order = {"shopping.yaml": 0, "pool.yaml": 1, "shelf.yaml": 2}
    for name in sorted(builtin_task_files(), key=lambda n: (order.get(n, 9), n)):
        res = resources.files("dream2real.benchmark").joinpath("tasks").joinpath(name)
        out.extend(load_task_file(Path(name), res.read_text(), check=check))
    _check_unique(out)
    return out


def _check_unique(tasks: list[TaskDef]) -> None:
    seen: dict[str, str] = {}
    for t in tasks:
        if t.name in seen:
            raise TaskError(f"task name {t.name!r} is defined twice ({seen[t.name]} and {t.source}); "
                            "names must be unique")
        seen[t.name] = t.source


def select_tasks(selectors: list[str] | None) -> list[TaskDef]:
    """Tasks named by ``selectors``: task names, scene names (all their tasks), or task file paths.

    ``None`` or ``["all"]`` selects the 10 built-in tasks.
    """
    builtin = builtin_tasks()
    if not selectors or selectors == ["all"]:
        return builtin
    by_name = {t.name: t for t in builtin}
    chosen: list[TaskDef] = []
    for sel in selectors:
        if sel in by_name:
            chosen.append(by_name[sel])
        elif any(t.scene == sel for t in builtin):
            chosen.extend(t for t in builtin if t.scene == sel)
        elif sel.endswith((".yaml", ".yml")) or "/" in sel:
            chosen.extend(load_task_file(sel))
        else:
            scenes = sorted({t.scene for t in builtin})
            raise TaskError(f"unknown task {sel!r}; choose task names ({', '.join(by_name)}), scene names "
                            f"({', '.join(scenes)}), 'all', or a task file path (.yaml)")
    unique: dict[str, TaskDef] = {}
    for t in chosen:
        if t.name in unique and unique[t.name] != t:
            _check_unique([unique[t.name], t])
        unique[t.name] = t
    return list(unique.values())
