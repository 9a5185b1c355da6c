"""Token and phrase helpers for the rules parser: clause cue words, negated clauses, relation spans."""

from __future__ import annotations

from dataclasses import dataclass

from dream2real.language.grounding import GROUND_STOP
from dream2real.language.text import GROUP_MARKERS, RELATION_PHRASES, VERBS, is_plural, is_stop

# Clause boundaries for the pattern form and for reordered relation sentences.
_VERBISH = VERBS | {"completes", "completed", "finishes", "finished", "forms", "formed", "makes", "made",
                    "lines", "lined", "arranged", "arranges", "placed", "stands", "sets", "fill", "fits"}
_PATTERN_BOUNDS = _VERBISH | {"with", "using", "by", "so", "that", "to", "into", "as", "of", ",", "and",
                              "for", "then", "until", "such", "which", "they", "them", "it", "will"}
_MOVABLE_LEADS = {"with", "using", "use", "add", "adding", "by", "put", "place", "move", "placing",
                  "putting", "moving", "set", "get", "bring", "take", "stand", "pop"}
_CONJ = {"and", ",", "plus"}
_NEGATIONS = (("instead", "of"), ("rather", "than"), ("but", "not"), ("and", "not"), ("not",))


def _clip(text: str, n: int = 60) -> str:
    text = " ".join(text.split())
    return text if len(text) <= n else text[: n - 3].rstrip() + "..."


def _phrase(tokens: list[str], stop: frozenset[str] = GROUND_STOP) -> str:
    """The phrase as the user wrote it, trimmed of leading/trailing function words."""
    keep = [i for i in range(len(tokens)) if not is_stop(tokens, i, stop)]
    if not keep:
        return " ".join(t for t in tokens if t != ",")
    return " ".join(t for t in tokens[keep[0]:keep[-1] + 1] if t != ",")


def _is_group(tokens: list[str], stop: frozenset[str] = GROUND_STOP) -> bool:
    """A plural or set phrase: "the bottles", "the other balls", "the rest", "both bowls"."""
    for i, t in enumerate(tokens):
        if t in GROUP_MARKERS and (t != "rest" or (i > 0 and tokens[i - 1] == "the")):
            return True
    content = [t for i, t in enumerate(tokens) if not is_stop(tokens, i, stop) and not t.isdigit()]
    return bool(content) and is_plural(content[-1])


def _split(tokens: list[str], seps: set[str]) -> list[list[str]]:
    parts, cur = [], []
    for t in tokens:
        if t in seps:
            parts.append(cur)
            cur = []
        else:
            cur.append(t)
    parts.append(cur)
    return [p for p in parts if p]


def _drop_negated(tokens: list[str]) -> list[str]:
    """Remove "..., not the basket" / "instead of the basket" clauses: they name no target."""
    out: list[str] = []
    i = 0
    while i < len(tokens):
        for neg in _NEGATIONS:
            n = len(neg)
            # a leading "not" ("do not ...") negates the whole command: leave it to fail plainly
            if tuple(tokens[i:i + n]) == neg and (i >= 2 or neg != ("not",)):
                j = i + n
                while j < len(tokens) and tokens[j] != ",":
                    j += 1
                i = j
                break
        else:
            out.append(tokens[i])
            i += 1
    return out


@dataclass
class _Span:
    start: int
    end: int
    type: str
    prior: float


def relation_spans(tokens: list[str]) -> list[_Span]:
    """Every spatial phrase in the sentence, longest match first at each position."""
    spans = []
    i = 0
    while i < len(tokens):
        for phrase, rel, prior in RELATION_PHRASES:
            n = len(phrase)
            if tuple(tokens[i:i + n]) == phrase:
                spans.append(_Span(i, i + n, rel, prior))
                i += n
                break
        else:
            i += 1
    return spans
