"""Progress: a bar only on a terminal; without one, one status line per stage; nothing when quiet."""

from __future__ import annotations

import io

from dream2real.utils import progress as prog


class _Stream(io.StringIO):
    def __init__(self, tty: bool) -> None:
        super().__init__()
        self.tty = tty

    def isatty(self) -> bool:
        return self.tty


def _run(monkeypatch, tty: bool, quiet: str) -> str:
    err = _Stream(tty)
    monkeypatch.setattr(prog.sys, "stderr", err)
    monkeypatch.setenv("DREAM2REAL_QUIET", quiet)
    assert list(prog.progress(range(50), desc="fusing objects", total=50)) == list(range(50))
    return err.getvalue()


def test_a_log_gets_one_line_per_stage_and_no_bar(monkeypatch):
    out = _run(monkeypatch, tty=False, quiet="")
    assert "\r" not in out and out.count("\n") == 1 and out.startswith("fusing objects: 50 in ")


def test_a_terminal_gets_a_bar(monkeypatch):
    assert "\r" in _run(monkeypatch, tty=True, quiet="")


def test_quiet_silences_both(monkeypatch):
    assert _run(monkeypatch, tty=True, quiet="1") == "" and _run(monkeypatch, tty=False, quiet="1") == ""


def test_a_bar_leaves_no_thread_behind(monkeypatch):
    """Stages fork helper processes only from a single-threaded process: a bar must not start tqdm's monitor."""
    import threading

    assert _run(monkeypatch, tty=True, quiet="0") != ""
    assert not any(t.name == "tqdm_monitor" for t in threading.enumerate())
