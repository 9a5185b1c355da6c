"""TaskSpec: what to move, what matters, and what the goal looks like in words.

The imagination stage reads ``movable``, ``relevant`` (everything else is a
distractor hidden from the VLM), the two captions for the VLM scorer, and the
structured ``relation`` for the offline geometric scorer.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from dream2real.errors import UserError

PLACE_TYPES = ("inside", "on", "beside", "near", "in_front_of", "behind", "left_of", "right_of",
               "under", "between", "centre_of", "away_from", "offset", "displaced", "on_support")
PATTERN_TYPES = ("row", "triangle", "x_shape", "pattern")  # the movable completes a pattern with its references
ORIENTATION_TYPES = ("upright", "upside_down", "on_side", "flat", "facing")  # how the object ends up turned
RELATION_TYPES = PLACE_TYPES + PATTERN_TYPES + ORIENTATION_TYPES
DIRECTION_WORDS = ("left", "right", "front", "behind", "up", "down")  # the robot's view (see docs/LANGUAGE.md)
TABLE = -1  # ``on_support``'s ``support`` parameter for the table (the scene model's support plane)


@dataclass
class Relation:
    """One constraint of a goal: a place, a pattern or an orientation.

    ``params`` carry what a type needs beyond its references: ``direction`` (a DIRECTION_WORDS word) and
    ``distance`` (metres) for ``offset`` / ``displaced``; ``support`` (an object id, or TABLE) and ``level``
    (an index from the bottom, negative from the top; None: any) for ``on_support``; ``part`` ("handle",
    "opening") and ``direction`` for ``facing``.
    """

    type: str  # one of RELATION_TYPES
    references: list[int]  # object ids the relation is measured against
    params: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.type not in RELATION_TYPES:
            raise UserError(f"unknown relation {self.type!r}; choose one of: {', '.join(RELATION_TYPES)}")
        d = self.params.get("direction")
        if d is not None and d not in DIRECTION_WORDS:
            raise UserError(f"relation {self.type!r}: unknown direction {d!r}; use one of {', '.join(DIRECTION_WORDS)}")

    @property
    def is_orientation(self) -> bool:
        return self.type in ORIENTATION_TYPES

    def to_dict(self, name: Any = str) -> dict[str, Any]:
        return {"type": self.type, "references": [name(i) for i in self.references],
                "reference_ids": list(self.references), **({"params": dict(self.params)} if self.params else {})}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Relation:
        return cls(str(data["type"]), [int(i) for i in data.get("reference_ids", [])], dict(data.get("params") or {}))


@dataclass
class TaskSpec:
    instruction: str
    movable: int  # object id
    relevant: list[int]  # ids shown to the VLM besides the movable (excludes it)
    distractors: list[int]  # ids hidden from the VLM
    goal_caption: str
    normalising_caption: str
    relation: Relation | None
    names: dict[int, str]  # id -> name, for every object in the scene
    parser: str
    confidence: float = 1.0  # 0..1; below ~0.8 some phrase matched only weakly
    warnings: list[str] = field(default_factory=list)
    upright: bool = False  # the instruction asks for the object to stand upright ("stand ...", "upright")
    # every constraint of the goal, the main ``relation`` first (places, a pattern, an orientation): all are scored
    constraints: list[Relation] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not self.constraints and self.relation is not None:
            self.constraints = [self.relation]

    @property
    def orientation(self) -> Relation | None:
        """The orientation the goal asks for, if any."""
        return next((c for c in self.constraints if c.is_orientation), None)

    def name(self, obj_id: int) -> str:
        return self.names.get(obj_id, str(obj_id))

    def to_dict(self) -> dict[str, Any]:
        rel = self.relation.to_dict(self.name) if self.relation is not None else None
        return {
            "instruction": self.instruction,
            "movable": self.name(self.movable),
            "movable_id": self.movable,
            "relevant": [self.name(i) for i in self.relevant],
            "relevant_ids": list(self.relevant),
            "distractors": [self.name(i) for i in self.distractors],
            "distractor_ids": list(self.distractors),
            "goal_caption": self.goal_caption,
            "normalising_caption": self.normalising_caption,
            "relation": rel,
            "parser": self.parser,
            "confidence": round(float(self.confidence), 4),
            "warnings": list(self.warnings),
            "upright": bool(self.upright),
            "constraints": [c.to_dict(self.name) for c in self.constraints],
            "names": {str(k): v for k, v in sorted(self.names.items())},
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TaskSpec:
        """Inverse of :meth:`to_dict` (ids are authoritative; names fill the id map)."""
        try:
            names = {int(k): str(v) for k, v in (data.get("names") or {}).items()}
            movable = int(data["movable_id"])
            relevant = [int(i) for i in data.get("relevant_ids", [])]
            names.setdefault(movable, str(data.get("movable", movable)))
            for i, n in zip(relevant, data.get("relevant", []), strict=False):
                names.setdefault(i, str(n))
            distractors = [int(i) for i in data.get("distractor_ids", [])]
            for i, n in zip(distractors, data.get("distractors", []), strict=False):
                names.setdefault(i, str(n))
            if not distractors and names:
                distractors = sorted(set(names) - {movable} - set(relevant))
            rel_data = data.get("relation")
            relation = Relation.from_dict(rel_data) if rel_data else None
            constraints = [Relation.from_dict(c) for c in data.get("constraints") or []]
            return cls(
                instruction=str(data.get("instruction", "")), movable=movable, relevant=relevant,
                distractors=distractors, goal_caption=str(data["goal_caption"]),
                normalising_caption=str(data["normalising_caption"]), relation=relation, names=names,
                parser=str(data.get("parser", "")), confidence=float(data.get("confidence", 1.0)),
                warnings=[str(w) for w in data.get("warnings", [])],
                upright=bool(data.get("upright", False)), constraints=constraints,
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise UserError(f"not a valid TaskSpec: missing or bad field {exc}") from None
