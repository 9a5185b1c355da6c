"""Success tables shaped like the paper's Tables I (tabletop) and II (shelf), and a bar chart.

Each cell is the success rate over the repeats that ran: ``86% (6/7)``. A run
that raised counts as a failure (a method that gives no goal pose has failed);
the ``errors`` column says how many of a row's runs did, so a broken
installation is not mistaken for a weak method.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from statistics import median
from typing import Any

from dream2real.benchmark.store import RunRow
from dream2real.benchmark.tasks import TaskDef

TABLE_II_SCENES = {"shelf"}  # 6-DoF tasks go to Table II, as in the paper


def _variant(r: RunRow) -> tuple[str, str, str]:
    return (r.method, r.perception, r.scorer)


def _label(v: tuple[str, str, str]) -> str:
    return f"{v[0]} ({v[1]}, {v[2]})"


def summarise(rows: list[RunRow], tasks: list[TaskDef]) -> dict[str, Any]:
    """Per variant and task: successes, runs, errors; per variant: mean success over tasks."""
    cells: dict[tuple[str, str, str], dict[str, list[int]]] = defaultdict(lambda: defaultdict(lambda: [0, 0, 0]))
    for r in rows:
        c = cells[_variant(r)][r.task]
        c[1] += 1
        if r.status == "ok" and r.success:
            c[0] += 1
        if r.status != "ok":
            c[2] += 1
    order = [t.name for t in tasks]
    summary: dict[str, Any] = {}
    for v, per_task in cells.items():
        rates = [per_task[t][0] / per_task[t][1] for t in order if per_task[t][1]]
        summary[_label(v)] = {
            "tasks": {t: {"success": per_task[t][0], "runs": per_task[t][1], "errors": per_task[t][2]}
                      for t in order if per_task[t][1]},
            "mean": 100.0 * sum(rates) / len(rates) if rates else float("nan"),
            "errors": sum(c[2] for c in per_task.values()),
        }
    return summary


def _cell(c: dict[str, int] | None) -> str:
    if not c:
        return "–"
    return f"{100.0 * c['success'] / c['runs']:.0f}% ({c['success']}/{c['runs']})"


def _table(title: str, tasks: list[TaskDef], summary: dict[str, Any]) -> str:
    names = [t.name for t in tasks]
    head = ["method (perception, scorer)", *names, "mean", "errors"]
    lines = [f"**{title}**", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for label, s in summary.items():
        cells = [s["tasks"].get(n) for n in names]
        if not any(cells):
            continue
        rates = [c["success"] / c["runs"] for c in cells if c]
        mean = 100.0 * sum(rates) / len(rates)
        errs = sum(c["errors"] for c in cells if c)
        lines.append("| " + " | ".join([label, *(_cell(c) for c in cells), f"**{mean:.1f}%**", str(errs)]) + " |")
    return "\n".join(lines)


def timing_table(rows: list[RunRow]) -> str:
    """Median seconds per stage and variant (scan time is per repeat, shared by the repeat's runs)."""
    stages = ["scan", "perceive", "parse", "imagine", "execute", "total"]
    by: dict[tuple[str, str, str], list[RunRow]] = defaultdict(list)
    for r in rows:
        if r.status == "ok":
            by[_variant(r)].append(r)
    present = [s for s in stages if any(s in r.timings for rs in by.values() for r in rs)]
    lines = ["| method (perception, scorer) | runs | " + " | ".join(f"{s} (median s)" for s in present) + " |",
             "|" + "---|" * (len(present) + 2)]
    for v, rs in by.items():
        vals = []
        for s in present:
            xs = [r.timings[s] for r in rs if s in r.timings and (s != "scan" or r.timings[s] > 0)
                  and (s != "perceive" or r.timings[s] > 0)]
            vals.append(f"{median(xs):.2f}" if xs else "–")
        lines.append(f"| {_label(v)} | {len(rs)} | " + " | ".join(vals) + " |")
    return "\n".join(lines)


def markdown_report(rows: list[RunRow], tasks: list[TaskDef], wall_s: float | None = None,
                    command: str | None = None) -> str:
    summary = summarise(rows, tasks)
    t1 = [t for t in tasks if t.scene not in TABLE_II_SCENES]
    t2 = [t for t in tasks if t.scene in TABLE_II_SCENES]
    parts = ["# Benchmark results", ""]
    if command:
        parts += [f"Command: `{command}`", ""]
    if wall_s is not None:
        parts += [f"Wall time of this invocation: {wall_s / 60:.1f} min ({len(rows)} runs in the tables).", ""]
    if any(t.category for t in tasks):
        from dream2real.benchmark.open.report import open_report

        parts += open_report(rows, [t for t in tasks if t.category])
        t1 = [t for t in t1 if not t.category]
        t2 = [t for t in t2 if not t.category]
    if t1 or t2:
        parts += ["Success rate of goal-pose prediction per task (successes / repeats).", ""]
    if t1:
        parts += [_table("Table I: tabletop tasks (shopping, pool)", t1, summary), ""]
    if t2:
        parts += [_table("Table II: 6-DoF shelf tasks", t2, summary), ""]
    if t1 and t2:
        parts += [_table("All tasks", tasks, summary), ""]
    paper = [t for t in tasks if not t.category]
    if paper and any(r.exec_success is not None for r in rows):
        parts += [execution_table(rows, paper), "",
                  "**Execution of the predicted goals** (runs whose goal prediction succeeded)", "",
                  execution_details(rows, lambda r: r.task, [t.name for t in paper]), ""]
    parts += ["**Timings**", "", timing_table(rows), ""]
    errors = [r for r in rows if r.status != "ok"]
    if errors:
        msgs: dict[str, int] = defaultdict(int)
        for r in errors:
            msgs[f"{r.method}: {r.message}"] += 1
        parts += ["**Errors** (counted as failures above)", ""]
        parts += [f"- {n} x {m}" for m, n in sorted(msgs.items(), key=lambda kv: -kv[1])[:10]]
        parts.append("")
    return "\n".join(parts)


def execution_table(rows: list[RunRow], tasks: list[TaskDef]) -> str:
    names = [t.name for t in tasks]
    by: dict[tuple[str, str, str], dict[str, list[int]]] = defaultdict(lambda: defaultdict(lambda: [0, 0]))
    for r in rows:
        if r.exec_success is not None:
            c = by[_variant(r)][r.task]
            c[0] += int(r.exec_success)
            c[1] += 1
    lines = ["**With execution** (achieved pose after pick and place, same success regions)", "",
             "| method (perception, scorer) | " + " | ".join(names) + " |", "|" + "---|" * (len(names) + 1)]
    for v, per in by.items():
        cells = [f"{100 * per[n][0] / per[n][1]:.0f}% ({per[n][0]}/{per[n][1]})" if per[n][1] else "–" for n in names]
        lines.append(f"| {_label(v)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def execution_details(rows: list[RunRow], group_of: Callable[[RunRow], str | None], groups: list[str],
                      title: str = "task") -> str:
    """Execution of the runs whose goal prediction succeeded, per group: how many ended in the success region,
    the achieved pose's median distance from the goal, the outcomes, the second attempts, the median time, and
    any "success" outcome outside the region (the executor's own tolerance said placed, the region did not)."""
    stats: dict[str, dict[str, Any]] = {g: {"n": 0, "ok": 0, "err": [], "out": defaultdict(int), "t": [], "two": 0,
                                            "regrasp": 0, "false_ok": 0} for g in groups}
    for r in rows:
        g = group_of(r)
        if r.exec_success is None or not r.success or g not in stats:
            continue
        st, ex = stats[g], (r.detail or {}).get("execution", {})
        st["n"] += 1
        st["ok"] += int(bool(r.exec_success))
        st["out"][ex.get("outcome", "unknown")] += 1
        st["two"] += int(ex.get("attempts", 1) > 1 and not ex.get("regrasp"))
        st["regrasp"] += int(bool(ex.get("regrasp")))
        st["false_ok"] += int(ex.get("outcome") == "success" and not r.exec_success)
        if ex.get("position_error_m") is not None:
            st["err"].append(100 * float(ex["position_error_m"]))
        if r.timings.get("execute") is not None:
            st["t"].append(float(r.timings["execute"]))
    lines = [f"| {title} | goals predicted | executed in the region | median error (cm) | outcomes | second "
             "attempts | regrasps | \"success\" outside the region | median time (s) |", "|" + "---|" * 9]
    tot = {"n": 0, "ok": 0, "two": 0, "regrasp": 0, "false_ok": 0}
    for g in groups:
        st = stats[g]
        if not st["n"]:
            continue
        for k in tot:
            tot[k] += st[k]
        outs = ", ".join(f"{k} {v}" for k, v in sorted(st["out"].items(), key=lambda kv: -kv[1]))
        med = f"{median(st['err']):.1f}" if st["err"] else "–"
        tm = f"{median(st['t']):.1f}" if st["t"] else "–"
        lines.append(f"| {g} | {st['n']} | {100 * st['ok'] / st['n']:.0f}% ({st['ok']}/{st['n']}) | {med} | {outs} | "
                     f"{st['two']} | {st['regrasp']} | {st['false_ok']} | {tm} |")
    if tot["n"]:
        lines.append(f"| **all** | {tot['n']} | **{100 * tot['ok'] / tot['n']:.0f}%** ({tot['ok']}/{tot['n']}) | | | "
                     f"{tot['two']} | {tot['regrasp']} | {tot['false_ok']} | |")
    return "\n".join(lines)


def write_csv(rows: list[RunRow], path: Path) -> Path:
    """One line per run (the store's columns; JSON columns as JSON text) for spreadsheets and pandas."""
    import csv

    recs = [r.to_record() for r in rows]
    with Path(path).open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(recs[0]) if recs else ["task"])
        w.writeheader()
        w.writerows(recs)
    return Path(path)


