"""``dream2real scenes``: list the built-in scenes."""

from __future__ import annotations

import argparse

NAME = "scenes"
HELP = "list the built-in simulated scenes"
ORDER = 10


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--verbose", "-v", action="store_true", help="also list each scene's objects")


def run(args: argparse.Namespace) -> int:
    from dream2real.sim.scene import builtin_scenes, load_scene

    for name in builtin_scenes():
        scene = load_scene(name)
        print(f"{name:10s} {len(scene.objects):2d} objects  {scene.description}")
        if args.verbose:
            for o in scene.objects:
                print(f"    - {o.name}: {o.description}")
    print("A scene can also be given as a path to a .yaml or .json scene file (see docs/SCENES.md).")
    return 0
