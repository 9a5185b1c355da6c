"""Tokens, plurals, typos and the small English lexicon the rules parser relies on.

Everything here is generic English (function words, colours, spatial
prepositions, common synonyms); nothing names a particular benchmark scene.
Object words are never "corrected" here: grounding matches them fuzzily
against the scene instead, so a typo in an object name stays visible.
"""

from __future__ import annotations

import re
from functools import lru_cache

from rapidfuzz.distance import OSA

# --- tokenising ---------------------------------------------------------------

_TOKEN_RE = re.compile(r"[a-z0-9]+|,")

# Words people glue together or split apart; mapped before anything else.
_JOINED = {
    "infront": "in front", "inbetween": "in between", "nextto": "next to", "ontop": "on top",
    "ontopof": "on top of", "under neath": "underneath",
    "in side": "inside", "in to": "into", "on to": "onto", "lefthand": "left hand",
    "righthand": "right hand", "leftside": "left side", "rightside": "right side",
    "can't": "cannot", "i'd": "i would", "let's": "let us", "it's": "it is",
    "pls": "please", "plz": "please", "plase": "please", "pleas": "please", "thx": "thanks",
    # short words too short for the edit-distance correction below
    "teh": "the", "hte": "the", "th": "the", "adn": "and", "nad": "and", "ot": "to", "fo": "of",
    "nto": "into", "onot": "onto", "nexto": "next to", "nxt": "next", "bhind": "behind",
}
_JOINED_RE = re.compile(r"\b(" + "|".join(re.escape(k) for k in sorted(_JOINED, key=len, reverse=True)) + r")\b")


def tokenize(text: str) -> list[str]:
    """Lower-case word tokens; commas are kept because they separate clauses."""
    text = text.lower().replace("’", "'")
    text = _JOINED_RE.sub(lambda m: _JOINED[m.group(1)], text)
    text = re.sub(r"[-_/]", " ", text)
    text = re.sub(r"[;:!?.]+", ",", text)  # clause ends behave like commas
    text = text.replace("'s", "").replace("'", "")
    tokens = _TOKEN_RE.findall(text)
    while tokens and tokens[-1] == ",":
        tokens.pop()
    while tokens and tokens[0] == ",":
        tokens.pop(0)
    return tokens


# --- plurals -------------------------------------------------------------------

_IRREGULAR_PLURALS = {
    "shelves": "shelf", "knives": "knife", "leaves": "leaf", "loaves": "loaf", "halves": "half",
    "wolves": "wolf", "scarves": "scarf", "mice": "mouse", "children": "child", "people": "person",
    "feet": "foot", "teeth": "tooth", "geese": "goose", "dice": "die", "shoes": "shoe", "toes": "toe",
    "canoes": "canoe", "others": "other", "lenses": "lens", "buses": "bus", "cactuses": "cactus",
}
# -ies words whose singular ends in -ie, not -y
_IE_WORDS = {"cookie", "movie", "pie", "tie", "brownie", "smoothie", "hoodie", "beanie", "veggie",
             "magpie", "zombie", "rookie", "birdie", "selfie", "calorie", "lie"}
_NOT_PLURAL = {"glass", "grass", "class", "brass", "bus", "lens", "cactus", "citrus", "octopus", "hummus",
               "chess", "dress", "cross", "press", "mess", "its", "this", "his", "is", "was", "has", "does",
               "yes", "us", "plus", "gas", "canvas", "series", "species", "news", "lettuce", "always",
               "ps", "asparagus", "iris", "tennis", "christmas", "atlas", "bonus", "virus", "campus", "sus",
               "walrus", "analysis", "basis", "axis", "less", "across", "towards", "upwards", "downwards",
               "sideways", "afterwards", "backwards", "forwards", "perhaps", "whereas", "besides", "thanks",
               "cheers", "various", "famous", "previous", "delicious", "glorious", "curious", "nervous"}


