"""Words about how the moved object should end up: resultative words and the upright cue."""

from __future__ import annotations

import re

# Words that say how the moved object should end up, not which object it is:
# "stand the bottle UPRIGHT in front of the book" still means the fallen bottle.
RESULTATIVE = frozenset({"upright", "vertically", "vertical", "straight", "erect", "up", "upwards", "flat",
                         "upside", "down", "sideways"})

_UPRIGHT_CUES = frozenset({"upright", "vertical", "vertically", "erect", "stand", "stood"})


def wants_upright(instruction: str) -> bool:
    """Whether the instruction asks for the object to end up standing ("stand the bottle ...", "upright").

    "standing" alone is left out: it usually describes a reference ("next to the standing bottles").
    """
    words = re.findall(r"[a-z]+", instruction.lower())
    return any(w in _UPRIGHT_CUES for w in words)
