"""Everyday object nouns grounded without weights: which measured shapes, colours and sizes can fit them.

When perception names objects by what it measured ("a small red round object", see
perception/describe.py) rather than by what they are, "put the apple in the bowl" still has to find the
apple. This lexicon says, for common household nouns, which shape classes an instance can be measured
as (with how well each fits: an apple is round, sometimes measured as a cylinder), the colours it is
typically seen in (none listed: any colour) and its typical size: the range of its largest extent and, where
the noun's proportions tell it from things of the same shape, of its middle and smallest extents (a book is
thin, a tissue box is not) and of its elongation, largest over middle extent (a pear or a lemon is longer than
wide, an apple is not). The extents are the object's own, along its principal axes, so they do not depend on
how it lies. It is general knowledge about household things (the sizes in which they are sold and made),
written for any scene, not read from a benchmark's catalogue.

``fit(noun, shape, colours, size)`` is in [0, 1]: shape weight x colour factor x size factor.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

# shape profiles: measured shape class -> how well an instance measured so fits the noun
_ROUND = {"round": 1.0, "object": 0.5, "cylinder": 0.45}
_ROUND_FRUIT = {"round": 1.0, "object": 0.6, "cylinder": 0.5, "necked": 0.3}
_ELONG_FRUIT = {"long": 1.0, "curved": 0.9, "object": 0.5, "cylinder": 0.4}
_CURVED = {"curved": 1.0, "long": 0.7, "object": 0.45}
_CYL = {"cylinder": 1.0, "necked": 0.6, "cup": 0.45, "round": 0.3, "object": 0.35}
_BOTTLE = {"necked": 1.0, "cylinder": 0.8, "long": 0.7, "object": 0.35}
_JAR = {"cylinder": 1.0, "necked": 0.7, "cup": 0.4, "round": 0.3, "object": 0.35}
_BOX = {"box": 1.0, "flat": 0.6, "open box": 0.35, "object": 0.4}
_FLAT_BOX = {"flat": 1.0, "box": 0.9, "object": 0.35}
_PLATE = {"disc": 1.0, "flat": 0.9, "bowl": 0.7, "open box": 0.4}
_BOWL = {"bowl": 1.0, "cup": 0.5, "open box": 0.5, "disc": 0.4, "flat": 0.3}
_CUP = {"cup": 1.0, "mug": 0.8, "cylinder": 0.6, "bowl": 0.4, "open box": 0.3}
_MUG = {"mug": 1.0, "cup": 0.75, "cylinder": 0.5, "object": 0.4}
_GLASS = {"cup": 1.0, "cylinder": 0.8, "mug": 0.5, "necked": 0.4}
_OPEN_BOX = {"open box": 1.0, "bowl": 0.5, "box": 0.5, "flat": 0.4}
_TRAY = {"flat": 1.0, "open box": 1.0, "disc": 0.6, "box": 0.5}
_LONG = {"long": 1.0, "curved": 0.7, "flat": 0.45, "object": 0.35}
# a handle thicker than the shaft or bristles it holds: measured lying, a round body with a narrower end
_LONG_TOOL = {**_LONG, "necked": 0.85}
_IRREGULAR = {"object": 1.0, "round": 0.5, "box": 0.45, "cylinder": 0.35, "long": 0.3, "curved": 0.3}
_ANY = {s: 1.0 for s in ("round", "cylinder", "necked", "box", "flat", "disc", "long", "curved", "bowl", "cup",
                          "mug", "open box", "object")}
_CONTAINER = {"bowl": 1.0, "cup": 1.0, "mug": 1.0, "open box": 1.0, "box": 0.4, "cylinder": 0.35}
_FRUIT = {"round": 1.0, "curved": 1.0, "long": 0.7, "object": 0.7, "cylinder": 0.5}

ANY_COLOUR: tuple[str, ...] = ()


Range = tuple[float, float]


@dataclass(frozen=True)
class Noun:
    shapes: dict[str, float]
    colours: tuple[str, ...]  # typical colour words; empty: any
    extent: Range  # plausible largest extent (metres)
    width: Range | None = None  # middle extent (metres); None: not told by the noun
    thickness: Range | None = None  # smallest extent (metres)
    elongation: Range | None = None  # largest over middle extent


def _n(shapes: dict[str, float], colours: tuple[str, ...], lo: float, hi: float, *, w: Range | None = None,
       t: Range | None = None, el: Range | None = None) -> Noun:
    return Noun(shapes, colours, (lo, hi), w, t, el)


# noun (singular; several words for compounds) -> what can fit it
NOUNS: dict[str, Noun] = {
    # fruit and vegetables
    # round fruit about as long as wide (a lemon, a pear, an egg longer), in market sizes
    # an apple is sold from about 6.5 cm across (the grading standards' least size); a tomato is mostly smaller
    "apple": _n(_ROUND_FRUIT, ("red", "green", "yellow"), 0.05, 0.11, w=(0.065, 0.1), t=(0.065, 0.1),
                el=(1.0, 1.25)),
    "orange": _n(_ROUND_FRUIT, ("orange",), 0.05, 0.11, w=(0.055, 0.1), t=(0.05, 0.1), el=(1.0, 1.2)),
    "tangerine": _n(_ROUND_FRUIT, ("orange",), 0.04, 0.09, w=(0.04, 0.08), t=(0.035, 0.075), el=(1.0, 1.25)),
    "lemon": _n(_ROUND_FRUIT, ("yellow",), 0.04, 0.1, w=(0.045, 0.07), t=(0.045, 0.07), el=(1.15, 1.6)),
    "lime": _n(_ROUND_FRUIT, ("green",), 0.03, 0.08, w=(0.035, 0.065), t=(0.035, 0.065), el=(1.0, 1.35)),
    "peach": _n(_ROUND_FRUIT, ("orange", "pink", "red", "yellow"), 0.05, 0.1,
                w=(0.05, 0.09), t=(0.045, 0.09), el=(1.0, 1.25)),
    "plum": _n(_ROUND_FRUIT, ("purple", "red"), 0.03, 0.07, w=(0.03, 0.065), t=(0.03, 0.065), el=(1.0, 1.35)),
    "tomato": _n(_ROUND_FRUIT, ("red", "orange"), 0.03, 0.1, w=(0.035, 0.075), t=(0.03, 0.07), el=(1.0, 1.3)),
    "onion": _n(_ROUND_FRUIT, ("brown", "white", "purple", "yellow"), 0.04, 0.11),
    "potato": _n({**_ROUND_FRUIT, "object": 0.8}, ("brown", "yellow"), 0.05, 0.14),
    "egg": _n(_ROUND_FRUIT, ("white", "brown"), 0.04, 0.07, w=(0.035, 0.05), t=(0.035, 0.05), el=(1.15, 1.5)),
    "kiwi": _n(_ROUND_FRUIT, ("brown", "green"), 0.04, 0.08, w=(0.035, 0.06), t=(0.035, 0.06), el=(1.15, 1.6)),
    "pear": _n({**_ROUND_FRUIT, "necked": 0.8, "object": 0.8}, ("green", "yellow", "brown"), 0.06, 0.13,
               w=(0.05, 0.09), t=(0.05, 0.09), el=(1.25, 2.0)),
    "mango": _n(_ROUND_FRUIT, ("orange", "yellow", "green", "red"), 0.08, 0.16,
                w=(0.06, 0.1), t=(0.05, 0.09), el=(1.2, 1.8)),
    "avocado": _n(_ROUND_FRUIT, ("green", "black"), 0.06, 0.13, w=(0.05, 0.09), t=(0.05, 0.09), el=(1.2, 1.8)),
    "melon": _n(_ROUND_FRUIT, ("green", "yellow"), 0.12, 0.3),
    "banana": _n({"curved": 1.0, "long": 0.8, "object": 0.45}, ("yellow", "green", "brown"), 0.1, 0.25),
    "carrot": _n(_ELONG_FRUIT, ("orange",), 0.08, 0.25, w=(0.015, 0.045), t=(0.015, 0.045)),
    "cucumber": _n(_ELONG_FRUIT, ("green",), 0.1, 0.3, w=(0.03, 0.065), t=(0.03, 0.065)),
    "zucchini": _n(_ELONG_FRUIT, ("green", "yellow"), 0.1, 0.3, w=(0.03, 0.07), t=(0.03, 0.07)),
    "eggplant": _n(_ELONG_FRUIT, ("purple", "black"), 0.1, 0.25),
    "corn": _n(_ELONG_FRUIT, ("yellow", "green"), 0.1, 0.25, w=(0.035, 0.07), t=(0.035, 0.07)),
    "pepper": _n(_ROUND_FRUIT, ("red", "green", "yellow", "orange"), 0.05, 0.12),
    "fruit": _n(_FRUIT, ANY_COLOUR, 0.03, 0.3),
    "vegetable": _n(_FRUIT, ANY_COLOUR, 0.03, 0.3),
    # drinks and groceries
    # a drink can is 12 cm by 6.6, a food can 10-11 by 7.5, a tuna can 4 by 8.5
    "can": _n(_CYL, ANY_COLOUR, 0.05, 0.2, t=(0.04, 0.12)),
    "soda can": _n(_CYL, ANY_COLOUR, 0.08, 0.16, w=(0.05, 0.075), t=(0.05, 0.075)),
    "tin": _n({**_CYL, "box": 0.6}, ANY_COLOUR, 0.05, 0.2),
    "bottle": _n(_BOTTLE, ANY_COLOUR, 0.1, 0.4, w=(0.04, 0.12), t=(0.04, 0.12), el=(1.6, 6.0)),
    "water bottle": _n(_BOTTLE, ANY_COLOUR, 0.12, 0.35, w=(0.05, 0.1), t=(0.05, 0.1), el=(2.0, 5.0)),
    "jar": _n(_JAR, ANY_COLOUR, 0.05, 0.25, w=(0.05, 0.14), t=(0.05, 0.14)),
    "carton": _n(_BOX, ANY_COLOUR, 0.08, 0.3, w=(0.06, 0.12), t=(0.05, 0.1)),
    "box": _n({**_BOX, "open box": 0.8}, ANY_COLOUR, 0.03, 0.6),
    "cereal box": _n(_BOX, ANY_COLOUR, 0.15, 0.4, w=(0.14, 0.26), t=(0.04, 0.1)),
    "cracker box": _n(_BOX, ANY_COLOUR, 0.1, 0.3, w=(0.1, 0.22), t=(0.03, 0.09)),
    # a tissue box is a cube of about 12 cm, or 22-26 by 11-13 by 8-10 cm; a book is seldom 7 cm thick
    "tissue box": _n(_BOX, ANY_COLOUR, 0.1, 0.3, w=(0.09, 0.15), t=(0.07, 0.15)),
    "shoe box": _n(_BOX, ANY_COLOUR, 0.2, 0.45, w=(0.14, 0.25), t=(0.08, 0.15)),
    "cookie": _n(_BOX, ANY_COLOUR, 0.1, 0.3),  # on a table: a packet or a box of them
    "cookie box": _n(_BOX, ANY_COLOUR, 0.1, 0.3),
    "chip": _n({**_BOX, "object": 0.7}, ANY_COLOUR, 0.1, 0.35),
    # a tin or cash box is about 5 cm deep or more; a tray, as wide, is 2-4 cm
    "metal box": _n({**_OPEN_BOX, "box": 1.0}, ("grey", "white", "black"), 0.08, 0.4, t=(0.045, 0.3)),
    "lunch box": _n({**_BOX, "open box": 0.9}, ANY_COLOUR, 0.12, 0.3, w=(0.1, 0.22), t=(0.04, 0.12)),
    # kitchenware
    "bowl": _n(_BOWL, ANY_COLOUR, 0.08, 0.35),
    "plate": _n(_PLATE, ANY_COLOUR, 0.12, 0.35, w=(0.12, 0.35), t=(0.01, 0.045), el=(1.0, 1.3)),
    "dish": _n({**_PLATE, "bowl": 0.9}, ANY_COLOUR, 0.1, 0.4),
    "saucer": _n(_PLATE, ANY_COLOUR, 0.1, 0.2, w=(0.1, 0.2), t=(0.01, 0.035), el=(1.0, 1.3)),
    # a cup is about as tall as wide or lower; a drinking glass mostly taller (a tumbler 1.5-2 times its width)
    "cup": _n(_CUP, ANY_COLOUR, 0.05, 0.14, w=(0.05, 0.11), t=(0.05, 0.11), el=(1.0, 1.6)),
    # a mug's body is 8-9 cm across and about as tall; its handle adds 3-4 cm one way
    "mug": _n(_MUG, ANY_COLOUR, 0.07, 0.16, w=(0.07, 0.13), t=(0.065, 0.12), el=(1.0, 1.6)),
    "glass": _n(_GLASS, ANY_COLOUR, 0.05, 0.2, w=(0.05, 0.1), t=(0.05, 0.1), el=(1.5, 3.0)),
    "tumbler": _n(_GLASS, ANY_COLOUR, 0.05, 0.16, w=(0.05, 0.1), t=(0.05, 0.1)),
    "pot": _n({**_CUP, "bowl": 0.8, "cylinder": 0.7}, ANY_COLOUR, 0.12, 0.4),
    "pan": _n({**_PLATE, "bowl": 0.8, "long": 0.6}, ANY_COLOUR, 0.15, 0.5),
    "kettle": _n({**_IRREGULAR, "cylinder": 0.7, "mug": 0.6}, ANY_COLOUR, 0.15, 0.35),
    "teapot": _n({**_IRREGULAR, "round": 0.7, "mug": 0.6}, ANY_COLOUR, 0.12, 0.3),
    "vase": _n({**_BOTTLE, "cup": 0.7}, ANY_COLOUR, 0.1, 0.45),
    # cutlery: a spoon's bowl is 3-5 cm wide, a knife's blade 1-3 cm, all a few millimetres thick
    "fork": _n(_LONG, ("grey", "white", "black"), 0.12, 0.25, w=(0.015, 0.035), t=(0.002, 0.025)),
    "spoon": _n(_LONG, ("grey", "white", "black"), 0.1, 0.25, w=(0.025, 0.06), t=(0.003, 0.025)),
    "knife": _n(_LONG, ("grey", "white", "black"), 0.12, 0.35, w=(0.01, 0.03), t=(0.002, 0.02)),
    "spatula": _n(_LONG, ANY_COLOUR, 0.2, 0.4),
    "ladle": _n(_LONG, ANY_COLOUR, 0.2, 0.4),
    "chopstick": _n(_LONG, ANY_COLOUR, 0.18, 0.3, w=(0.004, 0.015), t=(0.004, 0.015)),
    "cutting board": _n(_TRAY, ("brown", "white"), 0.2, 0.5, w=(0.15, 0.35), t=(0.008, 0.05)),
    "tray": _n(_TRAY, ANY_COLOUR, 0.2, 0.6, w=(0.15, 0.45), t=(0.01, 0.07)),
    "sponge": _n({**_BOX, "flat": 0.9}, ("yellow", "green", "blue", "pink"), 0.06, 0.16,
                 w=(0.05, 0.1), t=(0.015, 0.05)),
    # containers
    "basket": _n({**_OPEN_BOX, "bowl": 0.8}, ("brown", "white", "black"), 0.15, 0.6),  # many are round
    "crate": _n(_OPEN_BOX, ANY_COLOUR, 0.2, 0.6),
    "bin": _n({**_OPEN_BOX, "cup": 0.8}, ANY_COLOUR, 0.15, 0.6),
    "bucket": _n({**_CUP, "bowl": 0.6}, ANY_COLOUR, 0.15, 0.4),
    "container": _n(_CONTAINER, ANY_COLOUR, 0.05, 0.6),
    "tub": _n({**_CONTAINER, "cylinder": 0.6}, ANY_COLOUR, 0.08, 0.4),
    # stationery and household
    # a book's page is seldom square: mostly 1.3-1.6 times as tall as wide (A5, a paperback, a letter-size
    # binder); 1.15-2 is allowed
    "book": _n(_FLAT_BOX, ANY_COLOUR, 0.12, 0.35, w=(0.1, 0.25), t=(0.008, 0.07), el=(1.15, 2.0)),
    "notebook": _n(_FLAT_BOX, ANY_COLOUR, 0.12, 0.35, w=(0.09, 0.23), t=(0.003, 0.04)),
    "magazine": _n({"flat": 1.0, "box": 0.6}, ANY_COLOUR, 0.18, 0.35, w=(0.13, 0.25), t=(0.002, 0.02)),
    "pen": _n(_LONG, ANY_COLOUR, 0.1, 0.18, w=(0.007, 0.02), t=(0.007, 0.02)),
    "pencil": _n(_LONG, ANY_COLOUR, 0.08, 0.2, w=(0.006, 0.012), t=(0.006, 0.012)),
    "marker": _n(_LONG, ANY_COLOUR, 0.1, 0.16, w=(0.01, 0.03), t=(0.01, 0.03)),
    "ruler": _n({"long": 1.0, "flat": 0.8}, ANY_COLOUR, 0.15, 0.35, w=(0.02, 0.05), t=(0.001, 0.01)),
    "scissors": _n({**_LONG, "flat": 0.8, "object": 0.6}, ANY_COLOUR, 0.1, 0.25),
    "stapler": _n({**_IRREGULAR, "box": 0.7, "long": 0.6}, ANY_COLOUR, 0.1, 0.2),
    "tape": _n({"cylinder": 1.0, "disc": 0.8, "cup": 0.6, "object": 0.4}, ANY_COLOUR, 0.04, 0.15),
    "phone": _n({"flat": 1.0, "box": 0.8}, ("black", "white", "grey"), 0.1, 0.18, w=(0.06, 0.085), t=(0.006, 0.02)),
    "remote": _n({"long": 1.0, "flat": 0.8, "box": 0.7}, ("black", "grey", "white"), 0.1, 0.25,
                 w=(0.03, 0.065), t=(0.012, 0.035)),
    "wallet": _n({"flat": 1.0, "box": 0.8}, ("black", "brown"), 0.08, 0.2, w=(0.07, 0.12), t=(0.005, 0.03)),
    "key": _n({**_IRREGULAR, "flat": 0.8, "long": 0.6}, ("grey", "yellow"), 0.03, 0.12),
    "candle": _n(_CYL, ("white", "red", "yellow"), 0.05, 0.3),
    "soap": _n(_BOX, ("white", "pink", "green", "yellow", "blue"), 0.05, 0.12, w=(0.04, 0.07), t=(0.015, 0.045)),
    "toothbrush": _n(_LONG, ANY_COLOUR, 0.15, 0.22, w=(0.01, 0.03), t=(0.01, 0.03)),
    "toothpaste": _n({**_LONG, "box": 0.6}, ANY_COLOUR, 0.12, 0.25),
    "towel": _n({"flat": 1.0, "object": 0.7, "box": 0.5}, ANY_COLOUR, 0.15, 0.6),
    "cloth": _n({"flat": 1.0, "object": 0.7}, ANY_COLOUR, 0.1, 0.6),
    # foliage seen from around is a round, bumpy mass; its pot a cylinder or a cup
    "potted plant": _n({**_IRREGULAR, "round": 0.85, "cup": 0.6, "cylinder": 0.7}, ("green", "brown"), 0.1, 0.6),
    "plant": _n({**_IRREGULAR, "round": 0.85, "cup": 0.6, "cylinder": 0.7}, ("green", "brown"), 0.1, 0.6),
    "lamp": _n(_IRREGULAR, ANY_COLOUR, 0.15, 0.6),
    "laptop": _n({"flat": 1.0, "box": 0.8}, ("grey", "black", "white"), 0.25, 0.45, w=(0.18, 0.3), t=(0.01, 0.04)),
    "mouse": _n({**_IRREGULAR, "round": 0.7, "box": 0.6}, ("black", "grey", "white"), 0.08, 0.14,
                w=(0.05, 0.075), t=(0.025, 0.05)),
    "keyboard": _n({"flat": 1.0, "box": 0.7, "long": 0.7}, ("black", "grey", "white"), 0.25, 0.5,
                   w=(0.1, 0.2), t=(0.01, 0.05)),
    "battery": _n(_CYL, ANY_COLOUR, 0.03, 0.08, w=(0.008, 0.035), t=(0.008, 0.035)),
    # tools
    # lying, its head widens it: as often measured flat as long
    "hammer": _n({**_LONG, "object": 0.6, "flat": 1.0}, ANY_COLOUR, 0.2, 0.4,
                 w=(0.07, 0.16), t=(0.02, 0.045)),
    "screwdriver": _n(_LONG_TOOL, ANY_COLOUR, 0.12, 0.3, w=(0.018, 0.045), t=(0.018, 0.045)),  # its handle
    "wrench": _n({**_LONG, "flat": 0.7}, ("grey", "black", "red", "blue"), 0.12, 0.35,
                 w=(0.015, 0.06), t=(0.004, 0.02)),
    "spanner": _n({**_LONG, "flat": 0.7}, ("grey", "black", "red", "blue"), 0.12, 0.35,
                  w=(0.015, 0.06), t=(0.004, 0.02)),
    "pliers": _n({**_LONG, "object": 0.6}, ANY_COLOUR, 0.12, 0.25),
    "drill": _n(_IRREGULAR, ANY_COLOUR, 0.15, 0.35),
    "brush": _n(_LONG_TOOL, ANY_COLOUR, 0.1, 0.35),
    "tool": _n({**_LONG, "object": 0.7}, ANY_COLOUR, 0.08, 0.45),
    # toys
    "ball": _n(_ROUND, ANY_COLOUR, 0.03, 0.3),
    "tennis ball": _n(_ROUND, ("yellow", "green"), 0.05, 0.08, w=(0.055, 0.075), t=(0.055, 0.075)),
    "toy": _n(_IRREGULAR, ANY_COLOUR, 0.02, 0.4),
    "toy car": _n({**_IRREGULAR, "box": 0.6, "long": 0.5}, ANY_COLOUR, 0.05, 0.25,
                  w=(0.025, 0.08), t=(0.02, 0.07), el=(1.5, 3.0)),
    "car": _n({**_IRREGULAR, "box": 0.6, "long": 0.5}, ANY_COLOUR, 0.05, 0.3,
              w=(0.025, 0.1), t=(0.02, 0.09), el=(1.5, 3.0)),
    "toy robot": _n(_IRREGULAR, ANY_COLOUR, 0.06, 0.35),
    "robot": _n(_IRREGULAR, ANY_COLOUR, 0.06, 0.4),
    # plush comes in every colour; a sitting bear seen from around is a round, bumpy mass, at most about
    # 1.8 times as long as wide (a toy car is longer)
    "teddy bear": _n({**_IRREGULAR, "round": 0.85}, ANY_COLOUR, 0.1, 0.45, el=(1.0, 1.8)),
    "bear": _n({**_IRREGULAR, "round": 0.85}, ("brown", "white", "yellow", "pink"), 0.1, 0.45, el=(1.0, 1.8)),
    "doll": _n(_IRREGULAR, ANY_COLOUR, 0.1, 0.45),
    "duck": _n({**_IRREGULAR, "round": 0.6}, ("yellow",), 0.04, 0.15, w=(0.05, 0.12), t=(0.05, 0.12), el=(1.0, 1.4)),
    "rubber duck": _n({**_IRREGULAR, "round": 0.6}, ("yellow",), 0.04, 0.15,
                      w=(0.05, 0.12), t=(0.05, 0.12), el=(1.0, 1.4)),
    "block": _n({**_BOX, "object": 0.5}, ANY_COLOUR, 0.02, 0.1),
    "brick": _n({**_BOX, "object": 0.5}, ANY_COLOUR, 0.02, 0.25),
    "toy brick": _n({**_BOX, "object": 0.5}, ANY_COLOUR, 0.02, 0.1, w=(0.015, 0.05), t=(0.01, 0.04)),
    "cube": _n(_BOX, ANY_COLOUR, 0.02, 0.2),
    "dice": _n(_BOX, ("white", "red", "black"), 0.01, 0.04, w=(0.01, 0.04), t=(0.01, 0.04), el=(1.0, 1.2)),
    "die": _n(_BOX, ("white", "red", "black"), 0.01, 0.04, w=(0.01, 0.04), t=(0.01, 0.04), el=(1.0, 1.2)),
    # generic
    "object": _n(_ANY, ANY_COLOUR, 0.0, 10.0),
    "thing": _n(_ANY, ANY_COLOUR, 0.0, 10.0),
    "item": _n(_ANY, ANY_COLOUR, 0.0, 10.0),
    "cylinder": _n({"cylinder": 1.0, "necked": 0.8, "cup": 0.5}, ANY_COLOUR, 0.0, 10.0),
    "disc": _n({"disc": 1.0, "flat": 0.7}, ANY_COLOUR, 0.0, 10.0),
}
SIZE_WIDTH = 0.35  # log-scale tolerance around a noun's size ranges
ROUND_SECTION = frozenset({"cylinder", "necked"})  # shape classes whose cross-section is a circle
# a single view sees about half a cylinder's depth; a section flatter than this is no circle, whatever the
# shape class says (a book measured as a cylinder), and keeps its measured thickness (perception's classifier
# holds a cylinder to the same ratio, perception/describe.py; not imported, so that grounding loads no scipy)
ROUND_SECTION_MIN = 0.4
SIZE_FLOOR = 0.3  # least size factor: a measured size can be far off (a part missed, two objects joined)
UNKNOWN_SHAPE = 0.6  # fit of any noun to an object whose shape class is "object"
OFF_COLOUR = 0.6  # factor for a colour the noun is not typically seen in


@lru_cache(maxsize=1)
def _keys() -> dict[tuple[str, ...], str]:
    """Lexicon keys in the grounder's canonical word form (singular, lower case)."""
    from dream2real.language.text import singular

    return {tuple(singular(w) for w in k.split()): k for k in NOUNS}