@lru_cache(maxsize=8192)
def singular(word: str) -> str:
    """A canonical singular form; the same function runs on both sides of every match."""
    w = word
    if w in _IRREGULAR_PLURALS:
        return _IRREGULAR_PLURALS[w]
    if len(w) <= 3 or not w.endswith("s") or w in _NOT_PLURAL or w.isdigit():
        return w
    if w.endswith("ss") or w.endswith("us") or w.endswith("is") or w.endswith("ous"):
        return w
    if w.endswith("ies"):
        stem = w[:-3]
        return stem + "ie" if stem + "ie" in _IE_WORDS else stem + "y"
    if w.endswith(("ches", "shes", "sses", "xes", "zes", "oes")):
        return w[:-2]
    return w[:-1]


def is_plural(word: str) -> bool:
    return singular(word) != word


_PLURAL_OUT = {v: k for k, v in _IRREGULAR_PLURALS.items() if k not in {"others"}}


def plural(word: str) -> str:
    """English plural of a singular noun, for captions ("bottle" -> "bottles")."""
    if word in _PLURAL_OUT:
        return _PLURAL_OUT[word]
    if is_plural(word):
        return word
    if word.endswith(("s", "x", "z", "ch", "sh")):
        return word + "es"
    if word.endswith("y") and len(word) > 1 and word[-2] not in "aeiou":
        return word[:-1] + "ies"
    return word + "s"


# --- numbers ---------------------------------------------------------------------

NUMBER_WORDS = {
    "two": 2, "three": 3, "four": 4, "five": 5, "six": 6, "seven": 7, "eight": 8, "nine": 9, "ten": 10,
    "eleven": 11, "twelve": 12, "thirteen": 13, "fourteen": 14, "fifteen": 15, "sixteen": 16,
    "pair": 2, "couple": 2,
}
ORDINALS = {
    "first": 1, "1st": 1, "second": 2, "2nd": 2, "third": 3, "3rd": 3, "fourth": 4, "4th": 4,
    "fifth": 5, "5th": 5, "sixth": 6, "6th": 6, "seventh": 7, "7th": 7, "eighth": 8, "8th": 8,
    "ninth": 9, "9th": 9, "tenth": 10, "10th": 10,
}
_COUNT_WORDS = {v: k for k, v in NUMBER_WORDS.items() if k not in {"pair", "couple"}}


def count_word(n: int) -> str:
    return _COUNT_WORDS.get(n, str(n))


# --- word classes ----------------------------------------------------------------

COLOURS = {
    "red", "green", "blue", "yellow", "orange", "purple", "pink", "black", "white", "grey", "gray",
    "brown", "silver", "gold", "golden", "maroon", "beige", "cyan", "magenta", "violet", "navy",
    "turquoise", "teal", "cream", "crimson", "scarlet", "lime", "olive", "indigo", "transparent", "clear",
}
_COLOUR_CANON = {"gray": "grey", "golden": "gold", "scarlet": "red", "crimson": "red"}


def canon_colour(word: str) -> str:
    return _COLOUR_CANON.get(word, word)


# Words that say an object is out of place (knocked over, fallen) or is not.
DISPLACED_WORDS = {"lying", "laying", "fallen", "fell", "toppled", "tipped", "knocked", "sideways",
                   "horizontal", "side", "flat", "upside", "overturned", "misplaced", "stray",
                   "odd", "loose", "tumbled", "collapsed", "dropped", "prone"}
UPRIGHT_WORDS = {"standing", "upright", "vertical", "erect", "stood"}
# Of those, the words that say plainly how an object lies (not "side", "flat" or "odd", which also describe
# places and shapes): said of a standing object, they contradict it.
LYING_WORDS = {"lying", "laying", "fallen", "toppled", "tipped", "knocked", "overturned", "sideways", "horizontal",
               "prone"}

# Generic head nouns that refer back to a described object ("the red one").
ANAPHORIC = {"one", "ones", "thing", "things", "object", "objects", "item", "items", "stuff"}

# Plural / set markers in a noun phrase.
GROUP_MARKERS = {"all", "other", "others", "rest", "remaining", "both", "every", "each", "remainder"}

