"""Helpers shared by tests (not fixtures)."""

from __future__ import annotations

import importlib
import os
from types import ModuleType

import pytest

from dream2real.cli import main


def optional_module(name: str, extra: str) -> ModuleType:
    """Import an optional extra's module, or skip; under CI (``DREAM2REAL_CI=1``, set by .ci/run, whose
    set-up installs the extras) a missing extra fails the test instead of skipping it unseen."""
    try:
        return importlib.import_module(name)
    except ImportError:
        if os.environ.get("DREAM2REAL_CI") == "1":
            pytest.fail(f"{name} is not installed, but CI installs the '{extra}' extra (scripts/setup.sh)")
        pytest.skip(f"{name} is not installed (pip install 'dream2real[{extra}]')")


def run_cli(capsys, *argv: str) -> tuple[int, str, str]:
    """Run the CLI in-process; return (exit code, stdout, stderr)."""
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def assert_one_line_error(code: int, err: str, *needles: str) -> None:
    assert code != 0
    lines = [ln for ln in err.strip().splitlines() if ln.strip() and "pybullet build time" not in ln]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for n in needles:
        assert n.lower() in lines[0].lower(), lines[0]
