"""Progress bars on a terminal only.

A bar redraws itself with carriage returns, which a log file keeps as one endless line, so without a
terminal on stderr (a pipe, a log, CI) there is no bar: each stage's one status line (the pipeline's
logger) is what a log shows. ``DREAM2REAL_QUIET=1`` switches bars off on a terminal too.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterable, Iterator
from typing import TypeVar

from tqdm.auto import tqdm

T = TypeVar("T")


def bars_enabled() -> bool:
    """True when progress may be drawn: stderr is a terminal and DREAM2REAL_QUIET is not set."""
    if os.environ.get("DREAM2REAL_QUIET", "") in ("1", "true"):
        return False
    isatty = getattr(sys.stderr, "isatty", None)
    return bool(isatty and isatty())


def progress(items: Iterable[T], desc: str, total: int | None = None, enabled: bool | None = None) -> Iterator[T]:
    """Wrap ``items`` in a tqdm bar on stderr when :func:`bars_enabled` (and ``enabled`` is not False)."""
    show = bars_enabled() and enabled is not False
    return iter(tqdm(items, desc=desc, total=total, disable=not show, file=sys.stderr, leave=False,
                     dynamic_ncols=True))


def counter(total: int, desc: str) -> tqdm:
    """A bar advanced by hand (``.update(n)``, ``.close()``), silent where :func:`bars_enabled` is False."""
    return tqdm(total=total, desc=desc, disable=not bars_enabled(), file=sys.stderr, leave=False,
                dynamic_ncols=True)