STOPWORDS = {
    # articles, determiners, pronouns
    "a", "an", "the", "some", "any", "this", "that", "these", "those", "my", "your", "our", "their",
    "its", "it", "them", "they", "he", "she", "his", "her", "i", "me", "we", "us", "you", "ya", "u",
    "there", "here", "which", "who", "whom", "what", "where", "whose", "itself", "themselves",
    # politeness and filler
    "please", "kindly", "could", "would", "can", "will", "shall", "should", "must", "might", "may",
    "want", "wanna", "like", "need", "needs", "love", "thanks", "thank", "cheers", "okay", "ok", "hey",
    "hi", "hello", "robot", "now", "then", "just", "also", "quickly", "carefully", "gently", "slowly",
    "neatly", "nicely", "properly", "really", "very", "so", "go", "ahead", "try", "and", "or", "but",
    "if", "mind", "help", "be", "is", "are", "was", "were", "am", "been", "being", "do", "does", "did",
    "have", "has", "had", "let", "lets", "to", "of", "for", "from", "with", "using", "by", "as", "at",
    "up", "down", "away", "off", "out", "back", "again", "too", "same", "exactly", "not",
    "no", "cannot", "gonna", "soon", "possible", "idea", "good", "way", "nice", "neat", "little",
    "bit", "somewhere", "anywhere", "spot", "place", "position", "area", "region", "location",
    "sure", "make", "makes", "instead", "rather", "than", "well", "yeah", "yes", "hmm", "um", "uh",
    # verbs of moving things
    "put", "puts", "putting", "placed", "placing", "move", "moves", "moved", "moving", "set",
    "sets", "setting", "drop", "lay", "laid", "stand", "stands", "positions", "get", "gets",
    "bring", "take", "takes", "transfer", "relocate", "shift", "slide", "push", "pull", "throw", "toss",
    "insert", "pack", "store", "keep", "leave", "arrange", "arranged", "arranging", "line", "lined",
    "complete", "completing", "completes", "completed", "form", "forms", "forming", "formed", "add",
    "adding", "finish", "finishing", "hide", "carry", "rest", "pop", "stick", "shove", "grab", "pick",
    "lift", "goes", "going", "belongs", "belong", "return", "fetch", "use", "stow", "tuck", "nestle",
    "chuck", "plonk", "park", "deposit", "reposition", "rearrange", "organise", "organize", "sort",
    "fill", "create", "creating", "build", "building", "straighten", "fix", "right", "reorder",
    "tidy", "align", "aligned", "aligning", "ends", "end", "sit", "sits", "places", "making", "made",
    "wanted", "requires", "hand", "stack", "stacks", "pile",
    # verbs of turning things (orientation goals)
    "turn", "turns", "rotate", "rotates", "flip", "flips", "tip", "tips", "tilt", "knock", "topple", "roll",
    "invert", "lie", "extend", "extends", "continue", "lengthen",
    "balance", "perch", "maybe", "perhaps", "actually", "simply", "kind", "basically", "somehow",
    "mean", "guess", "think", "suppose",
}
# "right" and "hand" are stopwords inside noun phrases, but relation phrases are
# matched before stopwords are dropped, so "to the right hand side of" still works.
STOPWORDS |= ANAPHORIC

# Verbs split clauses in the less common word orders ("into the bowl goes the apple").
VERBS = {
    "put", "place", "move", "set", "drop", "lay", "stand", "position", "get", "bring", "take", "transfer",
    "relocate", "shift", "slide", "push", "pull", "throw", "toss", "insert", "pack", "store", "keep",
    "leave", "arrange", "complete", "form", "add", "finish", "hide", "carry", "pop", "stick", "shove",
    "grab", "pick", "lift", "goes", "go", "belongs", "return", "fetch", "use", "stow", "tuck", "nestle",
    "chuck", "plonk", "park", "deposit", "reposition", "make", "create", "build", "fill", "puts",
    "placing", "putting", "moving", "adding", "using", "making", "forming", "completing", "stack",
    "pile", "balance", "perch", "turn", "rotate", "flip", "tip", "tilt", "knock", "topple", "roll", "invert",
    "extend", "continue", "lengthen",
}

# Nouns that usually hold things (so "move X to the bowl" means inside) or carry them.
CONTAINERS = {"bowl", "basket", "box", "bin", "cup", "mug", "jar", "pot", "pan", "bucket", "drawer", "bag",
              "crate", "container", "tin", "can", "vase", "dish", "case", "carton", "chest", "sink",
              "bath", "tub", "pitcher", "jug", "glass", "trunk", "hamper", "cupboard", "cabinet", "tray"}
