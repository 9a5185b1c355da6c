"""Progress bars that stay quiet when not wanted (tests, piped output)."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterable, Iterator
from typing import TypeVar

from tqdm.auto import tqdm

T = TypeVar("T")


def progress(items: Iterable[T], desc: str, total: int | None = None, enabled: bool | None = None) -> Iterator[T]:
    """Wrap ``items`` in a tqdm bar on stderr. ``DREAM2REAL_QUIET=1`` disables it."""
    if enabled is None:
        enabled = os.environ.get("DREAM2REAL_QUIET", "") not in ("1", "true")
    return iter(tqdm(items, desc=desc, total=total, disable=not enabled, file=sys.stderr, leave=False,
                     dynamic_ncols=True))
