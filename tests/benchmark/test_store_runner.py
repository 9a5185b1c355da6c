"""The results store resumes; the grid runs on K local workers; the CLI reports and rejects bad input."""

from __future__ import annotations

from pathlib import Path

import pytest

from dream2real.benchmark.methods import make_variants
from dream2real.benchmark.report import markdown_report
from dream2real.benchmark.runner import BenchConfig, all_keys, run_benchmark
from dream2real.benchmark.store import ResultsStore, RunRow
from dream2real.benchmark.tasks import select_tasks
from dream2real.errors import UserError
from tests.helpers import assert_one_line_error, optional_module, run_cli

STUB = "tests.benchmark.stubs:fake_group"


def _cfg(out: Path, **kw) -> BenchConfig:
    return BenchConfig(select_tasks(["apple-in-bowl", "pool-triangle"]),
                       make_variants(["d2r", "physics-only"], ["oracle-labels"], ["relations"]), out,
                       repeats=2, job=STUB, **kw)


def _calls(out: Path) -> list[str]:
    f = out / "calls.txt"
    return f.read_text().splitlines() if f.is_file() else []


def test_store_roundtrip_and_key(tmp_path: Path) -> None:
    with ResultsStore(tmp_path / "r.sqlite") as s:
        row = RunRow("t", "d2r", "oracle-labels", "relations", 0, 0, "shopping", success=True,
                     goal_position=[1.0, 2.0, 3.0], timings={"imagine": 1.5}, settings={"a": [1]})
        s.put(row)
        s.put(row)  # same key: replaced, not duplicated
        assert s.count() == 1
        back = s.rows()[0]
        assert back.success is True and back.goal_position == [1.0, 2.0, 3.0] and back.settings == {"a": [1]}
        s.put(RunRow("t", "d2r", "oracle-labels", "relations", 1, 1, "shopping", status="error", message="boom"))
        assert s.done_keys() == {row.key}  # error rows are retried on resume


def test_resume_skips_completed_rows(tmp_path: Path) -> None:
    out = tmp_path / "bench"
    res = run_benchmark(_cfg(out))
    assert res["runs"] == 8 and res["skipped"] == 0
    assert len(_calls(out)) == 4  # 2 scenes x 2 repeats, one group each
    res2 = run_benchmark(_cfg(out))
    assert res2["runs"] == 0 and res2["skipped"] == 8
    assert len(_calls(out)) == 4  # nothing ran again
    # a bigger grid only runs the new rows
    res3 = run_benchmark(_cfg(out, seed=0).__class__(**{**_cfg(out).__dict__, "repeats": 3}))
    assert res3["runs"] == 4 and res3["skipped"] == 8
    with ResultsStore(out / "results.sqlite") as s:
        assert s.count() == 12
    cfg = _cfg(out)
    with ResultsStore(out / "results.sqlite") as s:
        rows = s.rows(all_keys(cfg))
    md = markdown_report(rows, cfg.tasks)
    assert "Table I" in md and "50% (1/2)" in md


def test_interrupted_group_resumes(tmp_path: Path) -> None:
    out = tmp_path / "bench"
    out.mkdir()
    cfg = _cfg(out)
    # pretend an earlier invocation stored half of the runs before being stopped
    with ResultsStore(out / "results.sqlite") as s:
        for key in all_keys(cfg)[:3]:
            s.put(RunRow(*key[:4], key[4], key[5], "shopping", success=True))
    res = run_benchmark(cfg)
    assert res["skipped"] == 3 and res["runs"] == 5


def test_local_worker_processes(tmp_path: Path) -> None:
    out = tmp_path / "bench"
    res = run_benchmark(_cfg(out, workers=2))
    assert res["runs"] == 8
    pids = {line.split()[-1] for line in _calls(out)}
    assert len(pids) >= 1
    with ResultsStore(out / "results.sqlite") as s:
        assert s.count() == 8


def test_ray_backend(tmp_path: Path) -> None:
    optional_module("ray", "ray")
    out = tmp_path / "bench"
    res = run_benchmark(_cfg(out, workers=2, backend="ray"))
    assert res["runs"] == 8
    with ResultsStore(out / "results.sqlite") as s:
        assert s.count() == 8


def test_unknown_names_are_user_errors() -> None:
    with pytest.raises(UserError, match="unknown method 'd3r'"):
        make_variants(["d3r"], ["oracle-labels"], ["relations"])
    with pytest.raises(UserError, match="unknown perception"):
        make_variants(["d2r"], ["telepathy"], ["relations"])
    with pytest.raises(UserError, match="unknown scorer"):
        make_variants(["d2r"], ["oracle-labels"], ["vibes"])
    # Physics-Only ignores the scorer: one variant per perception
    assert len(make_variants(["physics-only"], ["oracle-labels"], ["relations", "clip"])) == 1