# Furniture with levels: what "the bottom level of the cabinet" names when perception names nothing so.
FURNITURE_NOUNS = {"shelf", "shelving", "bookcase", "bookshelf", "cabinet", "cupboard", "dresser", "sideboard",
                   "rack", "wardrobe", "unit", "etagere", "hutch", "credenza"}
SURFACES = {"shelf", "table", "plate", "book", "board", "mat", "desk", "counter", "stand", "coaster",
            "platform", "chair", "stool", "saucer", "lid", "block", "brick", "laptop", "notebook", "napkin"}

# A few generic synonym groups (British/American, everyday words). Matches via
# a synonym score less than exact matches, so an exact word always wins.
_SYNONYM_GROUPS = [
    {"mug", "cup"}, {"bin", "trash", "rubbish", "garbage"}, {"sofa", "couch"}, {"biscuit", "cookie"},
    {"tin", "can"}, {"tin", "metal"}, {"tin", "box"}, {"metallic", "metal", "steel", "tin", "aluminium", "aluminum"},
    {"duck", "duckie", "ducky"}, {"lego", "brick", "block"}, {"brick", "block"}, {"plant", "flower"},
    {"pot", "potted"}, {"bookshelf", "shelf", "shelving", "bookcase"}, {"book", "novel"},
    {"basket", "hamper"}, {"wicker", "woven", "rattan"}, {"square", "cube", "cubic", "boxy"},
    {"round", "circular", "spherical"}, {"ball", "sphere"}, {"bottle", "flask"}, {"phone", "smartphone"},
    {"laptop", "computer", "notebook"}, {"notebook", "notepad", "pad"}, {"tv", "television"},
    {"glass", "tumbler"}, {"dish", "plate"}, {"pan", "skillet"}, {"kettle", "teapot"},
    {"grey", "gray", "silver"}, {"box", "carton", "crate"}, {"small", "little", "tiny"},
    {"big", "large", "huge", "giant"}, {"toy", "plush", "stuffed"}, {"teddy", "bear"},
    {"sneaker", "trainer", "shoe"}, {"sweet", "candy"}, {"jar", "pot"}, {"rubber", "plastic"},
    {"wooden", "wood", "timber"}, {"tray", "platter"}, {"soda", "pop", "coke", "fizzy"},
    {"pen", "biro"}, {"trousers", "pants"}, {"rubber", "eraser"},
]
# One-way: the left word names a kind that the right words belong to ("fruit" -> apple).
_HYPERNYMS = {
    "fruit": {"apple", "orange", "banana", "pear", "lemon", "lime", "peach", "plum", "grape", "mango",
              "kiwi", "strawberry", "cherry", "melon", "apricot", "tangerine", "clementine"},
    "container": CONTAINERS, "receptacle": CONTAINERS, "vessel": {"bowl", "cup", "mug", "jar", "vase", "jug"},
    "toy": {"duck", "lego", "brick", "block", "teddy", "car", "doll", "ball"},
    "snack": {"cookie", "biscuit", "crisp", "chip", "cracker", "candy", "bar"},
    "drink": {"bottle", "can", "soda", "juice", "milk"}, "beverage": {"bottle", "can", "soda", "juice"},
    "food": {"apple", "orange", "banana", "cookie", "biscuit", "bread", "cracker", "snack"},
    "cutlery": {"fork", "knife", "spoon"}, "utensil": {"fork", "knife", "spoon", "spatula", "ladle"},
    "stationery": {"pen", "pencil", "stapler", "notebook", "eraser", "ruler"},
    "crockery": {"plate", "bowl", "cup", "mug", "saucer"},
}


def _build_synonyms() -> dict[str, dict[str, float]]:
    syn: dict[str, dict[str, float]] = {}
    for group in _SYNONYM_GROUPS:
        for a in group:
            for b in group:
                if a != b:
                    syn.setdefault(a, {})[b] = max(syn.get(a, {}).get(b, 0.0), 0.8)
    for kind, members in _HYPERNYMS.items():
        for m in members:
            syn.setdefault(kind, {})[m] = max(syn.get(kind, {}).get(m, 0.0), 0.7)
    return syn


