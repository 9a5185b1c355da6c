"""``dream2real --help`` stays fast: building the parser (every command's options, from the config tree) imports
none of the numerical or simulation libraries. Checked by what is imported, not by timing (the machine is shared);
benchmarks/startup_bench.py times it."""

from __future__ import annotations

import subprocess
import sys

HEAVY = ("numpy", "scipy", "torch", "open3d", "pybullet", "trimesh", "PIL", "transformers")


def test_building_the_parser_imports_no_heavy_library() -> None:
    code = ("import sys\nfrom dream2real.cli import build_parser\nbuild_parser()\n"
            f"print(','.join(m for m in {HEAVY!r} if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "", f"building the CLI parser imported {out}"


def test_help_lists_every_command() -> None:
    from dream2real.cli import build_parser

    text = build_parser().format_help()
    for command in ("scan", "perceive", "name", "parse", "imagine", "execute", "demo", "bench", "models"):
        assert command in text
