"""Real benchmark episodes on a local Ray instance give the rows that local workers give."""

from __future__ import annotations

from pathlib import Path

from dream2real.benchmark.methods import make_variants
from dream2real.benchmark.runner import BenchConfig, run_benchmark
from dream2real.benchmark.tasks import select_tasks
from tests.helpers import optional_module

# the fields a run decides; timings, artefact folders and creation times differ by design
DECIDED = ("task", "method", "perception", "scorer", "repeat", "seed", "scene", "status", "success",
           "goal_position", "goal_quaternion", "message")


def _rows(out: Path, backend: str) -> list[tuple]:
    # two paper tasks of one scene: one group (one scan, one perception), two episodes
    cfg = BenchConfig(select_tasks(["apple-in-bowl", "orange-in-bowl"]),
                      make_variants(["d2r"], ["oracle-labels"], ["relations"]), out, repeats=1,
                      workers=1, backend=backend)
    res = run_benchmark(cfg)
    assert res["runs"] == 2
    rows = sorted(res["rows"], key=lambda r: r.task)
    return [tuple(getattr(r, k) for k in DECIDED) for r in rows]


def test_ray_runs_real_episodes_like_local_workers(tmp_path: Path) -> None:
    optional_module("ray", "ray")
    local = _rows(tmp_path / "local", "local")
    on_ray = _rows(tmp_path / "ray", "ray")
    assert all(r[DECIDED.index("status")] == "ok" for r in local), local
    assert on_ray == local