@lru_cache(maxsize=1)
def lexicon_words() -> frozenset[str]:
    """Every word of the lexicon's nouns (canonical form), for parsers that must know them as object words."""
    return frozenset(w for key in _keys() for w in key)


def lookup(words: list[str] | tuple[str, ...]) -> tuple[str, tuple[str, ...]] | None:
    """The lexicon noun a phrase's content words name, and the words it covers: the entry with the most words
    all said ("cereal box" before "box"); between entries of as many words, the one said last, since an
    English noun phrase ends in its head ("the orange jar" is a jar, "the apple box" a box). None when no noun
    of the lexicon is said."""
    said = {w: i for i, w in enumerate(words)}  # (a word said twice counts where it was said last)
    best: tuple[str, tuple[str, ...]] | None = None
    best_key = (0, -1)
    for key, noun in _keys().items():
        if all(w in said for w in key):
            rank = (len(key), max(said[w] for w in key))
            if rank > best_key:
                best, best_key = (noun, key), rank
    return best


def _band(value: float, rng: Range | None) -> float:
    """1 inside ``rng``, falling off with the log-ratio outside it (a measured size is never exact)."""
    if rng is None or value <= 0:
        return 1.0
    lo, hi = rng
    if lo <= value <= hi:
        return 1.0
    off = math.log(lo / value) if value < lo else math.log(value / hi)
    return math.exp(-(off / SIZE_WIDTH) ** 2)


