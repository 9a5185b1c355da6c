"""Grounding noun phrases ("the blue and white bowl") to scene objects.

Each object is reduced to the content words of its name and description. A
phrase's score for an object combines

- *head*: does some phrase word name what the object is (its name's last noun,
  or its description's head noun, slightly less)?
- *coverage*: how many phrase words the object explains (exact, synonym,
  small spelling slip, or, with a sentence-embedding model, close in meaning);
- penalties for contradictions: a different colour, a different number
  ("bottle 2" vs "bottle 3"), "standing" for a knocked-over object.

Scores are in [0, 1]. The parser treats two objects within
``ambiguity_margin`` of each other as a tie and never picks one silently.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from functools import lru_cache

from dream2real.language.errors import AmbiguityError, GroundingError, scene_list
from dream2real.language.lexicon import fit, lexicon_words, lookup
from dream2real.language.objects import ObjectInfo
from dream2real.language.text import (
    COLOURS,
    DISPLACED_WORDS,
    GROUP_MARKERS,
    LYING_WORDS,
    NUMBER_WORDS,
    RELATION_WORDS,
    STOPWORDS,
    SYNONYMS,
    UPRIGHT_WORDS,
    canon_colour,
    content_words,
    edit_distance,
    is_stop,
    singular,
    tokenize,
    typo_budget,
)

# A colour said of an object named by its looks that was measured with other colours besides: part of it is
# that colour, so an object measured in the said colour alone fits the phrase better, by this much of its score
# (a little more than the ambiguity margin: the one all in the colour is chosen, the other named as a rival).
PART_COLOUR = 0.05
# Neutral colours a measurement confuses with their neighbour in brightness: a white object in shadow reads
# grey, a grey one in bright light white, a dark grey black. A colour said whose neighbour was measured is a
# half match for an object named by its looks (its measured colours), never for a named one.
NEAR_NEUTRALS: dict[str, frozenset[str]] = {"white": frozenset({"grey", "silver"}),
                                            "grey": frozenset({"white", "black", "silver"}),
                                            "silver": frozenset({"grey", "white"}), "black": frozenset({"grey"})}
# Dark colours read black where the light is dim (a navy mug, a dark green bottle, a maroon cup: colour words
# name a pixel black below a brightness, whatever its hue): said of an object measured black, a half match too.
# Light colours (yellow, orange, pink) have no dark form that reads black.
NEAR_NEUTRALS.update({c: frozenset({"black"}) for c in ("blue", "green", "teal", "red", "purple", "brown")})
PLACEHOLDER = re.compile(r"^@(\d+)$")  # a referring expression resolved to one object (language.referring)

# Words never used to tell objects apart. Relation words go too ("the bowl on the
# left"), except those that also describe objects ("lying on its side").
GROUND_STOP = frozenset(
    STOPWORDS | (RELATION_WORDS - {"side", "top", "front", "back", "rear", "middle", "gap", "space"})
    | GROUP_MARKERS | set(NUMBER_WORDS)
)
# Words after which a description stops naming the object ("a box OF cookies",
# "a bottle LYING on its side"), used to find a description's head noun.
_POST_MODIFIERS = {"of", "with", "that", "which", "on", "in", "inside", "from", "containing", "full",
                   "filled", "holding", "made", "near", "next", "beside", "by", "for", "under", ","}
_POST_MODIFIERS |= DISPLACED_WORDS | UPRIGHT_WORDS | {"sitting", "resting", "leaning", "placed", "shown"}


def _clip(text: str, n: int = 60) -> str:
    return text if len(text) <= n else text[: n - 3].rstrip() + "..."


@dataclass(frozen=True)
class ObjectWords:
    """An object's words in canonical (singular, lower-case) form."""

    info: ObjectInfo
    name_words: tuple[str, ...]
    desc_words: tuple[str, ...]
    name_head: str | None
    desc_head: str | None
    colours: frozenset[str]
    digits: frozenset[str]
    displaced: bool  # the description says it is knocked over / out of place

    @property
    def head(self) -> str | None:
        return self.name_head or self.desc_head

    @property
    def words(self) -> tuple[str, ...]:
        return self.name_words + self.desc_words


