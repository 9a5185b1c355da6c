"""EVALUATION CODE: what a person would call each ground-truth object, and phrases that name it uniquely.

Ways of naming (each reported separately by the benchmark): by ``name`` (the noun, when it is the only
one), by ``colour``, by ``size`` (big / small among two alike), by ``place`` (on the shelf, the leftmost,
the one closest to another object) and by ``order`` (second from the left). Left and right are the
robot's (``dream2real.benchmark.frame``).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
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


def _first(options: Sequence[str]) -> str:
    return options[0]


def refer(t: Thing, scene: list[Thing], mode: str, choose: Callable[[Sequence[str]], str] = _first) -> str | None:
    """A phrase that names ``t`` uniquely in the scene in the given way, or None when that way cannot.

    ``choose`` picks one of the equivalent wordings (the generator draws one at random; the default is the first).
    """
    same = [s for s in scene if s.noun == t.noun and not s.furniture]
    n = t.noun
    if mode == "name":
        return n if len(same) == 1 else None
    if len(same) < 2:
        return None
    if mode == "colour":
        if t.colour and sum(s.colour == t.colour for s in same) == 1:
            return choose([f"{t.colour} {n}", f"{n} that is {t.colour}"])
        return None
    if mode == "size":
        peers = [s for s in same if s.colour == t.colour]
        if len(peers) != 2:
            return None
        other = peers[0] if peers[1] is t else peers[1]
        ratio = t.volume / other.volume
        c = f"{t.colour} " if t.colour and len(peers) < len(same) else ""
        if ratio > 1.6:
            return choose([f"big {c}{n}", f"bigger {c}{n}", f"large {c}{n}"])
        if ratio < 1 / 1.6:
            return choose([f"small {c}{n}", f"smaller {c}{n}", f"little {c}{n}"])
        return None
    if mode == "place":
        on = [s for s in same if s.support == t.support]
        if len(on) == 1 and t.support != "other":
            where = "table" if t.support == "table" else t.support.split(" level ")[0]
            return choose([f"{n} on the {where}", f"{n} that is on the {where}"])
        ys = sorted(((s.xy[1], s) for s in same), key=lambda v: -v[0])  # left (+y) first, among all of them
        if ys[0][1] is t and ys[0][0] - ys[1][0] > 0.04:
            return choose([f"leftmost {n}", f"{n} furthest to the left", f"{n} on the far left"])
        if ys[-1][1] is t and ys[-2][0] - ys[-1][0] > 0.04:
            return choose([f"rightmost {n}", f"{n} furthest to the right", f"{n} on the far right"])
        for r in scene:
            rn = refer(r, scene, "name") if r.noun != n else None
            if rn is None:
                continue
            d = sorted((float(np.linalg.norm(s.xy - r.xy)), id(s), s) for s in same)
            if d[0][2] is t and d[1][0] - d[0][0] > 0.05:
                return choose([f"{n} closest to the {rn}", f"{n} nearest the {rn}", f"{n} nearest to the {rn}"])
        return None
    if mode == "order":
        if len(same) < 3:
            return None
        ys = sorted(same, key=lambda s: -s.xy[1])
        if np.diff([-s.xy[1] for s in ys]).min() < 0.04:
            return None
        i = ys.index(t)
        if i == 1 and len(ys) == 3:
            return choose([f"{n} in the middle", f"middle {n}"])
        ordinal = ("first", "second", "third", "fourth")
        if 0 < i < len(ordinal):
            return choose([f"{ordinal[i]} {n} from the left", f"{n} {ordinal[i]} from the left"])
        j = len(ys) - 1 - i
        if 0 < j < len(ordinal):
            return choose([f"{ordinal[j]} {n} from the right", f"{n} {ordinal[j]} from the right"])
        return None
    raise ValueError(mode)


def simplest(t: Thing, scene: list[Thing], choose: Callable[[Sequence[str]], str] = _first) -> tuple[str, str] | None:
    for mode in ("name", "colour", "size", "place"):
        phrase = refer(t, scene, mode, choose)
        if phrase:
            return phrase, mode
    return None


