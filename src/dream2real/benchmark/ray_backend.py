"""Optional Ray back-end: the same (scene, repeat) groups as Ray tasks on a cluster.

Install Ray yourself (``pip install "ray>=2.9"``). With ``--ray-address auto``
(or an ``ray://`` address) the groups run on an existing cluster; without an
address a local Ray instance is started. Workers write scans and run artefacts
under the bench folder, so on a multi-machine cluster that folder must be on a
shared filesystem; results come back to the driver, which alone writes the
SQLite store.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from dream2real.errors import UserError


def _ray() -> Any:
    try:
        import ray
    except ImportError:
        raise UserError("--backend ray needs Ray: pip install 'ray>=2.9' (or use --backend local)") from None
    return ray


def run_groups_on_ray(job_path: str, groups: list[Any], address: str | None, workers: int) -> Iterator[list[Any]]:
    """Yield each group's rows as its Ray task finishes."""
    ray = _ray()
    started = False
    if not ray.is_initialized():
        kw: dict[str, Any] = {"address": address} if address else {"num_cpus": max(1, workers)}
        ray.init(include_dashboard=False, ignore_reinit_error=True, log_to_driver=False, **kw)
        started = True
    try:
        from dream2real.benchmark.runner import _run_job

        remote = ray.remote(num_cpus=1)(_run_job)
        pending = [remote.remote(job_path, g, None) for g in groups]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                yield ray.get(ref)
    finally:
        if started:
            ray.shutdown()
