"""EVALUATION CODE: what a person would call each ground-truth object, and phrases that name it uniquely.

Ways of naming (each reported separately by the benchmark): by ``name`` (the noun, when it is the only
one), by ``colour``, by ``size`` (big / small among two alike), by ``place`` (on the shelf, the leftmost,
the one closest to another object) and by ``order`` (second from the left). Left and right are the
robot's (``dream2real.benchmark.frame``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

import numpy as np
from shapely.geometry import Point

from dream2real.sim.catalogue import COLOURS, Kind, kind


@dataclass
class Thing:
    """One ground-truth object with what people would call it."""

    gt: dict[str, Any]
    kind: Kind | None
    colour: str | None
    support: str  # "table", "<furniture> level <i>", or "other"

    @property
    def name(self) -> str:
        return str(self.gt["name"])

    @property
    def noun(self) -> str:
        return self.kind.noun if self.kind else self.name

    @property
    def xy(self) -> np.ndarray:
        return np.asarray(self.gt["position"][:2], float)

    @property
    def volume(self) -> float:
        return float(np.prod(self.gt["size"]))

    @property
    def furniture(self) -> bool:
        return bool(self.kind and "furniture" in self.kind.roles) or "furniture" in self.gt.get("tags", [])


def things(gt: dict[str, Any]) -> list[Thing]:
    from dream2real.benchmark.success import _bottom, support_levels

    out: list[Thing] = []
    furniture = [o for o in gt["objects"] if "furniture" in o.get("tags", [])]
    for o in gt["objects"]:
        try:
            k: Kind | None = kind(o["shape"]["type"])
        except KeyError:
            k = None
        words = set(re.findall(r"[a-z]+", o.get("description", "").lower()))
        colour = next((c for c in COLOURS if c in words and (k is None or c != k.noun)), None)
        support = "other"
        bottom = _bottom(o)
        if abs(bottom) < 0.01:
            support = "table"
        for f in furniture:
            if f is o:
                continue
            for i, (z, poly) in enumerate(support_levels(f)):
                if abs(bottom - z) < 0.01 and poly.contains(Point(*o["position"][:2])):
                    support = f"{f['name']} level {i}"
        out.append(Thing(o, k, colour, support))
    return out


def refer(t: Thing, scene: list[Thing], mode: str) -> str | None:
    """A phrase that names ``t`` uniquely in the scene in the given way, or None when that way cannot."""
    same = [s for s in scene if s.noun == t.noun and not s.furniture]
    if mode == "name":
        return t.noun if len(same) == 1 else None
    if len(same) < 2:
        return None
    if mode == "colour":
        if t.colour and sum(s.colour == t.colour for s in same) == 1:
            return f"{t.colour} {t.noun}"
        return None
    if mode == "size":
        peers = [s for s in same if s.colour == t.colour]
        if len(peers) != 2:
            return None
        other = peers[0] if peers[1] is t else peers[1]
        ratio = t.volume / other.volume
        colour = f"{t.colour} " if t.colour and len(peers) < len(same) else ""
        if ratio > 1.6:
            return f"big {colour}{t.noun}"
        if ratio < 1 / 1.6:
            return f"small {colour}{t.noun}"
        return None
    if mode == "place":
        on = [s for s in same if s.support == t.support]
        if len(on) == 1 and t.support != "other":
            where = "table" if t.support == "table" else t.support.split(" level ")[0]
            return f"{t.noun} on the {where}"
        tables = [s for s in same if s.support == t.support]
        ys = sorted(((s.xy[1], s) for s in tables), key=lambda v: -v[0])
        if len(ys) >= 2 and ys[0][1] is t and ys[0][0] - ys[1][0] > 0.04:
            return f"leftmost {t.noun}"
        if len(ys) >= 2 and ys[-1][1] is t and ys[-2][0] - ys[-1][0] > 0.04:
            return f"rightmost {t.noun}"
        for r in scene:
            rn = refer(r, scene, "name") if r.noun != t.noun else None
            if rn is None:
                continue
            d = sorted((float(np.linalg.norm(s.xy - r.xy)), id(s), s) for s in same)
            if d[0][2] is t and d[1][0] - d[0][0] > 0.05:
                return f"{t.noun} closest to the {rn}"
        return None
    if mode == "order":
        row = [s for s in same if s.support == t.support]
        if len(row) < 3:
            return None
        ys = sorted(row, key=lambda s: -s.xy[1])
        gaps = np.diff([-s.xy[1] for s in ys])
        if gaps.min() < 0.04:
            return None
        i = ys.index(t)
        if i == 1 and len(ys) == 3:
            return f"{t.noun} in the middle"
        ordinal = ("first", "second", "third", "fourth")
        if i < len(ordinal) and 0 < i:
            return f"{ordinal[i]} {t.noun} from the left"
        j = len(ys) - 1 - i
        if 0 < j < len(ordinal):
            return f"{ordinal[j]} {t.noun} from the right"
        return None
    raise ValueError(mode)


def simplest(t: Thing, scene: list[Thing]) -> tuple[str, str] | None:
    for mode in ("name", "colour", "size", "place"):
        phrase = refer(t, scene, mode)
        if phrase:
            return phrase, mode
    return None