SYNONYMS = _build_synonyms()


# --- spatial relation phrases ---------------------------------------------------

def _relation_phrases() -> list[tuple[tuple[str, ...], str, float]]:
    """(tokens, relation type, prior). "to" alone is resolved later from the reference noun."""
    raw: list[tuple[str, str, float]] = [
        ("inside of", "inside", 1.0), ("inside", "inside", 1.0), ("into", "inside", 1.0),
        ("in", "inside", 0.95), ("within", "inside", 1.0), ("back in", "inside", 1.0),
        ("back into", "inside", 1.0), ("in the inside of", "inside", 1.0),
        ("on top of", "on", 1.0), ("on the top of", "on", 1.0), ("onto", "on", 1.0), ("on", "on", 0.95),
        ("upon", "on", 1.0), ("atop", "on", 1.0), ("on to", "on", 1.0), ("back on", "on", 1.0),
        ("over", "on", 0.8), ("above", "on", 0.85), ("top of", "on", 0.95),
        ("beside", "beside", 1.0), ("besides", "beside", 0.95), ("next to", "beside", 1.0),
        ("alongside", "beside", 1.0), ("adjacent to", "beside", 1.0), ("by the side of", "beside", 1.0),
        ("at the side of", "beside", 1.0), ("to the side of", "beside", 1.0), ("by", "beside", 0.85),
        ("right next to", "beside", 1.0), ("just next to", "beside", 1.0), ("along side", "beside", 1.0),
        ("near", "near", 1.0), ("near to", "near", 1.0), ("nearby", "near", 1.0), ("close to", "near", 1.0),
        ("closer to", "near", 1.0), ("close by", "near", 1.0), ("nearer to", "near", 1.0),
        ("nearer", "near", 1.0), ("around", "near", 0.85), ("in the vicinity of", "near", 1.0),
        ("not far from", "near", 1.0), ("towards", "near", 0.85), ("toward", "near", 0.85),
        ("in front of", "in_front_of", 1.0), ("in the front of", "in_front_of", 1.0),
        ("at the front of", "in_front_of", 1.0), ("to the front of", "in_front_of", 1.0),
        ("front of", "in_front_of", 0.95), ("just in front of", "in_front_of", 1.0),
        ("behind", "behind", 1.0), ("in back of", "behind", 1.0), ("at the back of", "behind", 1.0),
        ("to the back of", "behind", 1.0), ("in the back of", "behind", 1.0), ("back of", "behind", 0.9),
        ("at the rear of", "behind", 1.0), ("just behind", "behind", 1.0),
        ("under", "under", 1.0), ("underneath", "under", 1.0), ("beneath", "under", 1.0),
        ("below", "under", 1.0), ("underneath of", "under", 1.0),
        ("between", "between", 1.0), ("in between", "between", 1.0), ("midway between", "between", 1.0),
        ("halfway between", "between", 1.0), ("in the middle of", "between", 0.9),
        ("in the gap between", "between", 1.0), ("in the space between", "between", 1.0),
        ("betwixt", "between", 1.0),
        ("far from", "away_from", 1.0), ("far away from", "away_from", 1.0), ("away from", "away_from", 1.0),
        ("outside", "away_from", 0.85), ("outside of", "away_from", 0.85),  # not in it: placed clear of it
        ("well away from", "away_from", 1.0), ("a long way from", "away_from", 1.0),
        ("as far as possible from", "away_from", 1.0), ("far apart from", "away_from", 1.0),
        ("in the centre of", "centre_of", 1.0), ("at the centre of", "centre_of", 1.0),
        ("to the centre of", "centre_of", 1.0), ("in the center of", "centre_of", 1.0),
        ("at the center of", "centre_of", 1.0), ("to the center of", "centre_of", 1.0),
        ("into the centre of", "centre_of", 1.0), ("into the center of", "centre_of", 1.0),
        ("to the middle of", "centre_of", 0.95), ("at the middle of", "centre_of", 0.95),
        ("to", "to", 0.9), ("over to", "to", 0.95), ("back to", "to", 0.95), ("across to", "to", 0.95),
    ]
    for side, rel in (("left", "left_of"), ("right", "right_of")):
        for lead in ("to the", "on the", "at the", "", "just to the", "over to the", "to", "on"):
            for mid in ("", " side", " hand side", " hand"):
                phrase = f"{lead} {side}{mid} of".strip()
                raw.append((phrase, rel, 1.0))
        raw.append((f"{side}ward of", rel, 1.0))
        raw.append((f"{side}wards of", rel, 1.0))
    seen: dict[tuple[str, ...], tuple[str, float]] = {}
    for phrase, rel, prior in raw:
        seen[tuple(phrase.split())] = (rel, prior)
    return sorted(((k, v[0], v[1]) for k, v in seen.items()), key=lambda t: -len(t[0]))


