"""TaskSpec: what to move, what matters, and what the goal looks like in words.

The imagination stage reads ``movable``, ``relevant`` (everything else is a
distractor hidden from the VLM), the two captions for the VLM scorer, and the
structured ``relation`` for the offline geometric scorer.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from dream2real.errors import UserError

RELATION_TYPES = ("inside", "on", "beside", "near", "in_front_of", "behind", "left_of", "right_of",
                  "under", "between", "row", "triangle", "x_shape")
PATTERN_TYPES = ("row", "triangle", "x_shape")  # the movable completes a pattern with its references


@dataclass
class Relation:
    type: str  # one of RELATION_TYPES
    references: list[int]  # object ids the relation is measured against

    def __post_init__(self) -> None:
        if self.type not in RELATION_TYPES:
            raise UserError(f"unknown relation {self.type!r}; choose one of: {', '.join(RELATION_TYPES)}")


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

    def name(self, obj_id: int) -> str:
        return self.names.get(obj_id, str(obj_id))

    def to_dict(self) -> dict[str, Any]:
        rel = None
        if self.relation is not None:
            rel = {"type": self.relation.type,
                   "references": [self.name(i) for i in self.relation.references],
                   "reference_ids": list(self.relation.references)}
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
            relation = None
            if rel_data:
                refs = [int(i) for i in rel_data.get("reference_ids", [])]
                relation = Relation(str(rel_data["type"]), refs)
            return cls(
                instruction=str(data.get("instruction", "")), movable=movable, relevant=relevant,
                distractors=distractors, goal_caption=str(data["goal_caption"]),
                normalising_caption=str(data["normalising_caption"]), relation=relation, names=names,
                parser=str(data.get("parser", "")), confidence=float(data.get("confidence", 1.0)),
                warnings=[str(w) for w in data.get("warnings", [])],
                upright=bool(data.get("upright", False)),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise UserError(f"not a valid TaskSpec: missing or bad field {exc}") from None