def bar_chart(rows: list[RunRow], tasks: list[TaskDef], path: Path) -> Path | None:
    """Grouped bars: success % per task, one bar per variant. None when matplotlib is missing."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    summary = summarise(rows, tasks)
    labels = list(summary)
    names = [t.name for t in tasks if any(t.name in s["tasks"] for s in summary.values())]
    if not labels or not names:
        return None
    fig, ax = plt.subplots(figsize=(max(6.0, 0.9 * (len(names) + 1)), 4.2 + 0.22 * len(labels)), dpi=110)
    width = 0.8 / len(labels)
    xs = list(range(len(names) + 1))
    for i, label in enumerate(labels):
        s = summary[label]
        vals = [100.0 * s["tasks"][n]["success"] / s["tasks"][n]["runs"] if n in s["tasks"] else 0.0 for n in names]
        vals.append(s["mean"])
        ax.bar([x + (i - (len(labels) - 1) / 2) * width for x in xs], vals, width, label=label)
    ax.set_xticks(xs)
    ax.set_xticklabels([*names, "mean"], rotation=35, ha="right", fontsize=8)
    ax.set_ylabel("success (%)")
    ax.set_ylim(0, 105)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.32), ncol=2, frameon=False)
    ax.set_title("Goal-pose success per task")
    fig.tight_layout()
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return path
