"""The rule-based instruction parser: no weights, no network.

Two sentence shapes cover what rearrangement users type:

- *relation*: "put X inside Y", "X between Y and Z", in any order of clauses
  ("into the bowl, put the apple"), with politeness, fillers and small typos.
  Every spatial phrase in the sentence is tried as the split point and the
  split whose two sides ground best wins, so "the bottle lying on its side
  next to the plant" splits at "next to", not at "on".
- *pattern*: "make the bottles into a row", "complete the triangle with the
  black ball", "put the black ball so the balls form an X". The movable is the
  singular object named; the pattern's other members are the plural phrase's
  objects, or the movable's like objects. When only a plural is named, the
  member whose description says it is out of place ("lying on its side")
  moves; without such a cue the parser refuses to guess.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from dream2real.errors import UserError
from dream2real.frame import ViewFrame
from dream2real.language.build import build_taskspec
from dream2real.language.clauses import read_clauses
from dream2real.language.config import RulesConfig
from dream2real.language.cues import RESULTATIVE, wants_upright
from dream2real.language.embed import get_embedder
from dream2real.language.errors import AmbiguityError, GroundingError, InstructionError
from dream2real.language.goal import goal_constraints, with_names
from dream2real.language.grounding import GROUND_STOP, Grounded, Grounder
from dream2real.language.lexicon import lookup
from dream2real.language.objects import ObjectInfo
from dream2real.language.patterns import _KIND_TEXT, pattern_members
from dream2real.language.referring import Resolver
from dream2real.language.spans import (
    _CONJ,
    _MOVABLE_LEADS,
    _PATTERN_BOUNDS,
    _VERBISH,
    _clip,
    _drop_negated,
    _is_group,
    _phrase,
    _Span,
    _split,
    relation_spans,
)
from dream2real.language.taskspec import Relation, TaskSpec
from dream2real.language.text import (
    CONTAINERS,
    GROUP_MARKERS,
    KNOWN_WORDS,
    PATTERN_GENERIC,
    PATTERN_WORDS,
    RELATION_WORDS,
    SHAPE_WORDS,
    STOPWORDS,
    SURFACES,
    UPRIGHT_WORDS,
    content_words,
    edit_distance,
    fix_typos,
    is_stop,
    singular,
    tokenize,
    typo_budget,
)


@dataclass
class _Parsed:
    movable: int
    references: list[int]
    relation: str
    score: float
    warnings: list[str] = field(default_factory=list)
    fit: float = 1.0  # how well this reading of the sentence fits, to choose between readings
    pattern_refs: list[int] | None = None  # for patterns: the members that form it (subset of references)
    constraints: list[Relation] = field(default_factory=list)  # the goal's other constraints (clauses)
    # further places for the same object ("left of the bowl and in front of the mug"): (type, reference ids)
    more_places: list[tuple[str, list[int]]] = field(default_factory=list)


@dataclass
class _Failure(Exception):
    progress: int  # how many of the sentence's phrases grounded before this failed
    prior: float
    error: InstructionError


class RulesParser:
    name = "rules"

    def __init__(self, config: RulesConfig | None = None) -> None:
        self.config = config or RulesConfig()
        self._restore = False  # set per instruction by _parse_goal

    def _grounder(self, objects: list[ObjectInfo]) -> Grounder:
        c = self.config
        return Grounder(objects, embedder=get_embedder(c.embedder), min_score=c.min_score,
                        weak_score=c.weak_score, ambiguity_margin=c.ambiguity_margin,
                        close_margin=c.close_margin)

    def parse(self, instruction: str, objects: list[ObjectInfo], view: ViewFrame | None = None) -> TaskSpec:
        if not objects:
            raise UserError("the scene has no objects to rearrange")
        g = self._grounder(objects)
        tokens = tokenize(instruction)
        if not any(not is_stop(tokens, i, GROUND_STOP) for i in range(len(tokens))):
            raise InstructionError(f'the instruction "{instruction.strip()}" names nothing to move; '
                                   f"{g.scene()}")
        fixed, fixes = fix_typos(tokens, g.vocabulary) if self.config.fix_typos else (tokens, [])
        try:
            parsed = self._parse_goal(fixed, g, objects, view, instruction)
        except InstructionError as first:
            if not fixes:
                raise
            # a "correction" may have turned an unknown object word into a function word
            # ("pear" -> "near"): try the words as typed before giving up
            try:
                parsed = self._parse_goal(tokens, g, objects, view, instruction)
                fixes = []
            except InstructionError as second:
                if any(f'"{new}' in str(first) or f'{new}"' in str(first) for _, new in fixes):
                    raise second from None
                raise first from None
        parsed.warnings = [f'read "{a}" as "{b}"' for a, b in fixes] + parsed.warnings
        return build_taskspec(instruction, objects, parsed.movable, parsed.references, parsed.relation,
                              parser=self.name, confidence=parsed.score,
                              warnings=list(dict.fromkeys(parsed.warnings)),
                              relation_references=parsed.pattern_refs, constraints=parsed.constraints)

    # --- the goal: referring expressions, clauses, then the relation ----------------------------

    @staticmethod
    def _check_understood(rest: list[str], clauses: list, g: Grounder, instruction: str) -> None:
        """Words left beside the movable that neither name an object nor say anything known are an error:
        part of the goal would otherwise be dropped ("turn the mug upside down and spin it")."""
        unknown = [t for t in rest if t != "," and not t.startswith("@") and t not in KNOWN_WORDS
                   and t not in g.vocabulary and singular(t) not in g.vocabulary and not t.isdigit()
                   and not any(edit_distance(t, w) <= typo_budget(t) for w in g.vocabulary)]
        if unknown:
            said = ", ".join(f'"{c.text}" ({c.type.replace("_", " ")})' for c in clauses)
            raise InstructionError(f'did not understand "{" ".join(unknown)}" in "{_clip(instruction)}"; understood '
                                   f"{said}; rephrase or leave that part out; {g.scene()}")

    def _parse_goal(self, tokens: list[str], g: Grounder, objects: list[ObjectInfo], view: ViewFrame | None,
                    instruction: str) -> _Parsed:
        vocab = {w for o in g.objects for w in o.words}
        # "stand the bottle upright": the bottle meant is one that is not standing (see Grounder.one)
        self._restore = wants_upright(instruction)

        def has_goal(toks: list[str]) -> bool:
            return bool(relation_spans(toks)) or bool(read_clauses(toks, vocab).clauses) \
                or self._pattern_type(toks, g) is not None

        try:
            tokens = Resolver(g, objects, view, has_goal).rewrite(tokens)
            read = read_clauses(tokens, vocab)
        except InstructionError as e:
            raise type(e)(with_names(str(e), g)) from None
        rest = read.text.split()
        try:
            if self._pattern_type(rest, g) or relation_spans(rest) or not read.clauses:
                parsed = self._parse_tokens(rest, g, instruction)
            else:  # "turn the mug upside down": the clauses are the whole goal
                self._check_understood(rest, read.clauses, g, instruction)
                try:
                    moved = self._ground_movable(rest, g, 1.0)
                except _Failure as f:
                    raise f.error from None
                parsed = _Parsed(moved.ids[0], [], "", moved.score, moved.warnings)
            parsed.constraints = goal_constraints(parsed, read.clauses, g, objects)
        except InstructionError as e:
            raise type(e)(with_names(str(e), g)) from None
        if not parsed.relation:
            parsed.relation = parsed.constraints[0].type
        return parsed

    # --- sentence forms --------------------------------------------------------

    def _parse_tokens(self, tokens: list[str], g: Grounder, instruction: str) -> _Parsed:
        if tokens[:1] in (["dont"], ["never"]) or tokens[:2] == ["do", "not"] or tokens[:1] == ["not"]:
            raise InstructionError(f'"{_clip(instruction)}" says what not to do; say where the object should '
                                   f"go instead; {g.scene()}")
        tokens = _drop_negated(tokens)
        pattern = self._pattern_type(tokens, g)
        if pattern:
            return self._pattern(tokens, pattern, g, instruction)
        self._check_one_task(tokens, g)
        return self._relation(tokens, g, instruction)

    def _check_one_task(self, tokens: list[str], g: Grounder) -> None:
        """Refuse "put the apple in the bowl and the orange in the basket": two tasks, not one."""
        clauses = _split(tokens, {"and", "then", ",", "also"})
        clauses = [c for c in clauses if relation_spans(c) and content_words(c, GROUND_STOP)]
        if len(clauses) < 2:
            return
        movables = []
        for c in clauses:
            try:
                parsed = self._relation(c, g, " ".join(c))
            except InstructionError:
                return  # not two complete tasks: let the whole sentence be parsed as one
            movables.append(parsed.movable)
        if len(set(movables)) > 1:
            names = " and ".join(dict.fromkeys(g.by_id[i].info.name for i in movables))
            raise InstructionError(f"one object can be moved at a time, but the instruction moves {names}; "
                                   f"give one instruction per object; {g.scene()}")

    @staticmethod
    def _pattern_type(tokens: list[str], g: Grounder) -> str | None:
        for i, t in enumerate(tokens):
            kind = PATTERN_WORDS.get(t)
            if kind is None or t in g.vocabulary:  # an object called "rack" is not a pattern
                continue
            if t == "rack" and content_words(tokens[:i], GROUND_STOP):
                continue  # only the verb "rack the balls", not "the dish rack"
            before = tokens[i - 1] if i else ""
            after = tokens[i + 1] if i + 1 < len(tokens) else ""
            if t == "cross" and before not in {"a", "an", "the"} and after not in SHAPE_WORDS:
                continue
            # a pattern word before a noun is that noun's adjective: "the square metal box", "the ring binder"
            if after.isalpha() and after not in SHAPE_WORDS and after not in PATTERN_WORDS \
                    and after not in STOPWORDS and after not in RELATION_WORDS:
                continue
            return kind
        return None

    def _relation(self, tokens: list[str], g: Grounder, instruction: str) -> _Parsed:
        spans = relation_spans(tokens)
        if not spans:
            raise InstructionError(
                f'no goal in "{instruction.strip()}": say where the object should go, e.g. '
                f'"put the {g.names()[0]} next to the {g.names()[-1]}"; {g.scene()}')
        results: list[_Parsed] = []
        failures: list[_Failure] = []
        for sp in spans:
            x, y = tokens[:sp.start], tokens[sp.end:]
            if not content_words(x, GROUND_STOP | RESULTATIVE):
                # "into the bowl, put the apple": the reference comes first
                k = next((j for j, t in enumerate(y) if t == "," or t in _VERBISH or t == "with"), None)
                if k is not None:
                    x, y = y[k + 1:], y[:k]
            try:
                results.append(self._evaluate(sp, x, y, g))
            except _Failure as f:
                failures.append(f)
        if results:
            # the spatial phrase's prior breaks near-ties between splits; it is not a confidence
            return max(results, key=lambda r: r.fit)
        best = max(failures, key=lambda f: (f.progress, f.prior))
        raise best.error

    @staticmethod
    def _split_places(y: list[str]) -> tuple[list[str], list[tuple[_Span, list[str]]]]:
        """"the bowl and in front of the mug": the first reference, then each further place said for the same
        object (a conjunction followed by a spatial phrase), so no part of a compound goal is lost."""
        for k, t in enumerate(y):
            if t not in _CONJ or k == 0:
                continue
            rest = y[k + 1:]
            while rest[:1] and rest[0] in ("and", "also", "but", "then"):
                rest = rest[1:]
            inner = relation_spans(rest)
            if inner and inner[0].start == 0 and inner[0].type not in ("to", "between") \
                    and content_words(rest[inner[0].end:], GROUND_STOP):
                head, more = RulesParser._split_places(rest[inner[0].end:])
                return y[:k], [(inner[0], head), *more]
        return y, []

    def _evaluate(self, sp: _Span, x: list[str], y: list[str], g: Grounder) -> _Parsed:
        movable = self._ground_movable(x, g, sp.prior)
        y, more = self._split_places(y) if sp.type not in ("between", "centre_of") else (y, [])
        noun = lookup(content_words(self._movable_tokens(x), GROUND_STOP | RESULTATIVE))
        kind = noun[0] if noun is not None else None
        refs = self._ground_refs(y, sp, movable.ids[0], g, kind)
        extra = [(msp.type, self._ground_refs(my, msp, movable.ids[0], g, kind)) for msp, my in more]
        ref_ids: list[int] = []
        for r in refs:
            ref_ids += [i for i in r.ids if i not in ref_ids]
        if movable.ids[0] in ref_ids:
            name = g.by_id[movable.ids[0]].info.name
            raise _Failure(1, sp.prior, InstructionError(
                f"{name} is both the object to move and where it should go; {g.scene()}"))
        warnings = movable.warnings + [w for r in refs for w in r.warnings]
        score = min([movable.score] + [r.score for r in refs])
        rel = sp.type
        if rel == "between" and len(ref_ids) != 2:
            raise _Failure(1, sp.prior, InstructionError(
                f'"between" needs two objects, but "{_phrase(y)}" names {len(ref_ids)}; {g.scene()}'))
        if rel == "to":
            ref = g.by_id[ref_ids[0]]
            kinds = {ref.name_head, ref.desc_head}
            rel = "inside" if kinds & CONTAINERS else "on" if kinds & SURFACES else "near"
            warnings.append(f'read "to the {ref.info.name}" as "{rel}"')
            score *= 0.9
        fit = sp.prior * movable.score * min(r.score for r in refs)
        places = []
        for kind, grounded in extra:
            ids = [i for r in grounded for i in r.ids]
            if movable.ids[0] in ids:
                raise _Failure(1, sp.prior, InstructionError(
                    f"{g.by_id[movable.ids[0]].info.name} is both the object to move and where it should go; "
                    f"{g.scene()}"))
            warnings += [w for r in grounded for w in r.warnings]
            score = min([score] + [r.score for r in grounded])
            places.append((kind, ids))
        return _Parsed(movable.ids[0], ref_ids, rel, score, warnings, fit, more_places=places)

    @staticmethod
    def _movable_tokens(x: list[str]) -> list[str]:
        """The tokens naming the object to move: "move the apple from the basket": the source is not needed."""
        for src in ("from", "out"):
            if src in x and content_words(x[:x.index(src)], GROUND_STOP | RESULTATIVE):
                x = x[:x.index(src)]
        return x

    def _ground_movable(self, x: list[str], g: Grounder, prior: float) -> Grounded:
        stop = GROUND_STOP | RESULTATIVE
        x = self._movable_tokens(x)
        words = content_words(x, stop)
        if not words:
            raise _Failure(0, prior, GroundingError(f"no object to move is named; {g.scene()}"))
        phrase = _phrase(x, stop)
        parts = [p for p in _split(x, _CONJ) if content_words(p, stop)]
        if len(parts) >= 2:
            # "the apple and the orange": one object per instruction (but "the blue and white bowl" is one)
            singles = []
            for p in parts:
                try:
                    singles.append(g.one(_phrase(p, stop), content_words(p, stop)))
                except GroundingError:
                    break
            ids = {s.ids[0] for s in singles}
            if len(singles) == len(parts) and len(ids) == len(parts):
                whole = g.rank(words)[0].score
                if whole < min(s.score for s in singles) - 0.05:
                    names = " and ".join(g.by_id[i].info.name for i in ids)
                    raise _Failure(1, prior, InstructionError(
                        f"one object can be moved at a time, but the instruction moves {names}; "
                        f"{g.scene()}"))
        if _is_group(x, stop):
            try:
                grp = g.group(phrase, words, wide=False)
            except GroundingError as e:
                raise _Failure(0, prior, e) from None
            if len(grp.ids) > 1:
                names = ", ".join(g.by_id[i].info.name for i in grp.ids)
                raise _Failure(1, prior, InstructionError(
                    f'one object can be moved at a time, but "{_clip(phrase)}" names {names}; {g.scene()}'))
        try:
            return g.one(phrase, words, prefer_displaced=True, restore=self._restore)
        except GroundingError as e:
            raise _Failure(0, prior, e) from None

    def _ground_refs(self, y: list[str], sp: _Span, movable: int, g: Grounder,
                     movable_kind: str | None = None) -> list[Grounded]:
        """The reference objects ``y`` names (never the movable); ``movable_kind``: the lexicon noun the movable
        was named by, if any."""
        words = content_words(y, GROUND_STOP)
        rel_text = sp.type.replace("_", " ")
        if not words:
            raise _Failure(1, sp.prior, GroundingError(
                f'"{rel_text}" what? no reference object is named; {g.scene()}'))
        phrase = _phrase(y)
        parts = [p for p in _split(y, _CONJ) if content_words(p, GROUND_STOP)]
        part_error: GroundingError | None = None
        if len(parts) >= 2:
            grounded: list[Grounded] = []
            for p in parts:
                try:
                    if _is_group(p):
                        grounded.append(g.group(_phrase(p), content_words(p, GROUND_STOP), {movable}))
                    else:
                        grounded.append(g.one(_phrase(p), content_words(p, GROUND_STOP), exclude={movable}))
                except GroundingError as e:
                    part_error = e
                    break
            ids = [i for gr in grounded for i in gr.ids]
            if len(grounded) == len(parts) and len(set(ids)) == len(ids):
                whole = g.rank(words)[0].score
                if sp.type in ("between", "centre_of") or whole < min(gr.score for gr in grounded) - 0.05:
                    return grounded
        ranked = g.rank(words)
        other_kind = ""
        if ranked and ranked[0].id == movable and ranked[0].score >= g.weak_score:
            # an object named only by its looks may fit two nouns, but one thing is not both: "stand the bottle
            # upright near the plant" names two things even where the lying bottle fits "plant" best
            ref_noun = lookup(words)
            if not (g.by_id[movable].info.described and ref_noun is not None and movable_kind is not None
                    and ref_noun[0] != movable_kind):
                raise _Failure(1, sp.prior, InstructionError(
                    f"{ranked[0].name} is both the object to move and where it should go; {g.scene()}"))
            other_kind = (f'"{_clip(phrase)}" fits {ranked[0].name} best, but that is the {movable_kind} to move: '
                          f"grounded it among the other objects")
        inner = relation_spans(y)
        if inner and inner[0].start > 0 and not content_words(y[inner[0].start:], GROUND_STOP):
            # "the bowl on the left": no spatial disambiguation here, and say so
            note = f'ignored "{_clip(_phrase(y[inner[0].start:], frozenset()))}" after "{_phrase(y[:inner[0].start])}"'
        else:
            note = ""
        try:
            if _is_group(y):
                got = [g.group(phrase, words, {movable})]
            else:
                got = [g.one(phrase, words, exclude={movable})]
            if sp.type == "between" and part_error is not None and len(got[0].ids) < 2:
                raise _Failure(1, sp.prior, part_error)  # "between A and B" where B fits nothing or several: say so
            got[0].warnings += [w for w in (other_kind, note) if w]
            return got
        except AmbiguityError as e:
            if sp.type == "between":  # "between the bowls": both of them
                grp = g.group(phrase, words, {movable})
                if len(grp.ids) == 2:
                    return [grp]
            inner = self._trim_locative(y, sp, movable, g)
            if inner is None:
                raise _Failure(1, sp.prior, e) from None
            return inner
        except GroundingError as e:
            raise _Failure(1, sp.prior, e) from None

    def _trim_locative(self, y: list[str], sp: _Span, movable: int, g: Grounder) -> list[Grounded] | None:
        """"the cup near the kettle": ground "the cup" alone, and say the rest was not used."""
        inner = relation_spans(y)
        if not inner or inner[0].start == 0:
            return None
        head, rest = y[:inner[0].start], y[inner[0].start:]
        if not content_words(head, GROUND_STOP):
            return None
        try:
            got = self._ground_refs(head, sp, movable, g)
        except _Failure:
            return None
        got[0].warnings.append(f'ignored "{_clip(_phrase(rest, frozenset()))}" after "{_phrase(head)}"')
        got[0].score *= 0.9
        return got

    def _pattern(self, tokens: list[str], kind: str, g: Grounder, instruction: str) -> _Parsed:
        stop = GROUND_STOP | PATTERN_GENERIC | (SHAPE_WORDS - UPRIGHT_WORDS) | RESULTATIVE
        chunks: list[tuple[str, list[str]]] = []  # (word before the chunk, chunk)
        lead, cur = "", []
        for t in tokens:
            if t in _PATTERN_BOUNDS or (t in PATTERN_WORDS and t not in g.vocabulary):
                if cur:
                    chunks.append((lead, cur))
                lead, cur = t, []
            else:
                cur.append(t)
        if cur:
            chunks.append((lead, cur))
        singles: list[tuple[str, list[str]]] = []
        groups: list[tuple[str, list[str]]] = []
        for lead, chunk in chunks:
            has_marker = any(t in GROUP_MARKERS for t in chunk)
            if not content_words(chunk, stop) and not has_marker:
                continue
            (groups if _is_group(chunk, stop) else singles).append((lead, chunk))
        warnings: list[str] = []
        score = 1.0
        group_ids: list[int] = []
        group_named = False
        for _, chunk in groups:
            words = content_words(chunk, stop)
            if not words:
                continue  # "the others": the movable's like objects, below
            grp = g.group(_phrase(chunk, stop), words)
            group_ids += [i for i in grp.ids if i not in group_ids]
            warnings += grp.warnings
            score = min(score, grp.score)
            group_named = True
        movable: int | None = None
        extra: list[int] = []
        if singles:
            ordered = sorted(singles, key=lambda c: c[0] not in _MOVABLE_LEADS)
            for n, (_, chunk) in enumerate(ordered):
                got = g.one(_phrase(chunk, stop), content_words(chunk, stop), prefer_displaced=True)
                warnings += got.warnings
                score = min(score, got.score)
                if n == 0:
                    movable = got.ids[0]
                elif got.ids[0] not in extra:
                    extra.append(got.ids[0])
        else:
            if not group_ids:
                raise InstructionError(f'no objects named to form the {_KIND_TEXT[kind]} in '
                                       f'"{instruction.strip()}"; {g.scene()}')
            displaced = [i for i in group_ids if g.by_id[i].displaced]
            names = ", ".join(g.by_id[i].info.name for i in group_ids)
            if len(group_ids) == 1:
                displaced = group_ids  # a single candidate: the check below reports it has no partners
            if len(displaced) != 1:
                why = "none is" if not displaced else "several are"
                raise AmbiguityError(
                    f"which object should move? of {names}, {why} described as out of place; "
                    f'name it, e.g. "complete the {_KIND_TEXT[kind]} with the '
                    f'{g.by_id[group_ids[0]].info.name}"; {g.scene()}')
            movable = displaced[0]
            warnings.append(f"moving {g.by_id[movable].info.name}: its description says it is out of place")
        assert movable is not None
        refs = [i for i in group_ids if i != movable] if group_named else g.like(movable)
        refs += [i for i in extra if i not in refs and i != movable]
        if not refs:
            name = g.by_id[movable].info.name
            raise InstructionError(f"nothing to form a {_KIND_TEXT[kind]} with: no other objects "
                                   f"like {name} are named or in the scene; {g.scene()}")
        members = pattern_members([g.by_id[i].info for i in refs])
        if len(members) < len(refs):
            apart = ", ".join(g.by_id[i].info.name for i in refs if i not in members)
            warnings.append(f"{apart} lie apart from the {_KIND_TEXT[kind]}: shown to the VLM but "
                            "not used as its references")
        return _Parsed(movable, refs, kind, score, warnings, pattern_refs=members)
