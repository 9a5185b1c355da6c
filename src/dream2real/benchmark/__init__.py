"""Benchmark: scenes x tasks x methods x repeats -> results store and success tables.

- :mod:`~dream2real.benchmark.tasks`: the paper's 10 tasks as data (``tasks/*.yaml``), user task files.
- :mod:`~dream2real.benchmark.success`: ground-truth success regions from the simulator's ``scene.json``.
- :mod:`~dream2real.benchmark.methods`: Dream2Real, its ablations and plug-ins, x perception x scorer.
- :mod:`~dream2real.benchmark.store`: the SQLite results store (one row per run; resumable).
- :mod:`~dream2real.benchmark.runner`: the grid, on K local worker processes or Ray.
- :mod:`~dream2real.benchmark.report`: Markdown tables (paper Tables I and II) and a bar chart.
"""

from __future__ import annotations

from dream2real.benchmark.methods import METHODS, PERCEPTIONS, SCORERS, MethodConfig, Variant, make_variants
from dream2real.benchmark.store import ResultsStore, RunRow
from dream2real.benchmark.success import REGIONS, Outcome, TaskError, evaluate, predicted_true_pose
from dream2real.benchmark.tasks import TaskDef, builtin_tasks, load_task_file, select_tasks

__all__ = [
    "METHODS", "PERCEPTIONS", "REGIONS", "SCORERS", "MethodConfig", "Outcome", "ResultsStore", "RunRow", "TaskDef",
    "TaskError", "Variant", "builtin_tasks", "evaluate", "load_task_file", "make_variants", "predicted_true_pose",
    "select_tasks",
]