def test_dalle_bot_is_a_documented_plug_in_point() -> None:
    from dream2real.benchmark.methods import METHODS

    with pytest.raises(UserError, match="text-to-image"):
        METHODS.create("dalle-bot").predictor(None, None, None)


@pytest.mark.parametrize("argv, needle", [
    (["--tasks", "apple-on-moon"], "unknown task"),
    (["--methods", "d3r"], "unknown method"),
    (["--scorers", "vibes"], "unknown scorer"),
    (["--repeats", "0"], "--repeats"),
    (["--workers", "0"], "--workers"),
    (["--methods", "d2r,dalle-bot"], "needs a text-to-image back-end"),
])
def test_cli_bad_input(capsys, tmp_path: Path, argv: list[str], needle: str) -> None:
    code, _, err = run_cli(capsys, "bench", "--out", tmp_path / "b", *argv)
    assert_one_line_error(code, err, needle)
    assert not (tmp_path / "b").exists()


def test_cli_list(capsys) -> None:
    code, out, _ = run_cli(capsys, "bench", "--list")
    assert code == 0
    assert "apple-in-bowl" in out and "physics-only" in out and "dalle-bot" in out


def test_cli_report_only_without_store(capsys, tmp_path: Path) -> None:
    code, _, err = run_cli(capsys, "bench", "--out", tmp_path, "--report-only")
    assert_one_line_error(code, err, "no results store")


def test_report_tables_and_chart(tmp_path: Path) -> None:
    from dream2real.benchmark.report import bar_chart

    tasks = select_tasks(["apple-in-bowl", "shelf-row"])
    rows = [RunRow("apple-in-bowl", "d2r", "oracle-labels", "relations", r, r, "shopping", success=r < 6)
            for r in range(7)]
    rows += [RunRow("shelf-row", "d2r", "oracle-labels", "relations", r, r, "shelf", success=True) for r in range(9)]
    rows.append(RunRow("shelf-row", "d2r", "oracle-labels", "relations", 9, 9, "shelf", status="error",
                       message="imagination: boom"))
    rows += [RunRow("apple-in-bowl", "physics-only", "oracle-labels", "random", r, r, "shopping", success=False)
             for r in range(7)]
    md = markdown_report(rows, tasks, wall_s=90.0, command="dream2real bench")
    assert "86% (6/7)" in md and "90% (9/10)" in md and "Table II" in md
    assert "**87.9%**" in md  # mean of 6/7 and 9/10
    assert "1 x d2r: imagination: boom" in md
    png = bar_chart(rows, tasks, tmp_path / "c.png")
    if png is not None:
        assert png.stat().st_size > 1000


def test_execution_details_count_only_predicted_goals_and_flag_false_successes():
    from dream2real.benchmark.report import execution_details
    from dream2real.benchmark.store import RunRow

    def row(task, pred, ex, outcome, err, attempts=1, regrasp=False):
        return RunRow(task, "d2r", "oracle-labels", "relations", 0, 0, "s", success=pred, exec_success=ex,
                      detail={"execution": {"outcome": outcome, "position_error_m": err, "attempts": attempts,
                                            "regrasp": regrasp}},
                      timings={"execute": 4.0})

    rows = [row("a", True, True, "success", 0.004), row("a", True, False, "success", 0.012),
            row("a", True, True, "missed_goal", 0.03, attempts=2), row("a", False, False, "missed_goal", 0.2),
            row("b", True, False, "no_reachable_grasp", None, attempts=2, regrasp=True)]
    text = execution_details(rows, lambda r: r.task, ["a", "b", "c"])
    lines = text.splitlines()
    # columns: ... outcomes | second attempts | regrasps (their steps are no second attempt) | false successes
    assert lines[2].startswith("| a | 3 | 67% (2/3) | 1.2 | success 2, missed_goal 1 | 1 | 0 | 1 | 4.0 |"), lines[2]
    assert lines[3].startswith("| b | 1 | 0% (0/1) | – | no_reachable_grasp 1 | 0 | 1 | 0 |"), lines[3]
    assert "| c |" not in text and lines[-1].startswith("| **all** | 4 | **50%** (2/4)")


def test_bench_takes_execution_settings_per_run(capsys, tmp_path):
    """`--set execution.hand=parallel-jaw` reaches every run's config; keys of other sections are refused."""
    from dream2real.benchmark.methods import Variant, run_config
    from tests.helpers import assert_one_line_error, run_cli

    cfg = run_config(Variant("d2r", "oracle-labels", "relations"), "shopping", 0,
                     execution_overrides={"hand": "parallel-jaw", "max_goals": 10})
    assert cfg.execution.hand == "parallel-jaw" and cfg.execution.max_goals == 10
    code, _, err = run_cli(capsys, "bench", "--tasks", "apple-in-bowl", "--set", "language.parser=llm",
                           "--out", str(tmp_path / "b"))
    assert_one_line_error(code, err, "perception.*, imagination.* and execution.*")