def size_fit(noun: str, size: float | Sequence[float], shape: str = "") -> float:
    """How well measured extents fit the noun's typical size: ``size`` is the largest extent or the extents
    along the object's principal axes, largest first (metres); ``shape``: its measured shape class."""
    entry = NOUNS[noun]
    try:  # the extents (a tuple, a list or an array), or the largest alone
        ext = sorted((float(v) for v in size), reverse=True)  # type: ignore[union-attr]
    except TypeError:
        ext = [float(size)]  # type: ignore[arg-type]
    ext = ext or [0.0]  # nothing measured: any size
    if len(ext) >= 3 and shape in ROUND_SECTION and ext[2] >= ROUND_SECTION_MIN * ext[1]:
        ext[2] = ext[1]  # its cross-section is round: a smaller second diameter is a side no view saw
    z = _band(ext[0], entry.extent)
    if len(ext) >= 3 and ext[2] > 0:
        z *= _band(ext[1], entry.width) * _band(ext[2], entry.thickness)
        z *= _band(ext[0] / ext[1], entry.elongation)
    return max(SIZE_FLOOR, z)


def fit(noun: str, shape: str, colours: tuple[str, ...] | list[str], size: float | Sequence[float]) -> float:
    """How well an object measured as ``shape``, ``colours`` and ``size`` (its largest extent, or its three
    principal extents, metres) fits ``noun``."""
    entry = NOUNS[noun]
    # "object": perception could not tell its shape, so any noun may fit it, though less than one whose shape
    # was measured as the noun's
    s = max(entry.shapes.get(shape, 0.0), UNKNOWN_SHAPE if shape == "object" else 0.0)
    if s <= 0:
        return 0.0
    c = 1.0 if not entry.colours or any(col in entry.colours for col in colours) else OFF_COLOUR
    return s * c * size_fit(noun, size, shape)
