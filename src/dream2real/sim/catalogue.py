"""The asset catalogue: what each generated shape kind *is*, for scene and instruction generators.

``sim/assets.py`` (and ``sim/household.py``) say how to build a kind's mesh; this module says
what a person would call it, which colours and sizes it plausibly comes in, and what can be
done with it (picked up, filled, stood on, turned upside down). The open benchmark's scene
generator samples objects from here, its instruction generator words goals from here, and the
``oracle`` labeller's names come from the descriptions written from here.

Conventions (used everywhere): every generator builds its kind *upright* with the local z
axis up (base to top); a handle, when there is one, points along local +x; an opening, when
there is one, faces local +z.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

# Named colours (sRGB in [0, 1]); sampled colours are jittered a little around these.
COLOURS: dict[str, tuple[float, float, float]] = {
    "red": (0.80, 0.10, 0.10), "green": (0.15, 0.60, 0.20), "blue": (0.12, 0.28, 0.80),
    "yellow": (0.92, 0.80, 0.12), "orange": (0.95, 0.50, 0.08), "purple": (0.50, 0.20, 0.65),
    "pink": (0.95, 0.55, 0.70), "white": (0.93, 0.93, 0.92), "black": (0.10, 0.10, 0.11),
    "grey": (0.55, 0.55, 0.57), "brown": (0.50, 0.32, 0.16), "teal": (0.10, 0.55, 0.55),
}

ROLES = frozenset({"movable", "container", "surface", "furniture", "ball"})
ROTATIONS = frozenset({"upright", "upside_down", "on_side", "flat", "handle", "opening"})


def jitter(rng: np.random.Generator, colour: str, amount: float = 0.05) -> list[float]:
    """The named colour, jittered (so two 'red' objects are not identical), as a JSON-able list."""
    base = np.asarray(COLOURS[colour], float)
    return [round(float(c), 3) for c in np.clip(base + rng.uniform(-amount, amount, 3), 0.0, 1.0)]


def scale(rng: np.random.Generator, lo: float, hi: float) -> float:
    return round(float(rng.uniform(lo, hi)), 4)


SampleFn = Callable[[np.random.Generator, str], dict[str, Any]]  # (rng, colour name) -> shape spec with "type"
# shape spec -> ("round", (inner radius,)) or ("rect", (inner half x, inner half y)) in the object's frame
InteriorFn = Callable[[dict[str, Any]], tuple[str, tuple[float, ...]]]
# shape spec -> [(height of a level's top surface above the object's base, (xmin, ymin, xmax, ymax) of the
# usable area in the object's frame)], bottom level first
LevelsFn = Callable[[dict[str, Any]], list[tuple[float, tuple[float, float, float, float]]]]


@dataclass(frozen=True)
class Kind:
    """One kind of object the generators can build, described for people and for generators."""

    type: str  # the shape type in sim.assets.GENERATORS
    noun: str  # what a person calls it ("mug")
    plural: str
    sample: SampleFn  # a random instance: sizes within plausible ranges, the given colour applied
    colours: tuple[str, ...]  # colour names it plausibly comes in (keys of COLOURS)
    roles: frozenset[str]  # subset of ROLES
    rotations: frozenset[str] = frozenset()  # goal orientations that mean something for it (subset of ROTATIONS)
    mass: float = 0.1  # kg, for dynamic bodies
    synonyms: tuple[str, ...] = ()  # other nouns people use for it ("cup" for a mug is *not* one: ambiguous)
    category: str = "household"  # food | kitchenware | container | toy | tool | stationery | furniture | household
    detail: str = ""  # appended to the description ("with a lid")
    interior: InteriorFn | None = None  # containers: the region "inside" means
    levels: LevelsFn | None = None  # furniture: the surfaces other objects stand on
    extra: dict[str, Any] = field(default_factory=dict)

    def description(self, colour: str) -> str:
        """'a red mug', 'a green jar with a lid': what the oracle labeller and the judge read."""
        words = [w for w in (colour, self.noun) if w and w != self.noun] + [self.noun]
        article = "an" if words[0][0] in "aeiou" else "a"
        text = f"{article} {' '.join(words)}"
        return f"{text} {self.detail}" if self.detail else text

    @property
    def movable(self) -> bool:
        return "movable" in self.roles

    @property
    def container(self) -> bool:
        return "container" in self.roles


KINDS: dict[str, Kind] = {}


def register_kind(kind: Kind) -> Kind:
    bad_roles, bad_rot = kind.roles - ROLES, kind.rotations - ROTATIONS
    if bad_roles or bad_rot or not kind.colours or any(c not in COLOURS for c in kind.colours):
        raise ValueError(f"kind {kind.type!r}: bad roles {bad_roles}, rotations {bad_rot} or colours {kind.colours}")
    KINDS[kind.type] = kind
    return kind


def kinds(role: str | None = None) -> list[Kind]:
    """Every catalogued kind (household kinds included), optionally only those with ``role``."""
    from dream2real.sim import household  # noqa: F401  (registers its kinds)

    return [k for k in KINDS.values() if role is None or role in k.roles]


def kind(type_name: str) -> Kind:
    kinds()
    return KINDS[type_name]


# ------------------------------------------------------------------ the original kinds
def _box_interior(s: dict[str, Any], default: list[float], wall: float) -> tuple[str, tuple[float, ...]]:
    ext, w = s.get("extents", default), float(s.get("wall", wall))
    return "rect", (float(ext[0]) / 2 - w, float(ext[1]) / 2 - w)


register_kind(Kind("mug", "mug", "mugs", lambda r, c: {
    "type": "mug", "radius": scale(r, 0.034, 0.045), "height": scale(r, 0.08, 0.1), "color": jitter(r, c)},
    ("red", "blue", "green", "yellow", "white", "teal", "black", "pink"), frozenset({"movable"}),
    frozenset({"upright", "upside_down", "on_side", "handle"}), 0.25, category="kitchenware"))
register_kind(Kind("can", "can", "cans", lambda r, c: {
    "type": "can", "radius": scale(r, 0.028, 0.034), "height": scale(r, 0.1, 0.125), "color": jitter(r, c)},
    ("red", "blue", "green", "yellow", "orange", "grey", "purple"), frozenset({"movable"}),
    frozenset({"upright", "upside_down", "on_side"}), 0.2, synonyms=("tin",), category="food"))
register_kind(Kind("bottle", "bottle", "bottles", lambda r, c: {
    "type": "bottle", "radius": scale(r, 0.025, 0.032), "height": scale(r, 0.14, 0.18), "color": jitter(r, c)},
    ("green", "blue", "brown", "white", "red"), frozenset({"movable"}),
    frozenset({"upright", "upside_down", "on_side"}), 0.3, category="kitchenware"))
register_kind(Kind("bowl", "bowl", "bowls", lambda r, c: {
    "type": "bowl", "radius": scale(r, 0.075, 0.1), "height": scale(r, 0.05, 0.07), "color": jitter(r, c)},
    ("blue", "red", "green", "yellow", "teal", "black"), frozenset({"container"}),
    frozenset({"upright", "upside_down", "opening"}), 0.4, category="kitchenware", detail="with a white rim",
    interior=lambda s: ("round", (float(s.get("radius", 0.09)) - float(s.get("thickness", 0.006)),))))
register_kind(Kind("metal_box", "metal box", "metal boxes", lambda r, c: {
    "type": "metal_box", "extents": [scale(r, 0.12, 0.16), scale(r, 0.12, 0.16), scale(r, 0.05, 0.07)]},
    ("grey",), frozenset({"container"}), frozenset({"upright"}), 0.5, synonyms=("tin box",), category="container",
    interior=lambda s: _box_interior(s, [0.14, 0.14, 0.06], 0.005)))
register_kind(Kind("basket", "basket", "baskets", lambda r, c: {
    "type": "basket", "extents": [scale(r, 0.18, 0.24), scale(r, 0.14, 0.18), scale(r, 0.07, 0.09)]},
    ("brown",), frozenset({"container"}), frozenset({"upright"}), 0.4, category="container", detail="made of wicker",
    interior=lambda s: _box_interior(s, [0.22, 0.16, 0.08], 0.008)))
register_kind(Kind("block", "toy brick", "toy bricks", lambda r, c: {
    "type": "block", "extents": [scale(r, 0.05, 0.07), scale(r, 0.03, 0.035), 0.02], "color": jitter(r, c)},
    ("red", "blue", "green", "yellow"), frozenset({"movable", "surface"}), frozenset({"flat", "on_side"}), 0.05,
    synonyms=("brick", "block"), category="toy"))
register_kind(Kind("sponge", "sponge", "sponges", lambda r, c: {
    "type": "sponge", "extents": [scale(r, 0.08, 0.11), scale(r, 0.055, 0.07), scale(r, 0.025, 0.035)]},
    ("yellow",), frozenset({"movable", "surface"}), frozenset({"flat", "on_side"}), 0.03, category="household"))
register_kind(Kind("apple", "apple", "apples", lambda r, c: {
    "type": "apple", "radius": scale(r, 0.035, 0.043), "seed": int(r.integers(100))},
    ("red",), frozenset({"movable"}), frozenset(), 0.15, category="food"))
register_kind(Kind("orange", "orange", "oranges", lambda r, c: {
    "type": "orange", "radius": scale(r, 0.034, 0.041), "seed": int(r.integers(100))},
    ("orange",), frozenset({"movable"}), frozenset(), 0.15, category="food"))
register_kind(Kind("banana", "banana", "bananas", lambda r, c: {
    "type": "banana", "length": scale(r, 0.16, 0.2), "radius": scale(r, 0.016, 0.019)},
    ("yellow",), frozenset({"movable"}), frozenset(), 0.12, category="food"))
register_kind(Kind("cookie_box", "box of cookies", "boxes of cookies", lambda r, c: {
    "type": "cookie_box", "extents": [scale(r, 0.13, 0.16), scale(r, 0.09, 0.11), scale(r, 0.045, 0.055)],
    "seed": int(r.integers(100))},
    ("brown",), frozenset({"movable", "surface"}), frozenset({"flat", "on_side"}), 0.2, synonyms=("cookies",),
    category="food"))
register_kind(Kind("book", "book", "books", lambda r, c: {
    "type": "book", "extents": [scale(r, 0.025, 0.04), scale(r, 0.11, 0.15), scale(r, 0.16, 0.21)],
    "color": jitter(r, c)},
    ("red", "blue", "green", "black", "yellow"), frozenset({"movable", "surface"}), frozenset({"upright", "flat"}),
    0.3, category="stationery"))
register_kind(Kind("duck", "rubber duck", "rubber ducks", lambda r, c: {
    "type": "duck", "size": scale(r, 0.06, 0.08)},
    ("yellow",), frozenset({"movable"}), frozenset({"upright", "upside_down"}), 0.05, synonyms=("duck",),
    category="toy"))
register_kind(Kind("ball", "ball", "balls", lambda r, c: {
    "type": "ball", "radius": scale(r, 0.02, 0.03), "color": jitter(r, c)},
    ("red", "blue", "yellow", "green", "orange", "purple", "white", "black"), frozenset({"movable", "ball"}),
    frozenset(), 0.05, category="toy"))
register_kind(Kind("plant", "potted plant", "potted plants", lambda r, c: {
    "type": "plant", "pot_radius": scale(r, 0.035, 0.045), "pot_height": scale(r, 0.055, 0.07),
    "leaf_length": scale(r, 0.06, 0.08), "seed": int(r.integers(100))},
    ("green",), frozenset(), frozenset({"upright"}), 0.5, synonyms=("plant",), category="household"))
def _shelf_levels(s: dict[str, Any]) -> list[tuple[float, tuple[float, float, float, float]]]:
    d, w, t = float(s.get("depth", 0.2)), float(s.get("width", 0.6)), float(s.get("board", 0.02))
    hw = w / 2 - t  # between the side panels; the back panel takes t / 2 at +x
    return [(float(z) + t, (-d / 2, -hw, d / 2 - t / 2, hw)) for z in s.get("levels", [0.0, 0.22])]


def _sample_shelf(r: np.random.Generator, c: str) -> dict[str, Any]:
    n = int(r.integers(2, 4))
    gap = scale(r, 0.17, 0.22)
    return {"type": "shelf", "depth": scale(r, 0.18, 0.26), "width": scale(r, 0.4, 0.65), "board": 0.02,
            "levels": [round(i * gap, 4) for i in range(n)], "height": round(n * gap + 0.02, 4)}


register_kind(Kind("shelf", "shelf", "shelves", _sample_shelf, ("brown",), frozenset({"furniture"}), frozenset(),
                   5.0, category="furniture", levels=_shelf_levels))
