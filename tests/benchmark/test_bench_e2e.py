"""The bench CLI end to end on a tiny grid (real scan, perception, parser, imagination)."""

from __future__ import annotations

import importlib
import sqlite3
from pathlib import Path

import pytest

from tests.helpers import run_cli


def _stages_missing() -> str | None:
    for mod, attr in [("dream2real.perception", "load_or_build"), ("dream2real.language", "parse_instruction"),
                      ("dream2real.imagination", "imagine"), ("dream2real.imagination", "write_run")]:
        try:
            if not hasattr(importlib.import_module(mod), attr):
                return f"{mod}.{attr} is not available yet"
        except ImportError as exc:
            return f"{mod} is not importable ({exc})"
    return None


@pytest.mark.skipif(_stages_missing() is not None, reason=str(_stages_missing()))
def test_tiny_grid_end_to_end(capsys, tmp_path: Path) -> None:
    out = tmp_path / "bench"
    argv = ["bench", "--tasks", "apple-in-bowl", "--methods", "d2r,physics-only", "--repeats", "1",
            "--views", "12", "--width", "320", "--height", "240", "--grid", "30x30x3", "--out", out]
    code, stdout, err = run_cli(capsys, *argv)
    assert code == 0, err
    assert "Table I" in stdout and "apple-in-bowl" in stdout
    assert (out / "results.md").is_file() and (out / "results.csv").is_file()
    con = sqlite3.connect(out / "results.sqlite")
    rows = con.execute("SELECT method, status, message, goal_position FROM runs").fetchall()
    con.close()
    assert len(rows) == 2
    assert all(r[1] == "ok" for r in rows), rows
    assert all(r[3] for r in rows)
    assert list((out / "runs" / "apple-in-bowl").iterdir())
    # a second invocation resumes: nothing left to run
    code, _, err = run_cli(capsys, *argv)
    assert code == 0 and "0 runs done, 2 already in the store" in err
    # re-judging the stored goal poses gives the same verdicts
    con = sqlite3.connect(out / "results.sqlite")
    before = sorted(con.execute("SELECT method, success FROM runs").fetchall())
    con.close()
    code, _, err = run_cli(capsys, *argv, "--reevaluate")
    assert code == 0 and "re-judged 2 stored goal poses" in err
    con = sqlite3.connect(out / "results.sqlite")
    assert sorted(con.execute("SELECT method, success FROM runs").fetchall()) == before
    con.close()
