"""Compound places are all kept; goals that cannot hold together, and over-long instructions, are refused."""

from __future__ import annotations

import pytest

from dream2real.errors import UserError
from dream2real.language import MAX_INSTRUCTION, parse_instruction
from dream2real.language.objects import ObjectInfo

OBJS = [ObjectInfo(1, "apple", "a red apple", (0.0, 0.3, 0.03), (0.07, 0.07, 0.07)),
        ObjectInfo(2, "bowl", "a blue bowl", (0.2, 0.3, 0.03), (0.16, 0.16, 0.06)),
        ObjectInfo(3, "mug", "a teal mug", (0.4, 0.3, 0.05), (0.1, 0.1, 0.1))]


def _constraints(text: str) -> list[tuple[str, list[int]]]:
    return [(c.type, c.references) for c in parse_instruction(text, OBJS).constraints]


@pytest.mark.parametrize(("text", "expected"), [
    ("put the apple left of the bowl and right of the mug", [("left_of", [2]), ("right_of", [3])]),
    ("put the apple in front of the bowl, next to the mug", [("in_front_of", [2]), ("beside", [3])]),
    ("put the apple between the bowl and the mug", [("between", [2, 3])]),
    ("put the apple left of the bowl and the mug", [("left_of", [2, 3])]),
    ("put the apple outside the bowl", [("away_from", [2])]),
])
def test_every_place_of_a_compound_goal_is_kept(text, expected):
    assert _constraints(text) == expected


@pytest.mark.parametrize("text", [
    "put the apple inside the bowl and outside the bowl",
    "put the apple left of the bowl and right of the bowl",
    "put the apple in front of the bowl and behind the bowl",
    "put the apple near the bowl and far from the bowl",
    "put the apple on the bowl and under the bowl",
    "stand the mug upright and upside down",
    "turn the mug upside down and lay it on its side",
])
def test_goals_that_cannot_hold_together_are_refused(text):
    with pytest.raises(UserError, match="cannot hold") as exc:
        parse_instruction(text, OBJS)
    assert "\n" not in str(exc.value)


def test_empty_and_over_long_instructions_are_refused_with_the_limit():
    for empty in ("", "   "):
        with pytest.raises(UserError, match="empty"):
            parse_instruction(empty, OBJS)
    long = "put the apple in the bowl " * 1000
    with pytest.raises(UserError) as exc:
        parse_instruction(long, OBJS)
    msg = str(exc.value)
    assert str(MAX_INSTRUCTION) in msg and len(msg) < 200  # the limit said, the input not echoed whole
