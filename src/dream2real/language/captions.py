"""Goal and normalising captions for the VLM scorer, in the paper's style.

Goal: "an apple inside a blue and white bowl"; normalising: "an apple and a
blue and white bowl" (the same objects without the relation, so the score
ratio rewards the arrangement rather than how the objects look).
"""

from __future__ import annotations

import re

from dream2real.language.objects import ObjectInfo
from dream2real.language.text import count_word, plural, with_article

RELATION_WORDS = {"left": "to the left of", "right": "to the right of", "front": "in front of",
                  "inside": "inside", "on": "on", "beside": "beside", "near": "near",
                  "in_front_of": "in front of", "behind": "behind", "left_of": "to the left of",
                  "right_of": "to the right of", "under": "under"}
PATTERN_GOALS = {"row": "{group} in a neat row", "triangle": "{group} arranged in a triangle",
                 "x_shape": "{group} arranged in an X shape", "pattern": "{group} arranged in a symmetric pattern"}

# The movable's current state is not part of the goal: "a green bottle lying on its side" -> "a green bottle".
_STATE_RE = re.compile(r"\s+(?:that is |which is |that has been )?(?:lying|laying|standing|sitting|resting|"
                       r"leaning|toppled|fallen|tipped|knocked|turned|placed|upside|tilted|on its side)\b.*$")
_POST = {"of", "with", "that", "which", "on", "in", "from", "containing", "full", "filled", "holding", "for"}
_ARTICLES = {"a", "an", "the", "some", "one"}
_MAX_WORDS = 8  # longer descriptions (captioner paragraphs) read badly in a caption: use the name


def noun_phrase(obj: ObjectInfo, strip_state: bool = False) -> str:
    desc = obj.description.strip().rstrip(".").strip()
    if not desc or len(desc.split()) > _MAX_WORDS or any(c in desc for c in ",;:"):
        desc = re.sub(r"\s+\d+$", "", obj.name.strip())  # "red ball 2" -> "red ball"
    words = desc.split()
    if words and (words[0].lower() in _ARTICLES or words[0][1:].islower()):
        words[0] = words[0].lower()
    desc = " ".join(words)
    if strip_state:
        desc = _STATE_RE.sub("", desc) or desc
    return with_article(desc)


def _bare(phrase: str) -> list[str]:
    words = phrase.split()
    return words[1:] if words and words[0] in _ARTICLES else words


def _head_index(words: list[str]) -> int:
    for i, w in enumerate(words):
        if w in _POST and i > 0:
            return i - 1
    return len(words) - 1


def _plural_phrase(words: list[str]) -> str:
    words = list(words)
    h = _head_index(words)
    words[h] = plural(words[h])
    return " ".join(words)


def join(phrases: list[str]) -> str:
    if len(phrases) <= 1:
        return "".join(phrases)
    return ", ".join(phrases[:-1]) + " and " + phrases[-1]


def group_phrase(objs: list[ObjectInfo], strip_state: bool = True) -> str:
    """"three green bottles" for like objects, else a list "an apple, a banana and a pear"."""
    phrases = [noun_phrase(o, strip_state) for o in objs]
    if len(objs) == 1:
        return phrases[0]
    bare = [_bare(p) for p in phrases]
    n = count_word(len(objs))
    if all(b == bare[0] for b in bare):
        return f"{n} {_plural_phrase(bare[0])}"
    heads = [b[_head_index(b)] if b else "" for b in bare]
    if heads[0] and all(h == heads[0] for h in heads):
        # keep only the modifiers every member shares: "a red ball", "a black ball" -> "balls"
        mods = [w for w in bare[0][:_head_index(bare[0])] if all(w in b[:_head_index(b)] for b in bare[1:])]
        return f"{n} {' '.join(mods + [plural(heads[0])])}"
    return join(phrases)


def relation_captions(movable: ObjectInfo, relation: str, refs: list[ObjectInfo]) -> tuple[str, str]:
    m = noun_phrase(movable, strip_state=True)
    if relation in PATTERN_GOALS:
        group = group_phrase([movable, *refs])
        return PATTERN_GOALS[relation].format(group=group), group
    ref_phrases = [noun_phrase(r) for r in refs]
    if relation == "between" and len(refs) == 2:
        return f"{m} between {ref_phrases[0]} and {ref_phrases[1]}", join([m, *ref_phrases])
    ref_text = group_phrase(refs, strip_state=False) if len(refs) > 1 else ref_phrases[0]
    return f"{m} {RELATION_WORDS.get(relation, relation.replace('_', ' '))} {ref_text}", join([m, ref_text])


ORIENTATION_WORDS = {"upright": "standing upright", "upside_down": "upside down", "on_side": "lying on its side",
                     "flat": "lying flat"}
DIRECTION_TEXT = {"left": "the left", "right": "the right", "front": "the front", "behind": "the back", "up": "up",
                  "down": "down"}


def goal_captions(movable: ObjectInfo, constraints: list, by_id: dict[int, ObjectInfo]) -> tuple[str, str]:
    """Captions for a goal of several constraints: "a mug upside down on a shelf next to a box"."""
    m = noun_phrase(movable, strip_state=True)
    first = constraints[0]
    if first.type in PATTERN_GOALS:
        return relation_captions(movable, first.type, [by_id[i] for i in first.references])
    parts: list[str] = []
    named: list[str] = []
    for c in constraints:
        refs = [noun_phrase(by_id[i]) for i in c.references if i in by_id]
        named += [r for r in refs if r not in named]
        p = c.params
        if c.type in ORIENTATION_WORDS:
            parts.append(ORIENTATION_WORDS[c.type])
        elif c.type == "facing":
            parts.append(f"with its {p.get('part', 'front')} facing {DIRECTION_TEXT.get(p.get('direction'), '')}")
        elif c.type == "on_support":
            parts.append("on the table" if not refs else f"on {refs[0]}")
        elif c.type == "offset":
            parts.append(f"{round(100 * p['distance'])} cm {RELATION_WORDS.get(p['direction'] + '_of', p['direction'])}"
                         f" {refs[0] if refs else ''}".strip())
        elif c.type == "displaced":
            parts.append(f"moved {round(100 * p['distance'])} cm to {DIRECTION_TEXT.get(p['direction'], '')}")
        elif c.type == "between" and len(refs) == 2:
            parts.append(f"between {refs[0]} and {refs[1]}")
        elif c.type == "centre_of":
            parts.append(f"in the middle of {join(refs)}")
        elif c.type == "away_from":
            parts.append(f"far from {refs[0]}")
        else:
            parts.append(f"{RELATION_WORDS.get(c.type, c.type.replace('_', ' '))} {join(refs)}".strip())
    return f"{m} {' '.join(parts)}", join([m, *named])
