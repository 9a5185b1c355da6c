"""A parse's relation and clauses -> the goal's constraints (TaskSpec relations with their parameters).

Supports are grounded here: "the top shelf" is a level of the furniture the phrase names (or, when it
names none, of the one object that has levels); "the table" is the scene's support plane.
"""

from __future__ import annotations

import re
from typing import Any

from dream2real.language.clauses import Clause, level_index
from dream2real.language.errors import AmbiguityError, GroundingError, InstructionError
from dream2real.language.grounding import Grounder
from dream2real.language.objects import ObjectInfo
from dream2real.language.taskspec import TABLE, Relation
from dream2real.language.text import FURNITURE_NOUNS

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


def _same_level(a: tuple[float, bool, tuple[float, ...]], b: tuple[float, bool, tuple[float, ...]]) -> bool:
    """One surface: the same height (within 12 mm) and x-y boxes overlapping by half the smaller one."""
    (za, _, ba), (zb, _, bb) = a, b
    w = max(0.0, min(ba[2], bb[2]) - max(ba[0], bb[0]))
    h = max(0.0, min(ba[3], bb[3]) - max(ba[1], bb[1]))
    small = min((ba[2] - ba[0]) * (ba[3] - ba[1]), (bb[2] - bb[0]) * (bb[3] - bb[1]))
    return abs(za - zb) < 0.012 and w * h >= 0.5 * max(small, 1e-12)


def _standing_on_floor(ids: list[int], by_id: dict[int, ObjectInfo]) -> list[int]:
    """Those of ``ids`` that stand where the furniture stands (the table or floor), when some do: furniture is
    not held up by a board, the things standing on its boards are (a box on the third shelf has the boards
    under it, and its own top, as levels)."""
    floor = min((o.bottom for o in by_id.values() if o.bottom is not None), default=0.0)
    return [i for i in ids if on_table(by_id[i], floor)] or ids


def _one_unit(ids: list[int], by_id: dict[int, ObjectInfo]) -> int | None:
    """The first of ``ids`` when every one of them has the same levels (its unit's, or its own): pieces of one
    piece of furniture that perception kept as objects, each seeing the boards under it, so whichever
    stands for the unit, a level named by its place ("the bottom shelf") is the same surface. None otherwise."""
    sets = [by_id[i].furniture_levels or by_id[i].levels for i in ids]
    if not ids or any(len(s) != len(sets[0]) for s in sets):
        return None
    ok = all(_same_level(a, b) for s in sets[1:] for a, b in zip(sorted(sets[0]), sorted(s), strict=True))
    return ids[0] if ok else None


def _level_owner(clause: Clause, g: Grounder, objects: list[ObjectInfo], movable: int) -> int:
    """The object whose levels a support clause that names no furniture means ("on the bottom shelf")."""
    by_id = {o.id: o for o in objects}
    noun = clause.level_noun
    ranked = [m for m in g.rank([noun]) if m.id != movable and m.head >= 0.8 and by_id[m.id].levels]
    with_levels = [o.id for o in objects if o.id != movable and len(o.levels) >= 2]
    # furniture: levels one above another (shelves a hand apart), not a plate's rim and floor
    stacked = [i for i in with_levels if max(z for z, _, _ in by_id[i].levels)
               - min(z for z, _, _ in by_id[i].levels) >= SHELF_GAP]
    if ranked:
        return ranked[0].id
    if len(with_levels) == 1:
        return with_levels[0]
    if len(stacked) == 1:
        return stacked[0]
    if not with_levels:
        raise GroundingError(f'"{clause.text}": no furniture with levels (a shelf, a cabinet) was found in '
                             f"the scene; {g.scene()}")
    one = _one_unit(_standing_on_floor(stacked or with_levels, by_id), by_id)
    if one is not None:
        return one  # pieces of one piece of furniture, each with the boards over its footprint
    names = ", ".join(by_id[i].name for i in with_levels)
    raise GroundingError(f'"{clause.text}": several objects have levels ({names}); say whose')


def support(clause: Clause, g: Grounder, objects: list[ObjectInfo], movable: int) -> Relation:
    """The ``on_support`` constraint a support clause names."""
    if clause.level_noun is None:  # the table
        return Relation("on_support", [], {"support": TABLE})
    by_id = {o.id: o for o in objects}
    owner = None
    if clause.furniture:
        words = clause.furniture.split()
        try:
            owner = g.one(clause.furniture, words, exclude={movable}).ids[0]
        except AmbiguityError:
            raise
        except GroundingError:
            # perception names objects only by their looks ("a large brown object"): a piece of furniture
            # named by its noun ("the cabinet") is then the furniture the scene's levels show, if there is one
            if not (set(words) & FURNITURE_NOUNS) or not any(o.described for o in objects):
                raise
    if owner is None:
        owner = _level_owner(clause, g, objects, movable)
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
