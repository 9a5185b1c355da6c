"""Tables of the open benchmark: success per category, per relation and per way of naming, failure causes."""

from __future__ import annotations

from collections import Counter, defaultdict
from statistics import mean
from typing import Any

from dream2real.benchmark.open.episodes import CATEGORIES
from dream2real.benchmark.report import execution_details
from dream2real.benchmark.store import RunRow


def _variant(r: RunRow) -> str:
    return f"{r.method} ({r.perception}, {r.scorer})"


def _cell(ok: int, n: int) -> str:
    return f"{100.0 * ok / n:.1f}% ({ok}/{n})" if n else "–"


def _counts(rows: list[RunRow], tasks: dict[str, Any], key: Any) -> dict[str, dict[str, list[int]]]:
    """[successes, runs] per variant (in the rows' order) and per ``key(task)``."""
    counts: dict[str, dict[str, list[int]]] = defaultdict(lambda: defaultdict(lambda: [0, 0]))
    for r in rows:
        t = tasks.get(r.task)
        if t is None:
            continue
        c = counts[_variant(r)][key(t)]
        c[1] += 1
        c[0] += int(bool(r.status == "ok" and r.success))
    return counts


def _grouped(rows: list[RunRow], tasks: dict[str, Any], key: Any, title: str, keys: list[str] | None = None) -> str:
    """One row per variant, one column per key, and the total."""
    counts = _counts(rows, tasks, key)
    cols = keys or sorted({k for v in counts.values() for k in v})
    cols = [c for c in cols if any(c in v for v in counts.values())]
    head = [title, *cols, "all"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for v, per in counts.items():
        ok, n = sum(c[0] for c in per.values()), sum(c[1] for c in per.values())
        lines.append("| " + " | ".join([v, *(_cell(*per[c]) if c in per else "–" for c in cols),
                                        f"**{_cell(ok, n)}**"]) + " |")
    return "\n".join(lines)


def _by_key(rows: list[RunRow], tasks: dict[str, Any], key: Any, title: str) -> str:
    """One row per key (relation, way of naming), one column per variant: stays readable with many keys."""
    counts = _counts(rows, tasks, key)
    variants = list(counts)
    keys = sorted({k for per in counts.values() for k in per})
    lines = ["| " + " | ".join([title, *variants]) + " |", "|" + "---|" * (len(variants) + 1)]
    for k in keys:
        lines.append("| " + " | ".join([k, *(_cell(*counts[v][k]) if k in counts[v] else "–" for v in variants)])
                     + " |")
    return "\n".join(lines)


def causes_table(rows: list[RunRow]) -> str:
    by: dict[str, Counter] = defaultdict(Counter)
    for r in rows:
        if not (r.status == "ok" and r.success):
            by[_variant(r)][r.detail.get("cause", "error" if r.status != "ok" else "wrong pose")] += 1
    causes = ["refused", "perception", "imagination", "wrong object", "wrong pose", "unstable", "error", "scan"]
    causes = [c for c in causes if any(c in v for v in by.values())]
    lines = ["| failures by cause | " + " | ".join(causes) + " |", "|" + "---|" * (len(causes) + 1)]
    for v, c in by.items():
        lines.append(f"| {v} | " + " | ".join(str(c.get(k, 0)) for k in causes) + " |")
    return "\n".join(lines)


REFUSALS = (  # the parser's own messages, by what went wrong (dream2real.language)
    ("no object in the scene matches", "a named object was not found (not perceived, or not a word it knows)"),
    ("is ambiguous", "a name fits several objects (e.g. an unparsed 'leftmost', 'small')"),
    ("lists no objects", "perception found no objects"),
    ("no goal in", "no goal understood (e.g. an orientation)"),
)


def refusals_table(rows: list[RunRow]) -> str:
    by: dict[str, Counter] = defaultdict(Counter)
    for r in rows:
        if r.detail.get("cause") == "refused":
            kind = next((label for needle, label in REFUSALS if needle in (r.message or "")), "other")
            by[_variant(r)][kind] += 1
    kinds = [label for _, label in REFUSALS] + ["other"]
    kinds = [k for k in kinds if any(k in v for v in by.values())]
    if not kinds:
        return ""
    lines = ["| refusals by kind | " + " | ".join(kinds) + " |", "|" + "---|" * (len(kinds) + 1)]
    for v, c in by.items():
        lines.append(f"| {v} | " + " | ".join(str(c.get(k, 0)) for k in kinds) + " |")
    return "\n".join(lines)


def physics_table(rows: list[RunRow]) -> str:
    by: dict[str, list[RunRow]] = defaultdict(list)
    for r in rows:
        if "settle_distance" in r.detail:
            by[_variant(r)].append(r)
    lines = ["| judged poses | n | mean penetration (mm) | mean settling distance (mm) | goal met as asked, "
             "not after settling |", "|---|---|---|---|---|"]
    for v, rs in by.items():
        pen = mean(r.detail["penetration"] for r in rs) * 1000
        dist = mean(r.detail["settle_distance"] for r in rs) * 1000
        lost = sum(1 for r in rs if r.detail.get("asked_success") and not r.success)
        lines.append(f"| {v} | {len(rs)} | {pen:.1f} | {dist:.1f} | {lost} |")
    return "\n".join(lines)


def open_report(rows: list[RunRow], tasks: list[Any]) -> list[str]:
    """Markdown parts for the open suite."""
    by_name = {t.name: t for t in tasks}
    times = [r.timings.get("total", 0.0) for r in rows if r.timings]
    parts = [f"Open benchmark: {len(by_name)} episodes in {len({t.scene for t in tasks})} scenes; success is the "
             "episode's predicate on the settled pose of the object the method moved.", "",
             "**Success per category**", "",
             _grouped(rows, by_name, lambda t: t.category, "method (perception, scorer)", list(CATEGORIES)), "",
             "**Success per relation**", "",
             _by_key(rows, by_name, lambda t: str(t.meta.get("relation", "?")).split(":")[0], "relation"), "",
             "**Success per way of naming the moved object**", "",
             _by_key(rows, by_name, lambda t: str(t.meta.get("refer", "?")), "named by"), "",
             causes_table(rows), "", refusals_table(rows), "", physics_table(rows), ""]
    executed = [r for r in rows if r.exec_success is not None]
    if executed:
        as_exec = [RunRow(**{**r.__dict__, "success": r.exec_success}) for r in executed]
        parts += ["**With execution** (the achieved pose after pick and place, the same predicates)", "",
                  _grouped(as_exec, by_name, lambda t: t.category, "method (perception, scorer)", list(CATEGORIES)),
                  "", "**Execution of the predicted goals** (episodes whose goal prediction succeeded)", "",
                  execution_details(rows, lambda r: by_name[r.task].category if r.task in by_name else None,
                                    list(CATEGORIES), "category"), ""]
    if times:
        parts += [f"Mean time per episode (its share of the scan and perception included): {mean(times):.1f} s.", ""]
    return parts
