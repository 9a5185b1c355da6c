"""Render a preview PNG of every built-in scene into docs/images/ (run from the repo root).

Each preview is the scene's first scan view (the scoring camera) next to an oblique view.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from PIL import Image

from dream2real.scan.camera import Intrinsics
from dream2real.sim.scanner import hemisphere_trajectory
from dream2real.sim.scene import builtin_scenes, load_scene
from dream2real.sim.world import SimWorld


def main(out: Path = Path("docs/images")) -> None:
    out.mkdir(parents=True, exist_ok=True)
    intr = Intrinsics.from_fov(336, 336, 45.0)
    for name in builtin_scenes():
        scene = load_scene(name)
        with SimWorld(scene, with_robot=True) as world:
            poses = hemisphere_trajectory(scene.scan, 8, np.random.default_rng(0), 0.0)
            first = world.render(intr, poses[0])[0]
            oblique = world.render(intr, poses[len(poses) // 2])[0]
        img = np.concatenate([first, oblique], axis=1)
        Image.fromarray(img).save(out / f"scene_{name}.png", optimize=True)
        print(f"wrote {out / f'scene_{name}.png'}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("docs/images"))
