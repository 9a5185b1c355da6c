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

MARKER = ".dream2real-output"  # written into every output folder: --overwrite replaces only folders that have it
_INPUTS: list[Path] = []  # what the running command reads (see ``protect``): no output may touch them


@contextlib.contextmanager
def protect(*paths: Path | str | None) -> Iterator[None]:
    """While the block runs, outputs may not be, contain or lie inside any of ``paths`` (a command's inputs)."""
    added = [Path(p) for p in paths if p is not None and str(p) not in ("", "-") and Path(p).exists()]
    _INPUTS.extend(added)
    try:
        yield
    finally:
        for p in added:
            _INPUTS.remove(p)


def _clash(out: Path, inputs: list[Path]) -> str | None:
    """How ``out`` touches one of ``inputs`` ("is", "contains", "lies inside" it), or None."""
    o = Path(os.path.abspath(out)).resolve()
    for p in inputs:
        q = Path(os.path.abspath(p)).resolve()
        if o == q:
            return f"is the input {p}"
        if o in q.parents:
            return f"contains the input {p}"
        if q in o.parents and q.is_dir():
            return f"lies inside the input {p}"
    return None


def check_not_input(out: Path, what: str = "output") -> None:
    """Refuse an output path that is, contains or lies inside something the command reads (see ``protect``)."""
    clash = _clash(Path(out), _INPUTS)
    if clash:
        raise UserError(f"{what} {out} {clash}; a command never writes over or into what it reads: "
                        "choose another output path")


def check_output_dir(out: Path, overwrite: bool, owned: bool = False) -> None:
    """Fail early (before any work) if ``out`` cannot be written.

    ``owned``: the caller's own cache folder (a scan's scene model: inside the scan by design), replaced whether or
    not it carries the marker."""
    out = Path(out)
    if not owned:
        check_not_input(out, "output folder")
    if out.exists() and not out.is_dir():
        raise OutputExistsError(f"output path {out} exists and is a file; choose another --out")
    if out.is_dir() and any(out.iterdir()):
        if not overwrite:
            raise OutputExistsError(
                f"output folder {out} exists and is not empty; pass --overwrite or choose another --out"
            )
        if not owned and not (out / MARKER).is_file():
            raise OutputExistsError(
                f"output folder {out} was not written by dream2real (it has no {MARKER} file), so --overwrite "
                "will not replace it; choose another --out, or remove it yourself"
            )
    parent = out.resolve().parent
    if not parent.exists():
        raise UserError(f"parent folder {parent} of the output does not exist; create it first")
    if not os.access(parent, os.W_OK):
        raise UserError(f"cannot write in {parent}; choose a writable --out")


def check_output_file(path: Path, what: str = "--out") -> None:
    """Fail early if the file ``path`` cannot be written: a folder there, no parent folder, or an input."""
    path = Path(path)
    check_not_input(path, what)
    if path.is_dir():
        raise UserError(f"{what} {path} is a folder; give a file name")
    if not path.resolve().parent.is_dir():
        raise UserError(f"{what} {path}: folder {path.resolve().parent} does not exist; create it first")
    if not os.access(path.resolve().parent, os.W_OK):
        raise UserError(f"{what} {path}: cannot write in {path.resolve().parent}")


@contextlib.contextmanager
def atomic_output_dir(out: Path, overwrite: bool = False, owned: bool = False) -> Iterator[Path]:
    """Yield a temporary sibling folder that replaces ``out`` only on success.

    If the body raises, the temporary folder is removed and ``out`` is left as it
    was, so a failed or interrupted run never leaves a half-written result. The
    folder is marked (MARKER) as dream2real's, so a later --overwrite may replace it.
    """
    out = Path(out)
    check_output_dir(out, overwrite, owned=owned)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.resolve().parent))
    try:
        yield tmp
        (tmp / MARKER).write_text("written by dream2real; `--overwrite` may replace this folder\n")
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


def require_dir(path: Path, what: str, hint: str) -> None:
    """A one-line error unless ``path`` is a folder: a file there is named as a file, not as missing."""
    path = Path(path)
    if path.is_file():
        raise UserError(f"{path} is a file, not a {what}; {hint}")
    if not path.is_dir():
        raise UserError(f"{what} {path} does not exist; {hint}")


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