RELATION_PHRASES = _relation_phrases()
RELATION_WORDS = {w for toks, _, _ in RELATION_PHRASES for w in toks}

PATTERN_WORDS = {"row": "row", "rows": "row", "line": "row", "lines": "row", "column": "row",
                 "queue": "row", "triangle": "triangle", "triangles": "triangle",
                 "triangular": "triangle", "pyramid": "triangle", "rack": "triangle", "x": "x_shape",
                 "cross": "x_shape", "saltire": "x_shape",
                 # any other symmetric arrangement: completed by symmetry (imagination.relations.symmetry)
                 "square": "pattern", "squares": "pattern", "grid": "pattern", "grids": "pattern",
                 "circle": "pattern", "circles": "pattern", "ring": "pattern", "rectangle": "pattern",
                 "hexagon": "pattern", "pentagon": "pattern", "octagon": "pattern", "lattice": "pattern",
                 "array": "pattern", "diamond": "pattern", "star": "pattern", "pattern": "pattern"}
SHAPE_WORDS = {"shape", "shaped", "formation", "pattern", "arrangement", "configuration", "layout",
               "order", "straight", "neat", "perfect", "proper", "full", "complete", "single", "tidy",
               "nice", "up", "upright", "standing", "all", "together", "letter", "x", "cross"}
# Words that name a place in a pattern rather than an object ("the gap", "the missing corner").
PATTERN_GENERIC = {"gap", "spot", "space", "hole", "position", "place", "end", "tip", "corner", "corners",
                   "centre", "center", "middle", "missing", "empty", "last", "final", "point", "apex",
                   "top", "bottom", "vertex", "slot", "piece", "remaining", "free"}

# Words whose misspellings are corrected before parsing (only when they are not
# closer to one of the scene's own words, so object typos are left to grounding).
TYPO_TARGETS = sorted(
    {w for w in RELATION_WORDS if len(w) >= 4}
    | {"please", "could", "would", "place", "move", "arrange", "complete", "position", "triangle",
       "other", "others", "between", "front", "behind", "beside", "inside", "under", "onto", "into",
       "next", "near", "left", "right", "line", "make", "form", "shape", "bottles", "with", "using",
       "square", "put", "the"}
)
# words of goal clauses and referring expressions (language.clauses, language.referring): never "corrected"
GOAL_WORDS = {
    "upside", "down", "sideways", "flat", "upright", "way", "handle", "opening", "mouth", "points", "pointing",
    "faces", "facing", "face", "turned", "towards", "toward", "forward", "forwards", "backward", "backwards",
    "shelf", "shelves", "level", "tier", "layer", "top", "upper", "uppermost", "highest", "bottom", "lower",
    "lowest", "middle", "centre", "center", "cm", "mm", "centimetres", "centimeters", "metres", "meters",
    "inches", "leftmost", "rightmost", "frontmost", "closest", "nearest", "furthest", "farthest", "biggest",
    "largest", "bigger", "larger", "smallest", "smaller", "little", "tallest", "taller", "shortest", "far",
    "away", "table", "side", "its", "lay", "flip", "tip", "turn", "rotate", "stand", "slide", "shift",
}
KNOWN_WORDS = (GOAL_WORDS | STOPWORDS | VERBS | RELATION_WORDS | set(PATTERN_WORDS) | SHAPE_WORDS | COLOURS
               | GROUP_MARKERS | set(NUMBER_WORDS) | set(ORDINALS) | DISPLACED_WORDS | UPRIGHT_WORDS
               | PATTERN_GENERIC | set(SYNONYMS) | {w for s in SYNONYMS.values() for w in s}
               | CONTAINERS | SURFACES | {"tell", "ask", "between", "then", "first", "x", "lift", "up",
                                          "want", "wish", "is", "leaf", "fell", "knock", "fall"})


