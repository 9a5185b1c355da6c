"""Typed config trees: nested dataclasses, their dotted paths, YAML round trips and command-line options.

A config is a dataclass whose fields are plain values or further config dataclasses
(nerfstudio composes its method configs the same way). A leaf field that users should
reach by a named command-line option declares it once, with :func:`opt`::

    batch_size: int = opt(32, "images per CLIP forward pass", flag="--batch-size")

and every command that shows that section of the tree gets the option, with the same
help, from :func:`add_options` (no flag is mapped by hand). Any other leaf is still
reachable with ``--set path.to.field=value``; ``--config FILE`` loads a whole tree.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import types
import typing
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any, TypeVar

import yaml

from dream2real.errors import UserError

C = TypeVar("C")
_MISSING = dataclasses.MISSING


def opt(default: Any = _MISSING, help: str = "", *, flag: str | None = None, factory: Any = None,
        choices: tuple[str, ...] | None = None, metavar: str | None = None, sets: bool | None = None) -> Any:
    """A dataclass field with its help text and, optionally, its named command-line option.

    A boolean flag stores ``sets``; by default False for a flag beginning ``--no-`` (an ablation switch), else True.
    """
    meta = {"help": help, "flag": flag, "choices": choices, "metavar": metavar, "sets": sets}
    if factory is not None:
        return dataclasses.field(default_factory=factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def sub(cls: type) -> Any:
    """A nested config section (a field holding another config dataclass, default-constructed)."""
    return dataclasses.field(default_factory=cls, metadata={"section": True})


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


@dataclasses.dataclass(frozen=True)
class Leaf:
    path: str  # dotted, e.g. "imagination.clip.batch_size"
    field: dataclasses.Field
    type: Any  # the resolved annotation

    @property
    def flag(self) -> str | None:
        return self.field.metadata.get("flag")

    @property
    def help(self) -> str:
        return self.field.metadata.get("help", "")


def is_config(obj: Any) -> bool:
    return dataclasses.is_dataclass(obj)


def leaves(cls: type, prefix: str = "") -> Iterator[Leaf]:
    """Every leaf field of config class ``cls``, depth first, with its dotted path."""
    hints = _hints(cls)
    for f in dataclasses.fields(cls):
        t = hints[f.name]
        path = f"{prefix}{f.name}"
        if isinstance(t, type) and dataclasses.is_dataclass(t):
            yield from leaves(t, path + ".")
        else:
            yield Leaf(path, f, t)


def to_dict(cfg: Any) -> dict[str, Any]:
    """The tree as plain JSON/YAML data (tuples become lists)."""

    def plain(v: Any) -> Any:
        if dataclasses.is_dataclass(v):
            return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, (tuple, list)):
            return [plain(x) for x in v]
        return v

    return plain(cfg)


def _origin(t: Any) -> tuple[Any, tuple[Any, ...]]:
    return typing.get_origin(t), typing.get_args(t)


def coerce(value: Any, t: Any, path: str) -> Any:
    """``value`` (from YAML or the command line) as the annotated type ``t``; a UserError when it cannot be."""
    origin, args = _origin(t)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return coerce(value, a, path)
            except UserError as exc:
                errors.append(str(exc))
        raise UserError(errors[0] if errors else f"{path}: cannot read {value!r}")
    if t is Any:
        return value
    if origin in (tuple, list):
        if isinstance(value, str):
            value = [v for v in value.replace(",", " ").split()]
        if not isinstance(value, (list, tuple)):
            raise UserError(f"{path} must be a list, got {value!r}")
        inner = args[0] if args else Any
        items = [coerce(v, inner, path) for v in value]
        return tuple(items) if origin is tuple else items
    if t is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "yes", "on", "1", "false", "no", "off", "0"):
            return value.lower() in ("true", "yes", "on", "1")
        raise UserError(f"{path} must be true or false, got {value!r}")
    if t in (int, float):
        if isinstance(value, bool):
            raise UserError(f"{path} must be a number, got {value!r}")
        try:
            num = t(value)
        except (TypeError, ValueError):
            raise UserError(f"{path} must be {'an integer' if t is int else 'a number'}, got {value!r}") from None
        if t is int and isinstance(value, float) and value != num:
            raise UserError(f"{path} must be an integer, got {value!r}")
        if t is float and num != num:
            raise UserError(f"{path} must be a number, got {value!r}")
        return num
    if t is str:
        if isinstance(value, (dict, list)):
            raise UserError(f"{path} must be text, got {value!r}")
        return str(value)
    return value


def from_dict(cls: type[C], data: dict[str, Any] | None, where: str = "config", prefix: str = "") -> C:
    """A config of class ``cls`` from plain data; missing keys keep their defaults, unknown keys are refused."""
    data = data or {}
    if not isinstance(data, dict):
        raise UserError(f"{where}: {prefix.rstrip('.') or 'the config'} must be a mapping, got {data!r}")
    hints = _hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    # keys a config class no longer has, with why (``RETIRED``): a run folder written before is still read
    retired: dict[str, str] = getattr(cls, "RETIRED", {})
    for key in sorted(set(data) & set(retired)):
        warnings.warn(f"{where}: {prefix}{key} is no longer used ({retired[key]}); ignored", stacklevel=2)
    data = {k: v for k, v in data.items() if k not in retired}
    unknown = sorted(set(data) - names)
    if unknown:
        raise UserError(f"{where}: unknown key {prefix}{unknown[0]}; known keys here: {', '.join(sorted(names))}")
    kw: dict[str, Any] = {}
    for name, value in data.items():
        t = hints[name]
        if isinstance(t, type) and dataclasses.is_dataclass(t):
            kw[name] = from_dict(t, value, where, f"{prefix}{name}.")
        else:
            kw[name] = coerce(value, t, f"{prefix}{name}")
    return cls(**kw)


def set_path(cfg: C, path: str, value: Any, _done: str = "") -> C:
    """A copy of ``cfg`` with the leaf at dotted ``path`` set (coerced to its type); re-validated."""
    head, _, rest = path.partition(".")
    full = _done + path
    names = {f.name: f for f in dataclasses.fields(cfg)}
    if head not in names:
        raise UserError(f"unknown config key {full!r}; known keys in {_done.rstrip('.') or 'the config'}: "
                        f"{', '.join(sorted(names))}")
    t = _hints(type(cfg))[head]
    if rest:
        child = getattr(cfg, head)
        if not dataclasses.is_dataclass(child):
            raise UserError(f"config key {_done + head!r} is a value, not a section (got {full!r})")
        return dataclasses.replace(cfg, **{head: set_path(child, rest, value, f"{_done}{head}.")})
    if dataclasses.is_dataclass(t):
        raise UserError(f"config key {full!r} is a section; set one of its keys, e.g. {full}.<key>=...")
    return dataclasses.replace(cfg, **{head: coerce(value, t, full)})


def apply(cfg: C, changes: dict[str, Any]) -> C:
    """Set several dotted paths at once."""
    for path, value in changes.items():
        cfg = set_path(cfg, path, value)
    return cfg


def get_path(cfg: Any, path: str) -> Any:
    for part in path.split("."):
        cfg = getattr(cfg, part)
    return cfg


def load_yaml(cls: type[C], path: Path) -> C:
    path = Path(path)
    if not path.is_file():
        raise UserError(f"config file {path} not found" + (" (it is a folder)" if path.is_dir() else ""))
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise UserError(f"config file {path} is not readable YAML ({str(exc).splitlines()[0]})") from None
    if isinstance(data, dict) and "config" in data and len(data) <= 2 and isinstance(data["config"], dict):
        data = data["config"]  # a run folder's record: {config: ..., inputs: ...}
    return from_dict(cls, data, str(path))


def dump_yaml(cfg: Any) -> str:
    return yaml.safe_dump(json.loads(json.dumps(to_dict(cfg))), sort_keys=False)


# ---------------------------------------------------------------------------- command-line options
def _dest(path: str) -> str:
    return "cfg:" + path


def add_options(parser: argparse.ArgumentParser, cls: type, sections: tuple[str, ...]) -> None:
    """Add ``--config``, ``--set`` and every flagged leaf under ``sections`` (dotted prefixes) of ``cls``."""
    parser.add_argument("--config", type=Path, default=None, metavar="FILE",
                        help="a config tree in YAML (e.g. a run folder's config.yaml) to start from")
    parser.add_argument("--set", dest="cfg_set", action="append", default=[], metavar="KEY=VALUE",
                        help="set any config key by its dotted path, e.g. imagination.clip.batch_size=16 "
                             "(repeatable; see docs/ARCHITECTURE.md for the tree)")
    groups: dict[str, argparse._ArgumentGroup] = {}
    for leaf in leaves(cls):
        if not leaf.flag or not any(leaf.path == s or leaf.path.startswith(s + ".") for s in sections):
            continue
        if leaf.flag in parser._option_string_actions:  # the command's own option of that name wins; --set remains
            continue
        section = leaf.path.split(".")[0]
        group = groups.setdefault(section, parser.add_argument_group(f"{section} options"))
        default = leaf.field.default if leaf.field.default is not _MISSING else None
        meta = leaf.field.metadata
        if leaf.type is bool:
            store = meta.get("sets")
            store = (not leaf.flag.startswith("--no-")) if store is None else store
            group.add_argument(leaf.flag, dest=_dest(leaf.path), action="store_const", const=store, default=None,
                               help=f"{leaf.help} (sets {leaf.path}={str(store).lower()})")
            continue
        shown = f"; default {default}" if default not in (None, "", ()) else ""
        group.add_argument(leaf.flag, dest=_dest(leaf.path), default=None, choices=meta.get("choices"),
                           metavar=meta.get("metavar") or leaf.path.rsplit(".", 1)[-1].upper(),
                           help=f"{leaf.help} ({leaf.path}{shown})")


def options_given(args: argparse.Namespace) -> dict[str, Any]:
    """The dotted paths the user set on the command line (flags and --set), in the order they apply."""
    given: dict[str, Any] = {}
    for item in getattr(args, "cfg_set", []) or []:
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise UserError(f"--set {item!r}: expected KEY=VALUE, e.g. imagination.clip.batch_size=16")
        given[key.strip()] = yaml.safe_load(value) if value.strip() else ""
    for name, value in vars(args).items():
        if name.startswith("cfg:") and value is not None:
            given[name[4:]] = value
    return given


def from_args(cls: type[C], args: argparse.Namespace, base: Path | None = None) -> tuple[C, set[str]]:
    """The config a command runs with (file, then --set, then flags) and the dotted paths the user chose.

    A ``--config`` file counts as choosing every key in it; ``base`` (a file read when no ``--config``
    is given, e.g. the run folder's own record) does not.
    """
    chosen: set[str] = set()
    cfg = cls()
    if getattr(args, "config", None) is None and base is not None and Path(base).is_file():
        cfg = load_yaml(cls, base)
    elif getattr(args, "config", None) is not None:
        cfg = load_yaml(cls, args.config)
        chosen |= {leaf.path for leaf in leaves(cls)}
    given = options_given(args)
    cfg = apply(cfg, given)
    chosen |= set(given)
    return cfg, chosen


def flatten(cfg: Any) -> dict[str, Any]:
    """``{dotted path: value}`` for every leaf of a config instance."""
    return {leaf.path: get_path(cfg, leaf.path) for leaf in leaves(type(cfg))}
