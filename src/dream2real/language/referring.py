"""Referring expressions: "the leftmost can", "the can closest to the mug", "the second cup from the right",
"the bigger orange", "the bowl on the shelf", resolved from the scene model's geometry.

A noun phrase (a run of the scene's own words after "the") names a set of candidates, the objects it fits
about equally well; a selector next to it (a superlative, an ordinal, a place) picks one of them from
their positions and sizes. The phrase is then replaced by a placeholder token ``@<id>`` that grounds to
exactly that object, so the rest of the parser sees an unambiguous name. A selector that cannot decide
(two cans equally far left) is an error that says so, never a guess.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dream2real.frame import ViewFrame
from dream2real.language.clauses import LEVEL_NOUNS, UNIT_WORDS
from dream2real.language.errors import AmbiguityError, GroundingError
from dream2real.language.goal import on_table
from dream2real.language.grounding import Grounder
from dream2real.language.lexicon import lexicon_words
from dream2real.language.objects import ObjectInfo
from dream2real.language.text import COLOURS, FURNITURE_NOUNS, ORDINALS, canon_colour, singular

_SIDE = {"left": "left", "right": "right", "front": "front", "back": "behind", "rear": "behind"}
_PREFIX = {  # selector word before the noun -> (kind, argument)
    "leftmost": ("extreme", "left"), "rightmost": ("extreme", "right"), "frontmost": ("extreme", "front"),
    "backmost": ("extreme", "behind"), "rearmost": ("extreme", "behind"),
    "biggest": ("size", "max"), "largest": ("size", "max"), "bigger": ("size", "max"), "larger": ("size", "max"),
    "big": ("size", "max"), "large": ("size", "max"), "smallest": ("size", "min"), "smaller": ("size", "min"),
    "small": ("size", "min"), "little": ("size", "min"), "tiny": ("size", "min"),
    "tallest": ("height", "max"), "taller": ("height", "max"), "tall": ("height", "max"),
    "shortest": ("height", "min"), "shorter": ("height", "min"),
    "middle": ("middle", ""), "centre": ("middle", ""), "center": ("middle", ""), "central": ("middle", ""),
    "nearest": ("extreme", "front"), "closest": ("extreme", "front"), "furthest": ("extreme", "behind"),
    "farthest": ("extreme", "behind"),
}
_ORDINAL_WORDS = {**{w: n for w, n in ORDINALS.items() if isinstance(n, int)}, "last": -1}
_GAP = 0.01  # metres: an extreme must lead the runner-up by this much to be "the leftmost"
_SIZE_RATIO = 1.2  # volumes must differ this much for "the bigger one"


@dataclass
class _Hit:
    start: int  # token index of the phrase's "the"
    end: int  # one past the selector's last token
    words: list[str]  # the noun phrase's words
    kind: str
    arg: str
    ref: tuple[int, int] | None = None  # token span of a reference phrase ("closest to THE MUG")


class Resolver:
    def __init__(self, grounder: Grounder, objects: list[ObjectInfo], view: ViewFrame | None,
                 has_goal: Callable[[list[str]], bool]) -> None:
        self.g = grounder
        self.by_id = {o.id: o for o in objects}
        self.view = view or ViewFrame()
        self.vocab = {singular(w) for o in grounder.objects for w in o.words} | set(COLOURS)
        if any(o.info.described for o in grounder.objects):  # "the leftmost apple" among objects named by looks
            self.vocab |= lexicon_words() | FURNITURE_NOUNS  # (and "the cup on the shelf": see _placed)
        self.has_goal = has_goal
        bottoms = [o.bottom for o in objects if o.bottom is not None]
        self.floor = min(bottoms) if bottoms else 0.0

    # ------------------------------------------------------------------ finding phrases
    def _np(self, tokens: list[str], i: int) -> int:
        """End of the noun phrase starting at ``i``: a run of the scene's own words."""
        j = i
        while j < len(tokens) and (singular(tokens[j]) in self.vocab or tokens[j].isdigit()) \
                and tokens[j] not in _PREFIX and tokens[j] not in ("that", "which", "on", "in", "to", "of"):
            if tokens[j].isdigit() and tokens[j + 1:j + 2] and tokens[j + 1] in UNIT_WORDS:
                break  # a distance ("the big bear 8 cm to the right"), not a name's number
            j += 1
        return j

    def _hits(self, tokens: list[str]) -> list[_Hit]:
        out: list[_Hit] = []
        n = len(tokens)
        i = 0
        while i < n:
            if tokens[i] not in ("the", "a", "an"):
                i += 1
                continue
            j = i + 1
            pre = None
            if j < n and tokens[j] in _PREFIX:
                pre = _PREFIX[tokens[j]]
                j += 1
            elif j < n and tokens[j] in _ORDINAL_WORDS:
                pre = ("ordinal", tokens[j])
                j += 1
            k = self._np(tokens, j)
            if k == j:
                i += 1
                continue
            words = tokens[j:k]
            if pre is not None and pre[0] in ("extreme", "middle", "ordinal") and singular(words[-1]) in LEVEL_NOUNS:
                pre = None  # "the top shelf", "the middle level": a support level (language.clauses)
            hit = self._postfix(tokens, i, k, words, pre)
            if hit is None and pre is not None and pre[0] != "ordinal":
                hit = _Hit(i, k, words, *pre)
            if hit is not None:
                out.append(hit)
                i = hit.end
            else:
                i = k
        return out

    def _postfix(self, tokens: list[str], i: int, k: int, words: list[str], pre) -> _Hit | None:
        t = tokens[k:k + 7]
        skip = 2 if t[:2] in (["that", "is"], ["which", "is"]) else 1 if t[:1] in (["that"], ["which"]) else 0
        that = skip > 0
        t = t[skip:]
        k += skip
        if that and t[:1] and t[0] in COLOURS:  # "the cup that is red"
            return _Hit(i, k + 1, words, "colour", t[0])
        # ordinals: "second from the left", "the second cup from the right"
        if pre is not None and pre[0] == "ordinal" and t[:2] == ["from", "the"] and t[2:3] and t[2] in _SIDE:
            return _Hit(i, k + 3, words, "ordinal", f"{pre[1]}:{_SIDE[t[2]]}")
        if t[:1] and t[0] in _ORDINAL_WORDS and t[1:3] == ["from", "the"] and t[3:4] and t[3] in _SIDE:
            return _Hit(i, k + 4, words, "ordinal", f"{t[0]}:{_SIDE[t[3]]}")
        if t[:1] and t[0] in ("furthest", "farthest", "most") and t[1:3] == ["to", "the"] and t[3:4] and t[3] in _SIDE:
            return _Hit(i, k + 4, words, "extreme", _SIDE[t[3]])
        if t[:3] == ["on", "the", "far"] and t[3:4] and t[3] in _SIDE:
            return _Hit(i, k + 4, words, "extreme", _SIDE[t[3]])
        if t[:3] == ["in", "the", "middle"] and t[3:4] != ["of"]:
            return _Hit(i, k + 3, words, "middle", "")
        if t[:1] and t[0] in ("closest", "nearest") and (t[1:3] == ["to", "the"] or t[1:2] == ["the"]):
            r0 = k + (3 if t[1] == "to" else 2)
            r1 = self._np(tokens, r0)
            if r1 > r0:
                return _Hit(i, r1, words, "nearest", "", (r0, r1))
        if t[:1] and t[0] in ("furthest", "farthest") and t[1:3] == ["from", "the"]:
            r0 = k + 3
            r1 = self._np(tokens, r0)
            if r1 > r0:
                return _Hit(i, r1, words, "furthest", "", (r0, r1))
        if t[:2] in (["on", "the"], ["in", "the"], ["inside", "the"]):
            r0 = k + 2
            r1 = self._np(tokens, r0)
            place = tokens[r0:r1] or (["table"] if tokens[r0:r0 + 1] == ["table"] else [])
            if place or tokens[r0:r0 + 1] == ["table"]:
                r1 = max(r1, r0 + 1)
                return _Hit(i, r1, words, "place_that" if that else "place", tokens[k], (r0, r1))
        return None

    # ------------------------------------------------------------------ resolving
    def candidates(self, words: list[str], band: float = 0.15) -> list[int]:
        """The objects ``words`` fit: within ``band`` of the best match or a match the grounder would not call
        weak (an object measured as a long yellow object is a banana as well as the curved ones), and at least
        the grounder's minimum."""
        ranked = self.g.rank(words)
        if not ranked or ranked[0].score < self.g.min_score:
            raise self.g.not_found(" ".join(words), ranked)
        best = ranked[0].score
        return [m.id for m in ranked if m.score >= max(self.g.min_score, min(best - band, self.g.weak_score))]

    def _pos(self, i: int) -> np.ndarray:
        c = self.by_id[i].centroid
        return np.asarray(c if c is not None else (0.0, 0.0, 0.0), float)

    def _pick(self, values: dict[int, float], best: str, what: str, gap: float, phrase: str) -> int:
        order = sorted(values, key=lambda i: -values[i] if best == "max" else values[i])
        if len(order) > 1 and abs(values[order[0]] - values[order[1]]) < gap:
            names = ", ".join(self.by_id[i].name for i in order[:2])
            raise AmbiguityError(f'"{phrase}": {names} are about equally {what}; say which one; {self.g.scene()}')
        return order[0]

    def resolve(self, hit: _Hit, tokens: list[str]) -> int | None:
        phrase = " ".join(tokens[hit.start:hit.end])
        cands = self.candidates(hit.words)
        if hit.kind in ("place", "place_that"):
            rwords = tokens[hit.ref[0]:hit.ref[1]] if hit.ref else []
            inside = [i for i in cands if self._placed(i, rwords, hit.arg)]
            if len(inside) == 1:
                return inside[0]
            if hit.kind == "place" or not inside:
                return None  # "the can on the table" may be the goal, not which can
            names = ", ".join(self.by_id[i].name for i in inside)
            raise AmbiguityError(f'"{phrase}" fits {names}; say which one; {self.g.scene()}')
        if hit.kind == "colour":
            # the candidates mostly of that colour; else those of everything the noun may name, since the
            # colour is what singles it out ("the teddy bear that is pink" among others that fit "teddy bear"
            # better); a candidate with only some of it against another thing mostly of it is not decided
            colour = canon_colour(hit.arg)
            wide = self.candidates(hit.words, band=1.0)
            some = [i for i in cands if colour in self.g.by_id[i].colours]
            mostly = [i for i in some if tuple(self.by_id[i].colours[:1]) == (colour,)]
            wide_some = [i for i in wide if colour in self.g.by_id[i].colours]
            wide_mostly = [i for i in wide_some if tuple(self.by_id[i].colours[:1]) == (colour,)]
            if not mostly and some and wide_mostly:
                names = ", ".join(self.by_id[i].name for i in some + wide_mostly)
                raise AmbiguityError(f'"{phrase}": {names} could each be meant; say which one; {self.g.scene()}')
            coloured = mostly or some or wide_mostly or wide_some
            if not coloured:
                raise GroundingError(f'no {hit.arg} {" ".join(hit.words)} in the scene; {self.g.scene()}')
            words = [hit.arg, *hit.words]
            return self.g.one(" ".join(words), words, exclude=set(self.by_id) - set(coloured)).ids[0]
        if len(cands) == 1:
            return cands[0]
        if hit.kind == "extreme":
            d = self.view.direction(hit.arg)
            return self._pick({i: float(self._pos(i)[:2] @ d) for i in cands}, "max",
                              f"far to the {hit.arg}" if hit.arg in ("left", "right") else f"far {hit.arg}",
                              _GAP, phrase)
        if hit.kind in ("size", "height"):
            def vol(i: int) -> float:
                s = self.by_id[i].size or (0.0, 0.0, 0.0)
                return float(s[2]) if hit.kind == "height" else float(np.prod(s))
            vals = {i: float(np.log(max(vol(i), 1e-9))) for i in cands}
            return self._pick(vals, hit.arg, "big" if hit.kind == "size" else "tall", np.log(_SIZE_RATIO), phrase)
        if hit.kind == "middle":
            if len(cands) % 2 == 0:
                raise AmbiguityError(f'"{phrase}": there are {len(cands)} of them, so none is in the middle; '
                                     f"say which one; {self.g.scene()}")
            d = self.view.direction("left")
            order = sorted(cands, key=lambda i: -float(self._pos(i)[:2] @ d))
            return order[len(order) // 2]
        if hit.kind == "ordinal":
            word, side = hit.arg.split(":") if ":" in hit.arg else (hit.arg, "left")
            n = _ORDINAL_WORDS[word]
            d = self.view.direction(side)
            order = sorted(cands, key=lambda i: -float(self._pos(i)[:2] @ d))
            proj = [float(self._pos(i)[:2] @ d) for i in order]
            if not -len(order) <= (n - 1 if n > 0 else n) < len(order):
                raise GroundingError(f'"{phrase}": there are only {len(order)}; {self.g.scene()}')
            idx = n - 1 if n > 0 else n
            j = idx % len(order)
            close = [abs(proj[j] - proj[m]) < _GAP for m in (j - 1, j + 1) if 0 <= m < len(order)]
            if any(close):
                raise AmbiguityError(f'"{phrase}": two of them are level from the {side}; say which one; '
                                     f"{self.g.scene()}")
            return order[j]
        if hit.kind in ("nearest", "furthest"):
            assert hit.ref is not None
            rwords = tokens[hit.ref[0]:hit.ref[1]]
            ref = self.g.one(" ".join(rwords), rwords, exclude=set(cands)).ids[0]
            r = self._pos(ref)[:2]
            vals = {i: float(np.linalg.norm(self._pos(i)[:2] - r)) for i in cands}
            return self._pick(vals, "min" if hit.kind == "nearest" else "max",
                              "close to" if hit.kind == "nearest" else "far from", _GAP, phrase)
        return None

    def _placed(self, i: int, where: list[str], prep: str) -> bool:
        """Whether object ``i`` stands on (or in) the named place: the table, or an object / its levels."""
        o = self.by_id[i]
        if o.bottom is None or o.centroid is None:
            return False
        if where in (["table"], ["tabletop"]) and "table" not in self.vocab:
            return on_table(o, self.floor)
        xy = np.asarray(o.centroid[:2])

        def stands_on(levels, raised_only: bool = False) -> bool:
            for z, _, (x0, y0, x1, y1) in levels:
                raised = z - self.floor > 0.01
                if raised_only and not raised:
                    continue
                if abs(o.bottom - z) < 0.012 and x0 <= xy[0] <= x1 and y0 <= xy[1] <= y1 \
                        and (not raised or o.bottom - self.floor > 0.008):
                    return True
            return False

        try:
            ref = self.g.one(" ".join(where), where, exclude={i}).ids[0]
        except AmbiguityError:
            return False
        except GroundingError:
            # named only by their looks, objects cannot be "the shelf": on the shelf is then on a raised board
            # of the scene's furniture (the levels every object sees under it)
            if set(where) & FURNITURE_NOUNS and any(x.described for x in self.by_id.values()):
                return stands_on([lv for x in self.by_id.values() for lv in x.levels], raised_only=True)
            return False
        r = self.by_id[ref]
        if stands_on(r.levels):
            return True
        if r.centroid is None or r.size is None:
            return False
        lo = np.asarray(r.centroid) - np.asarray(r.size) / 2
        hi = np.asarray(r.centroid) + np.asarray(r.size) / 2
        within = bool(np.all((xy >= lo[:2] - 0.01) & (xy <= hi[:2] + 0.01)))
        return within and (prep != "on" or o.bottom >= hi[2] - 0.02) and o.bottom > self.floor + 0.005

    def rewrite(self, tokens: list[str]) -> list[str]:
        """The tokens with each resolved referring expression replaced by ``the @<id>``."""
        out = list(tokens)
        for hit in reversed(self._hits(tokens)):
            got = self.resolve(hit, out)
            if got is None:
                continue
            new = out[:hit.start] + ["the", f"@{got}"] + out[hit.end:]
            if hit.kind == "place" and not self.has_goal(new[hit.start + 2:]):
                continue  # "put the can on the table": the place is the goal
            out = new
        return out
