"""Goal clauses read out of an instruction before its relation: orientations, supports, metric offsets.

Each clause has a fixed shape whatever the nouns ("upside down", "on its side", "so that its handle
points left", "on the top shelf", "onto the table", "10 cm to the left"), so it is matched on the
words, removed, and kept as one constraint of the goal. What is left ("put the mug next to the box")
names the movable and at most one relation for the relation parser. Every clause found is kept and
scored; none is dropped.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

from dream2real.language.errors import InstructionError
from dream2real.language.text import NUMBER_WORDS

# facing: the part and where it points (the robot's view)
_PART = {"handle": "handle", "opening": "opening", "mouth": "opening", "open end": "opening",
         "open side": "opening", "open top": "opening", "rim": "opening"}
_FACE_DIR = {"left": "left", "right": "right", "front": "front", "forward": "front", "forwards": "front",
             "robot": "front", "camera": "front", "you": "front", "me": "front", "us": "front",
             "back": "behind", "backward": "behind", "backwards": "behind", "rear": "behind", "away": "behind",
             "up": "up", "upward": "up", "upwards": "up", "upwardly": "up", "ceiling": "up", "sky": "up",
             "down": "down", "downward": "down", "downwards": "down", "floor": "down", "table": "down"}
_FACE_VERB = r"(?:points?|pointing|pointed|faces?|facing|faced|turned|aimed|directed|oriented|looks?|looking|is)"
_FACING_RE = re.compile(
    r"(?:, )?(?:(?:so that|so|such that|with|and|making sure|until) )?(?:its |the |their |it s )?"
    r"(?P<part>" + "|".join(sorted(_PART, key=len, reverse=True)) + r")"
    r"(?: is| are)?(?: " + _FACE_VERB + r")+(?: (?:to|towards|toward|at|on|in))?(?: the)?"
    r"(?: (?:far|direction of|side of))?(?: the)? (?P<dir>" + "|".join(sorted(_FACE_DIR, key=len, reverse=True))
    + r")(?: side| direction| hand side)?\b")

# the states: regular phrases, longest first
_STATES: list[tuple[str, str]] = [
    ("upside_down", r"(?:turned |flipped )?upside down|bottom side up|bottom up|top side down|the wrong way up|"
                    r"(?:with )?(?:its|the) (?:opening|mouth|top) (?:facing |pointing )?down(?:wards)?"),
    ("on_side", r"(?:over )?(?:on|onto|on to) (?:its|their|the|one|his|her) side|sideways|on its flank|"
                r"horizontally"),
    ("flat", r"(?:down )?flat(?: down)?(?: on its back| on its face)?|on its (?:largest|broad|biggest|widest) "
             r"(?:side|face)"),
    ("upright", r"upright|the right way up|right way up|the right side up|right side up|"
                r"standing up|vertically|vertical|on its (?:base|bottom|end|feet|wheels)|"
                r"(?:with )?(?:its|the) (?:opening|mouth|top) (?:facing |pointing )?up(?:wards)?"),
]
_STATE_RES = [(kind, re.compile(r"(?:^| )(?P<m>(?:, )?(?:so that it (?:is|lies|stands) |so it (?:is|lies|stands) |"
                                r"so it s |and )?(?:" + pat + r"))(?= |$)")) for kind, pat in _STATES]
# words after which a state says which object ("the bottle lying on its side"), not how it should end up
_DESCRIBING = {"the", "a", "an", "lying", "laying", "standing", "sitting", "resting", "is", "currently", "now",
               "already", "that", "which", "fallen", "still"}
# verbs that carry the state themselves ("stand the bottle on the table", "flip the cup")
_STATE_VERBS = {"stand": "upright", "flip": "upside_down", "invert": "upside_down"}
_TIP_VERBS = {"tip", "knock", "tilt", "topple", "push", "roll", "turn", "lay", "put", "set"}

# supports: level words and the nouns that name a level
LEVEL_WORDS = {"top": -1, "upper": -1, "uppermost": -1, "topmost": -1, "highest": -1, "high": -1,
               "bottom": 0, "lower": 0, "lowest": 0, "bottommost": 0, "low": 0, "ground": 0,
               "middle": "middle", "centre": "middle", "center": "middle", "central": "middle",
               "first": 0, "second": 1, "third": 2, "fourth": 3, "1st": 0, "2nd": 1, "3rd": 2, "4th": 3}
LEVEL_NOUNS = {"shelf": "shelf", "shelves": "shelf", "shelve": "shelf", "level": "level", "tier": "level",
               "layer": "level", "deck": "level", "board": "shelf", "storey": "level", "story": "level",
               "compartment": "shelf"}
TABLE_WORDS = {"table", "tabletop", "table top", "worktop", "counter", "desk", "surface", "workspace",
               "work surface"}
_SUPPORT_RE = re.compile(
    r"(?:^| )(?P<m>(?:(?:down|back|over) )?(?:on|onto|on to|upon|to|at) (?:the |a )?"
    r"(?:(?P<lv>" + "|".join(sorted(LEVEL_WORDS, key=len, reverse=True)) + r")(?: ?most)? )?"
    r"(?P<noun>" + "|".join(sorted(set(LEVEL_NOUNS) | {"top"}, key=len, reverse=True)) + r")"
    r"(?: (?P<from>from the (?:top|bottom)))?"
    r"(?: (?:of|in|on) (?:the |this |that )?(?P<furn>[a-z0-9 ]+?))?)(?= ,| next| to| in| near| left| right| behind|"
    r" between| beside| by| so| with| and| far| away| close| upside| on| lying| standing| upright| flat|$)")
_TABLE_RE = re.compile(r"(?:^| )(?P<m>(?:(?:down|back|over) )?(?:on|onto|on to|upon|to|at) (?:the )?(?P<w>"
                       + "|".join(sorted(TABLE_WORDS, key=len, reverse=True)) + r"))(?= |$)")

# metric offsets: a number, a unit, a direction
_UNITS = {"cm": 0.01, "centimetre": 0.01, "centimetres": 0.01, "centimeter": 0.01, "centimeters": 0.01,
          "mm": 0.001, "millimetre": 0.001, "millimetres": 0.001, "millimeter": 0.001, "millimeters": 0.001,
          "m": 1.0, "metre": 1.0, "metres": 1.0, "meter": 1.0, "meters": 1.0, "inch": 0.0254, "inches": 0.0254,
          "in": 0.0254, "ft": 0.3048, "foot": 0.3048, "feet": 0.3048}
UNIT_WORDS = frozenset(_UNITS)  # "the bear 8 cm to the right": the 8 is a distance, not part of a name
_OFFSET_DIR = {"to the left": "left", "to the right": "right", "left": "left", "right": "right",
               "leftward": "left", "leftwards": "left", "rightward": "right", "rightwards": "right",
               "in front": "front", "to the front": "front", "towards the front": "front",
               "toward the front": "front", "forward": "front", "forwards": "front", "closer to me": "front",
               "towards me": "front", "towards you": "front", "toward you": "front", "towards the robot": "front",
               "behind": "behind", "back": "behind", "backward": "behind", "backwards": "behind",
               "to the back": "behind", "towards the back": "behind", "toward the back": "behind",
               "further back": "behind", "farther back": "behind", "away": "behind"}
_REL_OF = {"left": "to the left of", "right": "to the right of", "front": "in front of", "behind": "behind"}
_NUM = r"(?P<num>\d+(?:\.\d+)?|" + "|".join(sorted(NUMBER_WORDS, key=len, reverse=True)) + r")"
_METRIC_RE = re.compile(
    r"(?:^| )(?P<m>(?:by |about |roughly |around |exactly |some |another |a further )?" + _NUM
    + r" ?(?P<unit>" + "|".join(sorted(_UNITS, key=len, reverse=True)) + r")(?: further| farther| more| away)?"
    r"(?: (?:over |off )?(?P<dir>" + "|".join(sorted(_OFFSET_DIR, key=len, reverse=True)) + r"))"
    r"(?P<of> of| from)?)(?= |$)")
_CENTRE_RE = re.compile(r"(?:^| )(?P<m>(?:in|at|to|into|towards) the (?:very )?(?:middle|centre|center) of (?:all )?"
                        r"(?:the )?(?:other |remaining )?(?:objects|things|items|others|rest|everything else)"
                        r"(?: on the table)?)(?= |$)")
_NUM_UNIT_RE = re.compile(r"\b(\d+(?:\.\d+)?)(cm|mm|m|in|inch|inches)\b")


@dataclass
class Clause:
    """One constraint read from the words: ``type`` is a TaskSpec relation type (or ``offset_of``, a metric
    offset from an object that the relation parser's reference completes)."""

    type: str
    text: str  # the words it was read from, for messages
    params: dict[str, Any] = field(default_factory=dict)
    furniture: str | None = None  # on_support: the phrase naming the furniture ("the cabinet"), if said
    level_word: str | None = None  # on_support: "top", "second", ...
    level_noun: str | None = None  # on_support: "shelf" | "level" | "top" | None for the table


@dataclass
class Read:
    text: str  # the instruction with the clauses taken out
    clauses: list[Clause]


def _number(word: str) -> float:
    return float(word) if re.fullmatch(r"\d+(?:\.\d+)?", word) else float(NUMBER_WORDS[word])


def _cut(text: str, start: int, end: int, insert: str = " ") -> str:
    return re.sub(r"\s+", " ", text[:start] + insert + text[end:]).strip()


def read_clauses(tokens: list[str], object_words: set[str]) -> Read:
    """Take the orientation, support and metric clauses out of the (lower-case) tokens.

    ``object_words`` are the scene's own words: a phrase that names an object ("the table" when a table
    is one of the objects) is left to the relation parser.
    """
    text = " ".join(tokens)
    text = _NUM_UNIT_RE.sub(lambda m: f"{m.group(1)} {m.group(2)}", text)
    clauses: list[Clause] = []

    m = _FACING_RE.search(text)
    if m:
        clauses.append(Clause("facing", m.group(0).strip(" ,"), {"part": _PART[m.group("part")],
                                                                "direction": _FACE_DIR[m.group("dir")]}))
        text = _cut(text, m.start(), m.end())

    for kind, rx in _STATE_RES:  # every state said is kept: two that exclude each other are refused later
        m = rx.search(text)
        if m:
            before = text[:m.start("m")].split()
            said = m.group("m").startswith(("so ", ", so "))
            if before and before[-1] in _DESCRIBING and not said:
                continue  # "the upright bottle", "the bottle lying on its side": which one, not the goal
            clauses.append(Clause(kind, m.group("m").strip(" ,")))
            text = _cut(text, m.start("m"), m.end("m"))
    words = text.split()
    if words and words[0] in _STATE_VERBS and not any(c.type in ("upright", "upside_down", "on_side", "flat")
                                                     for c in clauses):
        kind = _STATE_VERBS[words[0]]
        clauses.append(Clause(kind, words[0]))
        words[0] = "put"
        if kind == "upright" and "up" in words[1:]:
            words.pop(words.index("up", 1))
        text = " ".join(words)
    if any(c.type in ("on_side", "upside_down", "flat") for c in clauses) and words and words[0] in _TIP_VERBS:
        # "tip the mug over", "lay the book down": the particle belongs to the state, not to a place
        text = re.sub(r" (?:over|down)(?= ,|$| on| in| next| to| near| by| beside| behind| left| right)", "", text)

    m = _METRIC_RE.search(text)
    if m:
        dist = _number(m.group("num")) * _UNITS[m.group("unit")]
        if not 0 < dist <= 3.0:
            raise InstructionError(f'"{m.group("m")}" is not a distance the robot can move an object '
                                   "(give one between 1 mm and 3 m)")
        d = _OFFSET_DIR[m.group("dir")]
        rest = text[m.end("m"):].split()
        names_ref = bool(m.group("of")) or (d in ("front", "behind") and rest[:1] in (["the"], ["of"]))
        if names_ref:  # "10 cm to the left of the bowl": the relation parser grounds the bowl
            clauses.append(Clause("offset", m.group("m"), {"direction": d, "distance": round(dist, 4)}))
            text = _cut(text, m.start("m"), m.end("m"), f" {_REL_OF[d]} ")
        else:  # "move the mug 10 cm to the left": from where it is
            clauses.append(Clause("displaced", m.group("m"), {"direction": d, "distance": round(dist, 4)}))
            text = _cut(text, m.start("m"), m.end("m"))

    m = _CENTRE_RE.search(text)
    if m:
        clauses.append(Clause("centre_of", m.group("m")))
        text = _cut(text, m.start("m"), m.end("m"))

    m = _SUPPORT_RE.search(text)
    if m and (m.group("lv") or m.group("furn") or m.group("noun") in LEVEL_NOUNS) \
            and not (m.group("noun") == "top" and not m.group("furn")):
        furn = (m.group("furn") or "").strip() or None
        if m.group("noun") in object_words and not m.group("lv") and not furn:
            pass  # "on the shelf" where a shelf is an object: left to the relation parser
        else:
            clauses.append(Clause("on_support", m.group("m"), {}, furn, m.group("lv"),
                                  "top" if m.group("noun") == "top" else LEVEL_NOUNS[m.group("noun")]))
            if m.group("from"):
                clauses[-1].params["from"] = m.group("from").split()[-1]
            text = _cut(text, m.start("m"), m.end("m"))
    else:
        m = _TABLE_RE.search(text)
        if m and m.group("w").split()[-1] not in object_words:
            clauses.append(Clause("on_support", m.group("m"), {}, None, None, None))
            text = _cut(text, m.start("m"), m.end("m"))
    return Read(text, clauses)


def level_index(clause: Clause, levels: list[tuple[float, bool]], owner: str) -> int:
    """The index (from the bottom, into ``levels``) of the level a support clause names, or raise."""
    noun = clause.level_noun
    pool = list(range(len(levels)))
    if noun == "shelf":  # shelves are the boards with another above; the top of the unit is "its top"
        covered = [i for i in pool if levels[i][1]]
        pool = covered or pool
    if not pool:
        raise InstructionError(f'"{clause.text}": the {owner} has no level to stand things on that perception '
                               "could find")
    word = clause.level_word
    if noun == "top" and word is None:
        return len(levels) - 1
    if word is None:
        if len(pool) == 1:
            return pool[0]
        raise InstructionError(f'"{clause.text}": the {owner} has {len(pool)} levels; say which (top, middle, '
                               "bottom, second from the top, ...)")
    pos = LEVEL_WORDS[word]
    if pos == "middle":
        if len(pool) % 2 == 0:
            raise InstructionError(f'"{clause.text}": the {owner} has {len(pool)} levels, so none is in the middle; '
                                   "say top, bottom, or second from the top / bottom")
        return pool[len(pool) // 2]
    assert isinstance(pos, int)
    if clause.params.get("from") == "top" and pos >= 0:
        pos = -1 - pos
    if not -len(pool) <= pos < len(pool):
        raise InstructionError(f'"{clause.text}": the {owner} has only {len(pool)} levels')
    return pool[pos]
