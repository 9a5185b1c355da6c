"""EVALUATION CODE (privileged): which ground-truth success region judges an instruction on a simulated scan.

The benchmark's tasks carry their region (``success:`` in the task files); a run made outside the
benchmark (``dream2real imagine`` then ``execute``, the demo) is judged by the same regions of
:mod:`dream2real.benchmark.success`: the task file's region when its instruction is one of the built-in
tasks of that scene, else one read from the wording ("inside the X", "beside the X") with X matched to the
simulator's objects. Nothing in the pipeline that decides what the robot does may import this module.
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np

from dream2real.benchmark.success import evaluate

# wording -> region type of benchmark/success.py (longest phrases are tried first)
_WORDING = {"inside": "inside", "into": "inside", "in": "inside", "beside": "beside", "next to": "beside",
            "near": "beside"}
_REF_KEY = {"inside": "container", "beside": "reference"}
# "in between", "in front of", "near the middle of": other relations, which this reading does not judge
_NOT_AFTER = r"(?!\s+(?:between|front|the\s+middle|middle|the\s+centre|centre|line|a\s+row|a\s+circle))"
_FILLER = {"the", "a", "an", "and", "of", "that", "this"}


def _norm(text: str) -> str:
    return " ".join(re.findall(r"[a-z0-9]+", text.lower()))


def match_object(phrase: str, gt: dict[str, Any]) -> str | None:
    """The ground-truth object a phrase names best (name words count twice, description words once)."""
    words = set(re.findall(r"[a-z]+", phrase.lower())) - _FILLER
    best, score = None, 0
    for o in gt.get("objects", []):
        s = 2 * len(words & set(re.findall(r"[a-z]+", o["name"].lower()))) \
            + len(words & set(re.findall(r"[a-z]+", o.get("description", "").lower())))
        if s > score:
            best, score = o["name"], s
    return best


def success_for(instruction: str | None, gt: dict[str, Any]) -> tuple[str | None, dict[str, Any]] | None:
    """(the object the task moves, or None for "whichever was moved"; its success region), or None if undefined."""
    if not instruction:
        return None
    from dream2real.benchmark.tasks import builtin_tasks

    scene = str(gt.get("scene", ""))
    for t in builtin_tasks():
        if _norm(t.instruction) == _norm(instruction) and t.scene.split("/")[-1].removesuffix(".yaml") == scene:
            return t.movable, t.success
    text = instruction.lower()
    for phrase in sorted(_WORDING, key=len, reverse=True):
        m = re.search(rf"\b{phrase}\b{_NOT_AFTER}(.*)$", text)
        if m:
            ref = match_object(m.group(1), gt)
            kind = _WORDING[phrase]
            return (None, {"type": kind, _REF_KEY[kind]: ref}) if ref else None
    return None


def judge(instruction: str | None, gt: dict[str, Any], moved: str, position: np.ndarray,
          quaternion: np.ndarray) -> dict[str, Any] | None:
    """Whether ``moved`` at the (true) pose satisfies the instruction's success region; None when undefined."""
    found = success_for(instruction, gt)
    if found is None:
        return None
    movable, success = found
    ref = success.get("container") or success.get("reference") or success.get("support") or ""
    region = f"{success['type']} {ref}".strip()
    if movable is not None and movable != moved:
        return {"inside": False, "region": region, "moved": moved, "expected": movable}
    outcome = evaluate(success, gt, moved, np.asarray(position, float), np.asarray(quaternion, float))
    return {"inside": bool(outcome.success), "region": region, **outcome.to_dict()}