def description_head(tokens: list[str]) -> str | None:
    """The head noun of a description: the last content word before a post-modifier."""
    head = None
    for i, t in enumerate(tokens):
        if t in _POST_MODIFIERS and head is not None and i > 0:
            break
        if is_stop(tokens, i, GROUND_STOP) or t.isdigit() or t in COLOURS:
            continue
        head = singular(t)
    return head


def look_tokens(obj: ObjectInfo) -> list[str]:
    """The description's tokens; for an object described by its looks, only the look ("a small red round object"):
    its place ("on the table", "in the bowl") is geometry the referring resolver reads, and its words ("table",
    "shelf") must not make every object a match for the table or a shelf."""
    tokens = tokenize(obj.description)
    if obj.described:
        cut = next((i for i, t in enumerate(tokens) if i > 0 and t in ("on", "in", "lying")), len(tokens))
        return tokens[:cut] + (["lying"] if "lying" in tokens[cut:] else [])
    return tokens


def object_words(obj: ObjectInfo) -> ObjectWords:
    name_tokens = tokenize(obj.name)
    desc_tokens = look_tokens(obj)
    name_words = tuple(content_words(name_tokens, GROUND_STOP))
    desc_words = tuple(content_words(desc_tokens, GROUND_STOP))
    alpha_name = [w for w in name_words if not w.isdigit()]
    name_head = alpha_name[-1] if alpha_name else None
    if obj.described:  # "teal cup with a handle 2": the shape's noun, before its post-modifiers
        name_head = description_head(name_tokens) or name_head
    all_words = set(name_words) | set(desc_words)
    return ObjectWords(
        info=obj, name_words=name_words, desc_words=desc_words, name_head=name_head,
        desc_head=description_head(desc_tokens),
        colours=frozenset(canon_colour(w) for w in all_words if w in COLOURS),
        digits=frozenset(w for w in name_words if w.isdigit()),
        # a description of how it looks says "flat object"; only its pose ("lying on its side") is a state
        displaced=("lying" in desc_tokens) if obj.described else bool((all_words | set(desc_tokens)) & DISPLACED_WORDS),
    )


@lru_cache(maxsize=65536)
def word_similarity(p: str, t: str) -> tuple[float, str]:
    """(score, how) for one phrase word against one object word."""
    if p == t:
        return 1.0, "exact"
    if p in COLOURS and t in COLOURS:
        return (1.0, "exact") if canon_colour(p) == canon_colour(t) else (0.0, "")
    syn = SYNONYMS.get(p, {}).get(t)
    if syn:
        return syn, "synonym"
    if p.isdigit() or t.isdigit():
        return 0.0, ""
    if len(p) == 3 and len(t) == 4 and p.isalpha() and edit_distance(p, t) == 1 and p[0] == t[0]:
        return 0.8, "spelling"  # "bwl" for "bowl": a dropped letter in a short word
    # "cokies" singularises to "coky", not "cokie": try the -ie reading too
    for q in (p, p[:-1] + "ie") if p.endswith("y") and t.endswith("ie") else (p,):
        budget = min(typo_budget(q), typo_budget(t))
        if budget and abs(len(q) - len(t)) <= budget:
            d = edit_distance(q, t)
            if d <= budget:
                return 0.95 - 0.1 * d, "spelling"
    # "shelf" names a bookshelf (a compound ending in the word said), but "pineapple" is no apple: a word
    # said that merely contains the object's word names something else
    if len(p) >= 4 and len(p) < len(t) and t.endswith(p):
        return 0.75, "compound"
    return 0.0, ""


@dataclass
class Match:
    obj: ObjectWords
    score: float
    head: float
    coverage: float
    notes: list[str] = field(default_factory=list)  # how words matched, for warnings

    @property
    def id(self) -> int:
        return self.obj.info.id

    @property
    def name(self) -> str:
        return self.obj.info.name


@dataclass
class Grounded:
    """The outcome of grounding one phrase to one object (or a set, for plurals)."""

    ids: list[int]
    score: float  # 0..1
    phrase: str
    warnings: list[str] = field(default_factory=list)


