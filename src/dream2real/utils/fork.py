"""When a stage may hand half its work to a forked child process (scanning's renders, the demo's figures)."""

from __future__ import annotations

import multiprocessing as mp
import os
import threading


def fork_helps() -> bool:
    """A second core, the fork start method, and a plain single-threaded process (forking one with other
    threads can deadlock the child)."""
    return (os.cpu_count() or 1) >= 2 and "fork" in mp.get_all_start_methods() and threading.active_count() == 1
