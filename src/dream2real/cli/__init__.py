"""The ``dream2real`` command line.

Each sub-command is a module in :mod:`dream2real.cli.commands` that defines
``NAME``, ``HELP``, ``ORDER``, ``add_arguments(parser)`` and ``run(args) -> int``, and
``INPUTS``: the names of its arguments that are paths it reads (outputs may not touch them).
Modules are discovered at start-up, so a stage adds its command without
editing this file. Heavy imports happen inside ``run`` to keep ``--help`` fast.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from types import ModuleType

from dream2real import __version__
from dream2real.errors import UserError


def _command_modules() -> list[ModuleType]:
    from dream2real.cli import commands

    mods = [
        importlib.import_module(f"{commands.__name__}.{info.name}")
        for info in pkgutil.iter_modules(commands.__path__)
        if not info.name.startswith("_")
    ]
    return sorted(mods, key=lambda m: (getattr(m, "ORDER", 100), m.NAME))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dream2real",
        description="Zero-shot language-conditioned object rearrangement: scan a scene, "
        "imagine rearrangements, score them with a vision-language model, pick and place.",
    )
    parser.add_argument("--version", action="version", version=f"dream2real {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for mod in _command_modules():
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=getattr(mod, "DESCRIPTION", mod.HELP))
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run, _inputs=tuple(getattr(mod, "INPUTS", ())))
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 1
    import warnings

    from dream2real.utils.io import protect

    # numerical libraries' own warnings (and their advice) are not the user's business: errors say what to do
    for lib in ("numpy", "scipy", "open3d", "trimesh"):
        warnings.filterwarnings("ignore", module=rf"{lib}(\.|$)")

    # the paths the command reads (its module's INPUTS: argument names): no output may be, hold or lie in them
    inputs = [getattr(args, name, None) for name in getattr(args, "_inputs", ())]
    try:
        with protect(*[p for v in inputs for p in (v if isinstance(v, list) else [v])]):
            return int(args._run(args) or 0)
    except UserError as exc:
        print(f"dream2real {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"dream2real {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
