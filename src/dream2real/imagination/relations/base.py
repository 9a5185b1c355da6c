"""The relation function contract: a typed context in, a graded score per candidate out.

A relation is one function ``fn(ctx: RelationContext) -> (N,) array`` registered under the name a
TaskSpec's ``Relation.type`` carries (see :data:`RELATIONS`); :meth:`RelationGeometry.score` looks it
up and clips its result to [0, 1].
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from dream2real.registry import Registry

if TYPE_CHECKING:
    from dream2real.imagination.relations.geometry import RefBox
    from dream2real.imagination.relations.references import RelationGeometry


@dataclass(frozen=True)
class RelationContext:
    """N candidate poses of the moved object, and the task's reference geometry."""

    c: np.ndarray  # (N, 3) moved object's centroid (for a row: its amodal centre)
    lo: np.ndarray  # (N, 3) moved object's bounding box, lower corner
    hi: np.ndarray  # (N, 3) upper corner
    geometry: RelationGeometry  # references (boxes, footprints), camera directions, per-task cache

    @property
    def refs(self) -> list[RefBox]:
        """The reference boxes (for a pattern: its members, strays left out)."""
        return self.geometry.refs

    @property
    def ref(self) -> RefBox:
        """The first reference, the one a binary relation is measured against."""
        return self.geometry.refs[0]


class RelationFn(Protocol):
    """Scores of the candidates in ``ctx`` for one relation: (N,) floats, clipped to [0, 1] by the caller."""

    def __call__(self, ctx: RelationContext, /) -> np.ndarray: ...


RELATIONS: Registry[np.ndarray] = Registry("relation")
"""Relation name (a TaskSpec ``Relation.type``) -> :class:`RelationFn`."""

NO_REFERENCE: set[str] = {"displaced", "stay", "on_support"}
"""Relations measured against a place or the object's own start rather than a reference object."""

PATTERN_RELATIONS: set[str] = set()
"""Relations the moved object completes with its references (no single reference object needed;
with more than two references only the largest group at the typical spacing counts)."""


def register_relation(name: str, *, pattern: bool = False) -> Callable[[RelationFn], RelationFn]:
    """Decorator: register ``fn`` in :data:`RELATIONS` as ``name`` (``pattern=True`` for a pattern)."""

    def deco(fn: RelationFn) -> RelationFn:
        RELATIONS.register(name)(fn)
        if pattern:
            PATTERN_RELATIONS.add(name)
        return fn

    return deco
