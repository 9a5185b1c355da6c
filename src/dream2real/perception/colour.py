"""Colour words for perceived objects, measured under the scene's light.

A white balance from the scene's brightest near-neutral surfaces, a scene-relative level for "white", then a
hue bin per point (neutral points are white, grey or black; pink is a pale purplish red, brown a dark,
duller orange or red). Used by the weight-free descriptions (perception/describe.py) and the ``basic``
labeller.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from dream2real.perception.model import ObjectModel

# hue bins (degrees) for colour words, and the named colours' order of preference in a name
_HUES = [(15, "red"), (40, "orange"), (70, "yellow"), (160, "green"), (200, "teal"), (255, "blue"),
         (300, "purple"), (335, "pink"), (360, "red")]  # purple up to magenta (300), where red outweighs blue
COLOUR_SHARE = 0.2  # a hue covering at least this share of an object's points is said
NEUTRAL_SHARE = 0.3  # a neutral colour needs more (shadows and highlights are neutral too)
NEUTRALS = frozenset({"white", "grey", "black"})
SHADED_WHITE_SHARE = 0.7  # an object at least this neutral can be a white one partly in shade ...
SHADED_WHITE_LIT = 1.1  # ... when its brightest tenth is this much above the scene's white level


def colour_words(rgb: np.ndarray, white: float = 0.75) -> np.ndarray:
    """(N,) colour word per (N, 3) colour in [0, 1] (white-balanced); a neutral colour at least ``white`` bright
    is white (the scene's light sets it: see :func:`white_level`)."""
    c = np.asarray(rgb, np.float64).reshape(-1, 3)
    mx, mn = c.max(1), c.min(1)
    sat = (mx - mn) / np.maximum(mx, 1e-6)
    r, g, b = c[:, 0], c[:, 1], c[:, 2]
    d = np.maximum(mx - mn, 1e-6)
    hue = np.where(mx == r, (g - b) / d % 6, np.where(mx == g, (b - r) / d + 2, (r - g) / d + 4)) * 60.0
    names = np.full(len(c), "grey", dtype=object)
    chroma = (sat > 0.18) & (mx > 0.15)
    for lim, name in reversed(_HUES):
        names[chroma & (hue < lim)] = name
    # pink is a pale purplish red or magenta (a pale orange-red is the highlight on a red, which stays red);
    # brown a dark, duller orange or red (a red or an orange in shadow keeps its hue and saturation, so only
    # the dull ones are brown: the colour-naming systems' brown spans red to orange)
    pink = chroma & (hue >= 290) & (sat < 0.55) & (mx >= 0.45)
    names[pink] = "pink"
    reddish = (hue >= 345) | (hue < 15)
    dull = np.where(reddish, sat < 0.7, sat < 0.8)
    names[chroma & ~pink & (reddish | (hue < 45)) & (mx < 0.65) & dull] = "brown"
    names[~chroma & (mx >= white)] = "white"
    names[~chroma & (mx < 0.15)] = "black"
    return names.astype(str)


def white_balance(colours: np.ndarray, surfaces: list[np.ndarray] | None = None) -> np.ndarray:
    """(3,) per-channel gains that make the scene's brightest near-neutral surfaces neutral.

    A white-patch estimate over pixels that are close to grey (a bright red object is no measure of the light),
    refined: each round corrects by the light found and looks again, with a tighter idea of "close to grey",
    so a strongly tinted light is found too. Gains are bounded; a scene with nothing neutral keeps its colours.

    ``surfaces``: the same colours by surface (the support, each object). A surface whose own near-neutral
    pixels are clearly tinted is then left out: a pale pink box's faces pass for near grey and are the
    brightest in the scene, and taken for the light they turn a white cup and yellow balls green. A coloured
    light tints every surface, so it is still found on the others.
    """
    c = np.asarray(colours, np.float64).reshape(-1, 3)
    gains = np.ones(3)
    if len(c) < 100:
        return gains
    if surfaces is not None:
        kept = [s for s in surfaces if _surface_tint(s) < SURFACE_TINT_MAX]
        if kept and sum(len(s) for s in kept) >= 100:
            c = np.concatenate([np.asarray(s, np.float64).reshape(-1, 3) for s in kept])
    for limit in (0.35, 0.2, 0.12):
        cc = np.clip(c * gains, 0.0, 1.0)
        mx = cc.max(1)
        near = (mx - cc.min(1)) / np.maximum(mx, 1e-6) < limit
        if near.sum() < 50:
            break
        bright = near & (mx >= np.quantile(mx[near], 0.9))
        light = np.median(c[bright], axis=0)
        gains = np.clip(light.mean() / np.maximum(light, 1e-6), 0.7, 1.4)
    return gains


SURFACE_TINT_MAX = 0.25  # a surface whose brightest near-grey pixels are tinted more is coloured, not lit


def _surface_tint(colours: np.ndarray, limit: float = 0.35, min_pixels: int = 30) -> float:
    """Saturation of a surface's brightest near-neutral pixels (their median; 0: none to judge by)."""
    c = np.asarray(colours, np.float64).reshape(-1, 3)
    mx = c.max(1)
    near = (mx - c.min(1)) / np.maximum(mx, 1e-6) < limit
    if near.sum() < min_pixels:
        return 0.0
    light = np.median(c[near & (mx >= np.quantile(mx[near], 0.9))], axis=0)
    return float((light.max() - light.min()) / max(float(light.max()), 1e-6))


def white_level(colours: np.ndarray, gains: np.ndarray) -> float:
    """How bright a white surface looks in this scene: 0.8 of its brightest neutral surfaces' level, within
    [0.5, 0.75] (so under dim light a white mug is still white, and a scene with nothing white keeps its greys)."""
    c = np.clip(np.asarray(colours, np.float64).reshape(-1, 3) * gains, 0.0, 1.0)
    mx = c.max(1)
    near = (mx - c.min(1)) / np.maximum(mx, 1e-6) < 0.1
    if near.sum() < 50:
        return 0.75
    return float(np.clip(0.8 * np.quantile(mx[near], 0.95), 0.5, 0.75))


def object_colours(obj: ObjectModel, gains: np.ndarray, white: float = 0.75) -> list[str]:
    """Colour words covering a fair share of the object's points, most common first: a hue at least
    COLOUR_SHARE, a neutral (white, grey, black: also shadows, highlights, a rim's edge) at least NEUTRAL_SHARE."""
    if not len(obj.colors):
        return []
    c = np.clip(np.asarray(obj.colors, np.float64) * gains, 0.0, 1.0)
    words = colour_words(c, white)
    # a white object's faces turned from the light read grey: an object mostly neutral whose lit tenth is as
    # bright as the scene's whites is white throughout (a grey one's lit faces stay below them)
    neutral = (words == "grey") | (words == "white")
    if neutral.sum() >= 20 and neutral.mean() >= SHADED_WHITE_SHARE:
        if np.quantile(c.max(1)[neutral], 0.9) >= SHADED_WHITE_LIT * white:
            words = np.where(words == "grey", "white", words)
    vals, counts = np.unique(words, return_counts=True)
    order = np.argsort(-counts, kind="stable")
    share = counts[order] / counts.sum()
    out = [str(vals[i]) for i, s in zip(order, share, strict=True)
           if s >= (NEUTRAL_SHARE if vals[i] in NEUTRALS else COLOUR_SHARE)]
    return out or [str(vals[order[0]])]
