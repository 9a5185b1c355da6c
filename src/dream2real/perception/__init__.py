"""Scene understanding: scan -> SceneModel (segmentation, association, labels, geometry, visual models).

Public API (cheap to import; heavy libraries load inside the functions)::

    from dream2real.perception import PerceptionConfig, build_scene_model, load_or_build
    model = load_or_build(Path("SCAN"), PerceptionConfig(labels="oracle"))

Back-ends are chosen by name from :data:`SEGMENTERS` (geometric, sam, oracle) and
:data:`LABELERS` (clip, llm, oracle, basic). See docs/PERCEPTION.md.
"""

from __future__ import annotations

from dream2real.perception.config import PerceptionConfig, PerceptionWarning
from dream2real.perception.labels import LABELERS
from dream2real.perception.model import SUPPORT_ID, ObjectModel, SceneModel, VoxelField
from dream2real.perception.pipeline import CACHE_DIR, build_scene_model, load_or_build, overview_image
from dream2real.perception.segment import SEGMENTERS

__all__ = ["CACHE_DIR", "LABELERS", "SEGMENTERS", "SUPPORT_ID", "ObjectModel", "PerceptionConfig",
           "PerceptionWarning", "SceneModel", "VoxelField", "build_scene_model", "load_or_build", "overview_image"]
