"""A parse's relation and clauses -> the goal's constraints (TaskSpec relations with their parameters).

Supports are grounded here: "the top shelf" is a level of the furniture the phrase names (or, when it
names none, of the one object that has levels); "the table" is the scene's support plane.
"""

from __future__ import annotations

import re
from typing import Any

from dream2real.language.clauses import Clause, level_index
from dream2real.language.errors import GroundingError, InstructionError
from dream2real.language.grounding import Grounder
from dream2real.language.objects import ObjectInfo
from dream2real.language.taskspec import TABLE, Relation

DIRECTIONAL = {"left_of": "left", "right_of": "right", "in_front_of": "front", "behind": "behind"}
_OTHERS = ("other", "others", "rest", "remaining", "everything", "all")


def with_names(message: str, g: Grounder) -> str:
    """A message with resolved placeholders (``@3``) written as the objects' names."""
    return re.sub(r"@(\d+)", lambda m: g.by_id[int(m.group(1))].info.name if int(m.group(1)) in g.by_id
                  else m.group(0), message)


def on_table(o: ObjectInfo, floor: float) -> bool:
    return o.bottom is not None and o.bottom - floor < 0.012


def _furniture(o: ObjectInfo) -> bool:
    return any(covered for _, covered, _ in o.levels)


SHELF_GAP = 0.08  # metres between a piece of furniture's lowest and highest level, at least


def support(clause: Clause, g: Grounder, objects: list[ObjectInfo], movable: int) -> Relation:
    """The ``on_support`` constraint a support clause names."""
    if clause.level_noun is None:  # the table
        return Relation("on_support", [], {"support": TABLE})
    by_id = {o.id: o for o in objects}
    if clause.furniture:
        words = clause.furniture.split()
        owner = g.one(clause.furniture, words, exclude={movable}).ids[0]
    else:
        noun = clause.level_noun
        ranked = [m for m in g.rank([noun]) if m.id != movable and m.head >= 0.8 and by_id[m.id].levels]
        with_levels = [o.id for o in objects if o.id != movable and len(o.levels) >= 2]
        # furniture: levels one above another (shelves a hand apart), not a plate's rim and floor
        stacked = [i for i in with_levels if max(z for z, _, _ in by_id[i].levels)
                   - min(z for z, _, _ in by_id[i].levels) >= SHELF_GAP]
        if ranked:
            owner = ranked[0].id
        elif len(with_levels) == 1:
            owner = with_levels[0]
        elif len(stacked) == 1:
            owner = stacked[0]
        elif not with_levels:
            raise GroundingError(f'"{clause.text}": no furniture with levels (a shelf, a cabinet) was found in '
                                 f"the scene; {g.scene()}")
        else:
            names = ", ".join(by_id[i].name for i in with_levels)
            raise GroundingError(f'"{clause.text}": several objects have levels ({names}); say whose')
    o = by_id[owner]
    if clause.level_noun == "top" and len(o.levels) < 2:
        return Relation("on", [owner])  # "on the top of the box": on it
    # named as furniture, a piece of it stands for the whole unit (every level stacked over its footprint)
    unit = bool(o.furniture_levels)
    levels = [(z, c) for z, c, _ in (o.furniture_levels or o.levels)]
    if not levels:
        raise GroundingError(f'"{clause.text}": perception found no surface on the {o.name} to stand things on')
    params: dict[str, Any] = {"support": owner, "level": level_index(clause, levels, o.name)}
    if unit:
        params["unit"] = True
    return Relation("on_support", [owner], params)


def goal_constraints(parsed: Any, clauses: list[Clause], g: Grounder, objects: list[ObjectInfo]) -> list[Relation]:
    """Every constraint of the goal: the parsed relation first, then each clause's."""
    out: list[Relation] = []
    offset = next((c for c in clauses if c.type == "offset"), None)
    rel = parsed.relation
    by_id = {o.id: o for o in objects}
    if rel:
        refs = list(parsed.pattern_refs or parsed.references)
        if rel == "between" and len(refs) > 2:
            rel = "centre_of"
        if rel == "centre_of" and len(refs) < 2:
            raise InstructionError(f"the centre of what? name at least two objects, or say \"the other objects\"; "
                                   f"{g.scene()}")
        if offset is not None:
            if rel not in DIRECTIONAL:
                raise InstructionError(f'"{offset.text}": a distance needs a direction (to the left of, in front of, '
                                       f"...); {g.scene()}")
            out.append(Relation("offset", refs[:1], dict(offset.params)))
        else:
            out.append(Relation(rel, refs))
    for kind, ids in getattr(parsed, "more_places", []):
        out.append(Relation(kind, list(ids)))
    for c in clauses:
        if c.type == "offset":
            if not rel:
                raise InstructionError(f'"{c.text}": from what? name the object the distance is measured from')
            continue
        if c.type == "on_support":
            out.append(support(c, g, objects, parsed.movable))
        elif c.type == "centre_of":
            floor = min((o.bottom for o in objects if o.bottom is not None), default=0.0)
            refs = [o.id for o in objects if o.id != parsed.movable and on_table(o, floor) and not _furniture(o)]
            if len(refs) < 2:
                raise InstructionError("there are fewer than two other objects to put it in the middle of; "
                                       f"{g.scene()}")
            out.append(Relation("centre_of", refs))
        else:
            out.append(Relation(c.type, [], dict(c.params)))
    if not out:
        raise InstructionError(f"no goal: say where the {by_id[parsed.movable].name} should go or how it should "
                               f"be turned; {g.scene()}")
    check_consistent(out, by_id[parsed.movable].name, {o.id: o.name for o in objects})
    return out


# place relations that cannot hold together with the same references, and orientations that exclude each other
_OPPOSITE = {frozenset(p) for p in (("left_of", "right_of"), ("in_front_of", "behind"), ("on", "under"),
                                    ("inside", "away_from"), ("near", "away_from"), ("beside", "away_from"),
                                    ("inside", "under"))}
_TURNS = {"upright", "upside_down", "on_side", "flat"}


def check_consistent(constraints: list[Relation], movable: str, names: dict[int, str]) -> None:
    """Refuse a goal whose constraints cannot hold together ("inside the bowl and outside the bowl")."""
    def said(r: Relation) -> str:
        refs = " and ".join(f"the {names.get(i, i)}" for i in r.references)
        return f"{r.type.replace('_', ' ')} {refs}".strip()

    for i, a in enumerate(constraints):
        for b in constraints[i + 1:]:
            opposite = frozenset((a.type, b.type)) in _OPPOSITE and set(a.references) == set(b.references)
            turns = a.type in _TURNS and b.type in _TURNS and a.type != b.type
            same_dir = a.type == b.type == "facing" and a.params != b.params
            if opposite or turns or same_dir:
                raise InstructionError(f'the goal cannot hold: the {movable} cannot be both "{said(a)}" and '
                                       f'"{said(b)}"; say one of them')