def edit_distance(a: str, b: str) -> int:
    """Optimal-string-alignment distance: a transposition ("teh") counts as one edit."""
    return OSA.distance(a, b)


def typo_budget(word: str) -> int:
    """How many edits a word of this length may carry and still be recognised."""
    n = len(word)
    if n <= 3:
        return 0
    if n <= 6:
        return 1
    return 2


def fix_typos(tokens: list[str], scene_words: set[str]) -> tuple[list[str], list[tuple[str, str]]]:
    """Correct misspelt function words ("insdie" -> "inside"); returns (tokens, corrections)."""
    out: list[str] = []
    fixes: list[tuple[str, str]] = []
    for tok in tokens:
        if tok == "," or tok.isdigit() or tok in KNOWN_WORDS or tok in scene_words or singular(tok) in scene_words:
            out.append(tok)
            continue
        budget = typo_budget(tok)
        best, best_d = None, budget + 1
        for target in TYPO_TARGETS:
            if abs(len(target) - len(tok)) > budget:
                continue
            d = edit_distance(tok, target)
            if d < best_d:
                best, best_d = target, d
        if best is not None and best_d <= budget:
            # an object word that is just as close wins: leave it to grounding
            scene_d = min((edit_distance(tok, w) for w in scene_words if abs(len(w) - len(tok)) <= budget),
                          default=budget + 1)
            if scene_d > best_d:
                out.append(best)
                fixes.append((tok, best))
                continue
        out.append(tok)
    return out, fixes


_PRONOUNS = {"you", "i", "we", "u", "ya", "someone", "somebody"}
_DETERMINERS = {"the", "a", "an", "my", "your", "this", "that", "these", "those", "it", "its"}


def is_stop(tokens: list[str], i: int, stop: set[str] | frozenset[str]) -> bool:
    """Whether tokens[i] is a function word here; "can" is a noun unless it asks ("can you")."""
    t = tokens[i]
    if t == ",":
        return True
    if t == "can":  # "can you ...", "can the banana go ..." ask; "the soda can", "can 1" name
        nxt = tokens[i + 1] if i + 1 < len(tokens) else ""
        return nxt in _PRONOUNS or (i == 0 and nxt in _DETERMINERS)
    if i > 0 and t in (heads := _compound_heads()) and singular(tokens[i - 1]) in heads[t]:
        return False  # the head of a compound noun ("toy robot"), not the word that addresses the robot
    return t in stop or t in STOPWORDS


@lru_cache(maxsize=1)
def _compound_heads() -> dict[str, frozenset[str]]:
    """For the lexicon's two-word nouns whose second word is otherwise a function word ("toy robot"): that
    word -> the first words it follows."""
    from dream2real.language.lexicon import NOUNS

    heads: dict[str, set[str]] = {}
    for key in NOUNS:
        words = [singular(w) for w in key.split()]
        if len(words) == 2 and words[1] in STOPWORDS:
            heads.setdefault(words[1], set()).add(words[0])
    return {h: frozenset(f) for h, f in heads.items()}


def content_words(tokens: list[str], extra_stop: set[str] | frozenset[str] = frozenset()) -> list[str]:
    """The words of a noun phrase that can match an object (singular, stopwords dropped)."""
    words = []
    for i, t in enumerate(tokens):
        if is_stop(tokens, i, extra_stop):
            continue
        if t in ORDINALS:
            words.append(str(ORDINALS[t]))
            continue
        words.append(singular(t))
    return words


def with_article(phrase: str) -> str:
    """"apple" -> "an apple"; leaves phrases that already start with a determiner."""
    phrase = phrase.strip()
    if not phrase:
        return phrase
    first = phrase.split()[0].lower()
    if first in {"a", "an", "the", "some", "two", "three", "four", "five", "six", "several", "many"}:
        return phrase
    if is_plural(first) or is_plural(phrase.split()[-1].lower()):
        return phrase
    return ("an " if first[0] in "aeiou" else "a ") + phrase
