"""Offline geometric scoring of a TaskSpec's spatial relation on imagined arrangements.

Every relation is a graded score in [0, 1] (smooth, so the search and the smoothing see a
landscape rather than a 0/1 plateau), computed from the moved object's bounding box at the
candidate pose and the references' centroids/boxes from the SceneModel. Directions follow the
first scan camera: *front* is toward it (smaller horizontal distance; for a near-overhead camera,
toward the bottom of its image, where the robot stands), *left/right* as seen in its image.

Each relation is one function in its own module, registered by name in :data:`RELATIONS`
(``@register_relation("name")``); :class:`RelationGeometry` looks the task's relation up there.
To add one, add a module to this package: every module in it is imported below, so its
``@register_relation`` runs.
"""

from __future__ import annotations

import importlib
import pkgutil

from dream2real.imagination.relations.base import (
    PATTERN_RELATIONS,
    RELATIONS,
    RelationContext,
    RelationFn,
    register_relation,
)
from dream2real.imagination.relations.geometry import RefBox, amodal_offset, upright_preference
from dream2real.imagination.relations.references import RelationGeometry

for _mod in sorted(m.name for m in pkgutil.iter_modules(__path__)):  # the relation modules register on import
    importlib.import_module(f"{__name__}.{_mod}")
del _mod

__all__ = [
    "PATTERN_RELATIONS",
    "RELATIONS",
    "RefBox",
    "RelationContext",
    "RelationFn",
    "RelationGeometry",
    "amodal_offset",
    "register_relation",
    "upright_preference",
]
