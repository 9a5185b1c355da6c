"""Progress bars on a terminal only.

A bar redraws itself with carriage returns, which a log file keeps as one endless line, so without a
terminal on stderr (a pipe, a log, CI) there is no bar but one status line when the stage is done
("associating views: 15 in 4.2 s"). ``DREAM2REAL_QUIET=1`` silences both.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Iterable, Iterator
from typing import TypeVar

from tqdm.auto import tqdm

# no monitor thread (it only re-tunes how often a stalled bar redraws): it would outlive every bar, and stages
# that fork a helper process (scanning, the demo's figures) do so only from a single-threaded process
tqdm.monitor_interval = 0

T = TypeVar("T")


def quiet() -> bool:
    return os.environ.get("DREAM2REAL_QUIET", "") in ("1", "true")


def bars_enabled() -> bool:
    """True when progress may be drawn: stderr is a terminal and DREAM2REAL_QUIET is not set."""
    isatty = getattr(sys.stderr, "isatty", None)
    return not quiet() and bool(isatty and isatty())


def progress(items: Iterable[T], desc: str, total: int | None = None, enabled: bool | None = None) -> Iterator[T]:
    """Iterate ``items`` with a tqdm bar on a terminal, or one status line at the end without one
    (``enabled=False``: neither)."""
    if enabled is False or quiet():
        yield from items
        return
    if bars_enabled():
        yield from tqdm(items, desc=desc, total=total, file=sys.stderr, leave=False, dynamic_ncols=True)
        return
    t0, n = time.perf_counter(), 0
    for item in items:
        n += 1
        yield item
    print(f"{desc}: {n} in {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)


def counter(total: int, desc: str) -> tqdm:
    """A bar advanced by hand (``.update(n)``, ``.close()``), silent where :func:`bars_enabled` is False."""
    return tqdm(total=total, desc=desc, disable=not bars_enabled(), file=sys.stderr, leave=False,
                dynamic_ncols=True)
