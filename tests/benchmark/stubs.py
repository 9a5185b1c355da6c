"""A stand-in for the real per-group job, so store / resume / workers tests need no scanning."""

from __future__ import annotations

import os
from pathlib import Path

from dream2real.benchmark.runner import GroupJob
from dream2real.benchmark.store import ResultsStore, RunRow


def fake_group(job: GroupJob, store_path: str | None = None) -> list[RunRow]:
    """Every run succeeds on even repeats; records which process ran it; writes like the real job."""
    calls = Path(job.out) / "calls.txt"
    with calls.open("a") as f:
        f.write(f"{job.scene} {job.repeat} {len(job.runs)} {os.getpid()}\n")
    rows = []
    store = ResultsStore(store_path) if store_path else None
    for spec in job.runs:
        row = RunRow(*spec.key[:4], spec.repeat, spec.seed, job.scene, status="ok", success=spec.repeat % 2 == 0,
                     timings={"imagine": 0.01, "total": 0.02}, detail={"pid": os.getpid()})
        rows.append(row)
        if store is not None:
            store.put(row)
    if store is not None:
        store.close()
    return rows
