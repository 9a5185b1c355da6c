"""RelationGeometry: one task's references and camera directions, scored through :data:`RELATIONS`."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

from dream2real.errors import UserError
from dream2real.imagination.relations.base import NO_REFERENCE, PATTERN_RELATIONS, RELATIONS, RelationContext
from dream2real.imagination.relations.geometry import RefBox, amodal_offset, footprint, pattern_members
from dream2real.imagination.relations.pattern import lattice_gaps
from dream2real.perception.model import SceneModel

V = TypeVar("V")


class RelationGeometry:
    """Precomputed references and camera directions for one task."""

    def __init__(self, model: SceneModel, relation_type: str, references: list[int],
                 params: dict[str, Any] | None = None, movable: Any = None) -> None:
        from dream2real.frame import ViewFrame

        self.type = relation_type
        self.params = dict(params or {})
        self.model = model
        self.movable = movable  # the moved ObjectModel (for goals relative to where it is: displaced)
        self.view = ViewFrame.from_poses(model.poses)
        try:
            objs = [model.object(i) for i in references]
        except KeyError as exc:
            raise UserError(f"the relation refers to object id {exc} which is not in the scene model") from None
        pattern = relation_type in PATTERN_RELATIONS
        if not objs and not pattern and relation_type not in NO_REFERENCE:
            raise UserError(f"relation {relation_type!r} needs a reference object")
        from dream2real.perception.supports import object_base

        self.refs = [RefBox(o.centroid.astype(np.float64), *(b.astype(np.float64) for b in o.bbox)) for o in objs]
        for r, o in zip(self.refs, objs, strict=True):  # rest on the solid's base, as the moved object's box does
            base = object_base(model, o)
            if base is not None and base < r.lo[2]:
                r.lo = r.lo.copy()
                r.lo[2] = base
        self.cameras = np.array([p[:3, 3] for p in model.poses], np.float64).reshape(-1, 3)
        if relation_type == "row":  # line up whole objects, not their seen sides
            for r, o in zip(self.refs, objs, strict=True):
                r.centroid = r.centroid + amodal_offset(o.points, self.cameras)
        self.all_refs = list(self.refs)
        self.hulls = [footprint(o.points) for o in objs[:1]] + [None] * max(0, len(objs) - 1)
        if pattern and len(self.refs) > 2:
            self.refs = pattern_members(self.refs)
        self.right = np.asarray(self.view.right)  # the robot's view: dream2real.frame, shared with the parser

    def references_stand(self) -> bool:
        """A row of references that are taller than wide (bottles standing): the movable should stand too."""
        if self.type != "row" or not self.refs:
            return False
        ext = np.mean([r.hi - r.lo for r in self.refs], axis=0)
        return bool(ext[2] > 1.2 * ext[:2].max())

    def direction(self, word: str, ref: RefBox | None = None) -> np.ndarray:
        """Unit x-y vector of left | right | front | behind (front of ``ref``: toward the camera)."""
        if word in ("front", "behind") and ref is not None:
            f = self.front_dir(ref)
            return f if word == "front" else -f
        return self.view.direction(word)

    def front_dir(self, ref: RefBox) -> np.ndarray:
        """Horizontal unit direction of *in front of* ``ref``: toward the first camera (for a near-overhead
        one, toward the bottom of its image, where the robot stands)."""
        return self.view.front_of(ref.centroid)

    def cached(self, key: Any, compute: Callable[[], V]) -> V:
        """``compute()`` once per task (the references do not change between score calls)."""
        cache = self.__dict__.setdefault("_cache", {})
        if key not in cache:
            cache[key] = compute()
        return cache[key]

    def score(self, c: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Scores of N candidates: moved centroid c (N, 3) and moved bbox lo/hi (N, 3).

        The relation is looked up by name in :data:`RELATIONS`; an unknown one is a ``UserError``
        listing the known ones.
        """
        fn = RELATIONS.get(self.type)
        return np.clip(np.asarray(fn(RelationContext(c, lo, hi, self)), np.float64), 0.0, 1.0)

    # kept for callers of the former single-module scorer
    _pattern_members = staticmethod(pattern_members)

    def _lattice_gaps(self, k: int) -> tuple[np.ndarray, float] | None:
        return lattice_gaps(self.refs, k)
