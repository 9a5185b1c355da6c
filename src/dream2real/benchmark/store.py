"""The results store: one SQLite row per run, keyed so an interrupted benchmark resumes.

The key is (task, method, perception, scorer, repeat, seed). A row with status
``ok`` is done and skipped by a rerun; ``error`` rows are retried. Every
setting, the timings, the goal pose and the success detail are stored as JSON
columns, so the database alone reproduces the tables.
"""

from __future__ import annotations

import json
import sqlite3
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dream2real.errors import UserError

SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    task TEXT NOT NULL,
    method TEXT NOT NULL,
    perception TEXT NOT NULL,
    scorer TEXT NOT NULL,
    repeat INTEGER NOT NULL,
    seed INTEGER NOT NULL,
    scene TEXT NOT NULL,
    status TEXT NOT NULL,          -- ok | error
    success INTEGER,               -- 1 / 0 (goal-pose prediction), NULL on error
    exec_success INTEGER,          -- 1 / 0 with --execute, else NULL
    goal_position TEXT,            -- JSON [x, y, z] of the predicted true pose
    goal_quaternion TEXT,          -- JSON [x, y, z, w]
    goal_motion TEXT,              -- JSON 4x4 world-frame motion predicted by the method
    detail TEXT,                   -- JSON: what the success region measured
    timings TEXT,                  -- JSON seconds per stage
    settings TEXT,                 -- JSON: task, method, perception and imagine configs, scan config
    message TEXT,                  -- error message, notes
    artefacts TEXT,                -- per-run folder, relative to the bench folder
    created REAL NOT NULL,
    PRIMARY KEY (task, method, perception, scorer, repeat, seed)
)
"""
KEY = ("task", "method", "perception", "scorer", "repeat", "seed")
JSON_COLS = ("goal_position", "goal_quaternion", "goal_motion", "detail", "timings", "settings")


@dataclass
class RunRow:
    task: str
    method: str
    perception: str
    scorer: str
    repeat: int
    seed: int
    scene: str
    status: str = "ok"
    success: bool | None = None
    exec_success: bool | None = None
    goal_position: list[float] | None = None
    goal_quaternion: list[float] | None = None
    goal_motion: list[list[float]] | None = None
    detail: dict[str, Any] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)
    settings: dict[str, Any] = field(default_factory=dict)
    message: str = ""
    artefacts: str = ""
    created: float = 0.0

    @property
    def key(self) -> tuple[Any, ...]:
        return tuple(getattr(self, k) for k in KEY)

    def to_record(self) -> dict[str, Any]:
        rec = {k: getattr(self, k) for k in self.__dataclass_fields__}
        for c in JSON_COLS:
            rec[c] = json.dumps(rec[c]) if rec[c] is not None else None
        for c in ("success", "exec_success"):
            rec[c] = None if rec[c] is None else int(bool(rec[c]))
        rec["created"] = rec["created"] or time.time()
        return rec

    @classmethod
    def from_record(cls, rec: dict[str, Any]) -> RunRow:
        rec = dict(rec)
        for c in JSON_COLS:
            rec[c] = json.loads(rec[c]) if rec[c] is not None else None
        rec["detail"] = rec["detail"] or {}
        rec["timings"] = rec["timings"] or {}
        rec["settings"] = rec["settings"] or {}
        for c in ("success", "exec_success"):
            rec[c] = None if rec[c] is None else bool(rec[c])
        return cls(**rec)


class ResultsStore:
    """SQLite results, safe for several local worker processes (WAL, busy timeout)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.parent.is_dir():
            raise UserError(f"folder {self.path.parent} of the results store does not exist")
        try:
            self._con = sqlite3.connect(str(self.path), timeout=60.0)
            self._con.row_factory = sqlite3.Row
            self._con.execute("PRAGMA journal_mode=WAL")
            self._con.execute(SCHEMA)
            self._con.commit()
        except sqlite3.DatabaseError as exc:
            raise UserError(f"{self.path} is not a usable results database ({exc}); choose another --out") from None

    def close(self) -> None:
        self._con.close()

    def __enter__(self) -> ResultsStore:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def put(self, row: RunRow) -> None:
        rec = row.to_record()
        cols = ", ".join(rec)
        marks = ", ".join(f":{c}" for c in rec)
        with self._con:
            self._con.execute(f"INSERT OR REPLACE INTO runs ({cols}) VALUES ({marks})", rec)

    def done_keys(self) -> set[tuple[Any, ...]]:
        cur = self._con.execute(f"SELECT {', '.join(KEY)} FROM runs WHERE status = 'ok'")
        return {tuple(r) for r in cur.fetchall()}

    def rows(self, keys: Iterable[tuple[Any, ...]] | None = None) -> list[RunRow]:
        cur = self._con.execute("SELECT * FROM runs ORDER BY scene, task, method, perception, scorer, repeat")
        rows = [RunRow.from_record(dict(r)) for r in cur.fetchall()]
        if keys is not None:
            wanted = set(keys)
            rows = [r for r in rows if r.key in wanted]
        return rows

    def count(self) -> int:
        return int(self._con.execute("SELECT COUNT(*) FROM runs").fetchone()[0])
