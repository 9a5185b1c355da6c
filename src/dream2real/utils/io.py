"""Output folders that are either written completely or not at all."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from dream2real.errors import OutputExistsError, UserError


def check_output_dir(out: Path, overwrite: bool) -> None:
    """Fail early (before any work) if ``out`` cannot be written."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputExistsError(f"output path {out} exists and is a file; choose another --out")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise OutputExistsError(
            f"output folder {out} exists and is not empty; pass --overwrite or choose another --out"
        )
    parent = out.resolve().parent
    if not parent.exists():
        raise UserError(f"parent folder {parent} of the output does not exist; create it first")
    if not os.access(parent, os.W_OK):
        raise UserError(f"cannot write in {parent}; choose a writable --out")


@contextlib.contextmanager
def atomic_output_dir(out: Path, overwrite: bool = False) -> Iterator[Path]:
    """Yield a temporary sibling folder that replaces ``out`` only on success.

    If the body raises, the temporary folder is removed and ``out`` is left as it
    was, so a failed or interrupted run never leaves a half-written result.
    """
    out = Path(out)
    check_output_dir(out, overwrite)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.resolve().parent))
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    trash = None
    if out.exists():
        trash = out.with_name(f".{out.name}.old-{os.getpid()}")
        out.rename(trash)
    tmp.rename(out)
    if trash is not None:
        shutil.rmtree(trash, ignore_errors=True)


def write_json(path: Path, data: Any) -> None:
    Path(path).write_text(json.dumps(data, indent=2) + "\n")


def read_json(path: Path, what: str, error: type[UserError] = UserError) -> Any:
    """Read JSON, turning a missing or corrupt file into a one-line ``error``."""
    path = Path(path)
    if not path.is_file():
        raise error(f"{what} not found: {path}")
    try:
        return json.loads(path.read_text())
    except UnicodeDecodeError:
        raise error(f"{what} {path} is not valid JSON (not UTF-8 text)") from None
    except json.JSONDecodeError as exc:
        raise error(f"{what} {path} is not valid JSON ({exc.msg} at line {exc.lineno})") from None


def replace_file(path: Path, data: bytes) -> None:
    """Write a file atomically (temp file + rename), so a failure never leaves half of it."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; outputs are ordinary files like the rest of the run
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
