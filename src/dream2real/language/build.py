"""Assembling a TaskSpec from a parse's ids: relevant objects, distractors, captions, upright cue."""

from __future__ import annotations

from dream2real.language.captions import goal_captions, relation_captions
from dream2real.language.cues import wants_upright
from dream2real.language.objects import ObjectInfo
from dream2real.language.taskspec import PATTERN_TYPES, Relation, TaskSpec


def build_taskspec(instruction: str, objects: list[ObjectInfo], movable: int, references: list[int],
                   relation: str | None, *, parser: str, confidence: float = 1.0,
                   warnings: list[str] | None = None, goal_caption: str | None = None,
                   normalising_caption: str | None = None,
                   relation_references: list[int] | None = None,
                   constraints: list[Relation] | None = None) -> TaskSpec:
    """Assemble a TaskSpec; captions are generated from the relation unless given.

    ``references`` become the relevant objects (shown to the VLM); the relation's
    own references default to the same list, but a pattern's may be the subset
    that actually forms it (see :func:`~dream2real.language.patterns.pattern_members`).
    """
    by_id = {o.id: o for o in objects}
    constraints = list(constraints or [])
    references = [*references, *(i for c in constraints for i in c.references)]
    relevant = [i for i in dict.fromkeys(references) if i != movable]
    rel_refs = [i for i in (relation_references or relevant) if i in relevant] or relevant
    if constraints and (goal_caption is None or normalising_caption is None):
        goal, norm = goal_captions(by_id[movable], constraints, by_id)
        goal_caption = goal_caption or goal
        normalising_caption = normalising_caption or norm
    if relation is not None and (goal_caption is None or normalising_caption is None):
        goal, norm = relation_captions(by_id[movable], relation, [by_id[i] for i in rel_refs])
        goal_caption = goal_caption or goal
        normalising_caption = normalising_caption or norm
    if relation in PATTERN_TYPES:
        relevant, rel_refs = sorted(relevant), sorted(rel_refs)
    main = Relation(relation, list(rel_refs)) if relation else None
    if constraints:
        main = constraints[0]
    return TaskSpec(
        instruction=instruction, movable=movable, relevant=relevant,
        distractors=[o.id for o in objects if o.id != movable and o.id not in relevant],
        goal_caption=goal_caption or "", normalising_caption=normalising_caption or "",
        relation=main, constraints=constraints or ([main] if main else []),
        names={o.id: o.name for o in objects}, parser=parser,
        confidence=max(0.0, min(1.0, confidence)), warnings=list(warnings or []),
        upright=wants_upright(instruction) or any(c.type == "upright" for c in constraints),
    )
