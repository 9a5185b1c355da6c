"""Scene understanding: scan -> SceneModel (segmentation, association, labels, geometry, visual models).

Public API (cheap to import: names load on first use, heavy libraries inside the functions)::

    from dream2real.perception import PerceptionConfig, build_scene_model, load_or_build
    model = load_or_build(Path("SCAN"), PerceptionConfig(labels="oracle"))

Back-ends are chosen by name from :data:`SEGMENTERS` (geometric, sam, oracle) and
:data:`LABELERS` (clip, llm, oracle, basic). See docs/PERCEPTION.md.
"""

from __future__ import annotations

import importlib
from typing import Any

from dream2real.perception.config import PerceptionConfig, PerceptionWarning

# the modules behind the rest of the public names: importing them pulls scipy and the segmenters, which the
# config tree (and so ``dream2real --help``) must not pay for (PEP 562 lazy attributes)
_LAZY = {
    "LABELERS": "labels", "SEGMENTERS": "segment", "SUPPORT_ID": "model", "ObjectModel": "model",
    "SceneModel": "model", "VoxelField": "model", "CACHE_DIR": "pipeline", "build_scene_model": "pipeline",
    "load_or_build": "pipeline", "overview_image": "pipeline",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["PerceptionConfig", "PerceptionWarning", *_LAZY]