class Grounder:
    """Scores phrases against one scene's objects."""

    def __init__(self, objects: list[ObjectInfo], *, embedder=None, min_score: float = 0.5,
                 weak_score: float = 0.8, ambiguity_margin: float = 0.04, close_margin: float = 0.12) -> None:
        self.objects = [object_words(o) for o in objects]
        self.by_id = {o.info.id: o for o in self.objects}
        self.embedder = embedder
        self.min_score = min_score
        self.weak_score = weak_score
        self.ambiguity_margin = ambiguity_margin
        self.close_margin = close_margin
        self.vocabulary = {w for o in self.objects for w in o.words}
        self.vocabulary |= {t for o in self.objects for t in tokenize(o.info.name) + look_tokens(o.info)}
        if any(o.info.described for o in self.objects):  # objects named by looks: everyday nouns name them too
            self.vocabulary |= lexicon_words()
        self.heads = {h for o in self.objects for h in (o.name_head, o.desc_head) if h}
        self.embed_floor = self.embedder.baseline([w for o in self.objects for w in o.words if not w.isdigit()]) \
            if self.embedder is not None else None

    # --- scoring -------------------------------------------------------------

    def names(self) -> list[str]:
        return [self.label(o) for o in self.objects]

    @staticmethod
    def label(o: ObjectWords) -> str:
        """An object as a message shows it: its name, and what perception measured when the name is only that."""
        i = o.info
        return f"{i.name} ({_clip(i.description, 80)})" if i.described and i.description != i.name else i.name

    def scene(self) -> str:
        return scene_list(self.names())

    def _sim(self, p: str, t: str) -> tuple[float, str]:
        s, how = word_similarity(p, t)
        if s < 0.8 and self.embedder is not None and not p.isdigit() and not t.isdigit():
            e = self.embedder.word_similarity(p, t, self.embed_floor)
            if e > s:
                return e, "meaning"
        return s, how

    def _word_match(self, p: str, obj: ObjectWords) -> tuple[float, str, str]:
        best, how, via = 0.0, "", ""
        if p.isdigit():
            return (1.0, "exact", p) if p in obj.digits else (0.0, "", "")
        for t in obj.words:
            s, h = self._sim(p, t)
            if s > best:
                best, how, via = s, h, t
        if p in DISPLACED_WORDS and obj.displaced and best < 0.9:
            best, how, via = 0.9, "state", "out of place"
        if p in UPRIGHT_WORDS and not obj.displaced and best < 0.8:
            best, how, via = 0.8, "state", "upright"
        return best, how, via

    def _head_match(self, words: list[str], obj: ObjectWords) -> float:
        best = 0.0
        for p in words:
            if obj.name_head:
                best = max(best, self._sim(p, obj.name_head)[0])
            if obj.desc_head:
                best = max(best, 0.9 * self._sim(p, obj.desc_head)[0])
        return best

    def rank(self, words: list[str]) -> list[Match]:
        """Every object's match to ``words`` (content words), best first."""
        if not words:
            return []
        resolved = {int(m.group(1)) for w in words if (m := PLACEHOLDER.match(w))}
        if resolved:  # a referring expression already resolved to one object (see language.referring)
            out = [Match(o, 1.0 if o.info.id in resolved else 0.0, 1.0, 1.0) for o in self.objects]
            return sorted(out, key=lambda m: -m.score)
        lex = lookup(words)  # an everyday noun said ("apple"), for objects named only by how they look
        fits = [fit(lex[0], o.info.shape, o.info.colours, o.info.dims or o.info.extent or 0.0)
                if lex is not None and o.info.described else 0.0 for o in self.objects]
        # for an object named by its looks, a lexicon noun said decides what it is: "the metal box" is not the red
        # box because both are measured as boxes
        heads = [f if lex is not None and o.info.described else self._head_match(words, o)
                 for o, f in zip(self.objects, fits, strict=True)]
        # A phrase naming no kind of object ("the red one") is judged on its modifiers alone.
        headless = max(heads, default=0.0) < 0.5
        said_colours = {canon_colour(w) for w in words if w in COLOURS}
        # the measured colours a phrase's colours account for: those said, and a said neutral's neighbours
        accounted = said_colours.union(*(NEAR_NEUTRALS.get(c, set()) for c in said_colours))
        out = []
        for obj, head, lex_fit in zip(self.objects, heads, fits, strict=True):
            notes, total, penalty = [], 0.0, 0.0
            met_colour = False  # a colour said that the object's measured colours meet (or nearly)
            for p in words:
                s, how, via = self._word_match(p, obj)
                if lex is not None and p in lex[1] and obj.info.described:
                    s, how, via = lex_fit, "lexicon", obj.info.description
                colour_off = p in COLOURS and bool(obj.colours) and canon_colour(p) not in obj.colours and s < 0.8
                near = colour_off and obj.info.described and bool(NEAR_NEUTRALS.get(canon_colour(p), set())
                                                                   & obj.colours)
                if near:
                    s = max(s, 0.5)  # "the white box" measured grey: half the colour, and half the penalty
                total += s
                if how == "lexicon" and p == lex[1][-1]:
                    notes.append(f'read "{lex[0]}" as {obj.info.name} ({via}: its shape, colour and size)')
                elif how in ("spelling", "meaning", "compound", "synonym") and s > 0:
                    notes.append(f'read "{p}" as "{via}"' if how == "spelling"
                                 else f'matched "{p}" to "{via}" ({how})')
                elif near:
                    notes.append(f'read "{p}" as the {"/".join(sorted(obj.colours))} measured on {obj.info.name}')
                if colour_off:
                    penalty += 0.075 if near else 0.15  # "the red ball" is not the black ball
                if p in COLOURS and (near or not colour_off):
                    met_colour = True
                if p.isdigit() and obj.digits and p not in obj.digits:
                    penalty += 0.3
                if p in UPRIGHT_WORDS and obj.displaced:
                    penalty += 0.2
                if p in LYING_WORDS and not obj.displaced:
                    penalty += 0.2  # "the lying bottle" is not a standing one
            if met_colour and obj.info.described and set(obj.info.colours) - accounted:
                penalty += PART_COLOUR  # "the brown bottle": rather the one all brown than a brown and green one
            coverage = total / len(words)
            score = coverage if headless else 0.5 * head + 0.5 * coverage
            out.append(Match(obj, max(0.0, min(1.0, score - penalty)), head, coverage, notes))
        out.sort(key=lambda m: -m.score)
        return out

    # --- decisions -----------------------------------------------------------

    def ties(self, matches: list[Match]) -> list[Match]:
        if not matches:
            return []
        best = matches[0].score
        return [m for m in matches if best - m.score < self.ambiguity_margin]

    def not_found(self, phrase: str, matches: list[Match]) -> GroundingError:
        hint = ""
        if matches and matches[0].score >= 0.3:
            hint = f" (closest: {matches[0].name})"
        return GroundingError(f'no object in the scene matches "{_clip(phrase)}"{hint}; {self.scene()}')

    def ambiguous(self, phrase: str, ties: list[Match], matches: list[Match] = ()) -> AmbiguityError:
        """The error for a phrase that fits several objects equally; ``matches``: every match, so that those
        nearly as good are listed too (an object measured from one side can fit its noun a little less)."""
        names = ", ".join(self.label(m.obj) for m in ties)
        near = [m for m in matches if m not in ties and m.score >= self.min_score
                and ties[0].score - m.score < self.close_margin]
        also = f" (and {', '.join(self.label(m.obj) for m in near)} nearly as well)" if near else ""
        hint = " (or name the objects: dream2real name SCAN ID=NAME)" if any(m.obj.info.described for m in ties) else ""
        return AmbiguityError(f'"{_clip(phrase)}" is ambiguous: it fits {names} equally well{also}; '
                              f"say which one{hint}; {self.scene()}")

    def describe(self, phrase: str, match: Match, matches: list[Match]) -> list[str]:
        """Warnings for a chosen match: weak, spelling/meaning readings, close alternatives."""
        warnings = list(dict.fromkeys(match.notes))
        if match.score < self.weak_score:
            warnings.append(f'weak match: "{phrase}" -> {match.name} (score {match.score:.2f})')
        rivals = [m for m in matches if m is not match and match.score - m.score < self.close_margin
                  and m.score >= self.min_score]
        if rivals:
            warnings.append(f'"{phrase}" -> {match.name}, but {rivals[0].name} also fits '
                            f"({rivals[0].score:.2f} vs {match.score:.2f})")
        return warnings

    def one(self, phrase: str, words: list[str], prefer_displaced: bool = False,
            exclude: set[int] | frozenset[int] = frozenset(), restore: bool = False) -> Grounded:
        """Ground a singular phrase to exactly one object (never one in ``exclude``), or raise.

        ``restore``: the goal stands the object up, so the phrase means one that is not standing: the one lying
        object that fits it at all (a standing one needs no standing up, however well it fits) is chosen over
        standing ones, saying so."""
        matches = [m for m in self.rank(words) if m.id not in exclude]
        if not matches or matches[0].score < self.min_score:
            raise self.not_found(phrase, matches)
        if restore and not matches[0].obj.displaced:
            lying = [m for m in matches if m.obj.displaced and m.score >= self.min_score]
            if len(lying) == 1:
                standing = ", ".join(m.name for m in self.ties(matches))
                return Grounded([lying[0].id], lying[0].score * 0.95, phrase, [
                    f'"{phrase}" fits {standing} best, but the goal stands it up: chose {lying[0].name}, '
                    "whose description says it is lying"] + lying[0].notes)
        ties = self.ties(matches)
        warnings: list[str] = []
        score = matches[0].score
        if len(ties) > 1:
            # "the red ball" names the red ball, not the red striped ball: when exactly one tied
            # object has every word of its name said, it is the one meant (the rival is reported)
            named = [m for m in ties if self._name_said(words, m.obj)]
            if len(named) == 1:
                ties = named
        if len(ties) > 1:
            displaced = [m for m in ties if m.obj.displaced]
            if not (prefer_displaced and len(displaced) == 1):
                raise self.ambiguous(phrase, ties, matches)
            choice = displaced[0]
            warnings.append(f'"{phrase}" fits {", ".join(m.name for m in ties)}; chose {choice.name} '
                            "because its description says it is out of place")
            score *= 0.9
            rest = [m for m in matches if m not in ties]
            warnings += self.describe(phrase, choice, rest)
            return Grounded([choice.id], score, phrase, warnings)
        warnings += self.describe(phrase, ties[0], matches)
        if any(w.startswith(f'"{phrase}" ->') for w in warnings):
            score *= 0.95
        return Grounded([ties[0].id], score, phrase, warnings)

    def _name_said(self, words: list[str], obj: ObjectWords) -> bool:
        name = [w for w in obj.name_words if not w.isdigit()]
        return bool(name) and all(any(self._sim(p, w)[0] >= 0.8 for p in words) for w in name)

    def group(self, phrase: str, words: list[str], exclude: set[int] = frozenset(), wide: bool = True) -> Grounded:
        """Ground a plural phrase ("the bottles", "the red balls") to every object that fits it; ``wide=False``:
        only those that fit it equally (the check whether a plural said for the object to move names several:
        "the cookies" is one packet, though a second object fits "cookie" a little less)."""
        words = [w for w in words if not w.isdigit()]  # "the 11 balls": a count, not an id
        matches = [m for m in self.rank(words) if m.id not in exclude]
        if not matches or matches[0].score < self.min_score:
            raise self.not_found(phrase, matches)
        if wide and matches[0].obj.info.described and lookup(words) is not None:
            # "the lemons" through the lexicon: every object that is one, though each is measured a little
            # differently (one lemon rounder than the next), not only those that fit exactly as well as the best
            members = [m for m in matches if matches[0].score - m.score < self.close_margin
                       and m.score >= self.min_score]
        else:
            members = [m for m in self.ties(matches) if m.score >= self.min_score]
        warnings = []
        if members[0].score < self.weak_score:
            warnings.append(f'weak match: "{phrase}" -> {", ".join(m.name for m in members)} '
                            f"(score {members[0].score:.2f})")
        for m in members:
            warnings += [n for n in m.notes if n not in warnings]
        return Grounded(sorted(m.id for m in members), members[0].score, phrase, warnings)

    def like(self, obj_id: int) -> list[int]:
        """Objects of the same kind as ``obj_id`` (same head noun), for patterns."""
        head = self.by_id[obj_id].head
        if head is None:
            return []
        return sorted(o.info.id for o in self.objects
                      if o.info.id != obj_id and head in (o.name_head, o.desc_head))
