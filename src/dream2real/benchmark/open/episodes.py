"""EVALUATION CODE: instructions for a generated scene, each with a physically achievable goal.

For every scene the generator words goals of six categories (reported separately):

- ``position-0``: left of, right of, in front of, behind, on top of, inside;
- ``position-1``: between two objects, at the centre of a set, near / next to, away from, a metric
  offset from an object or from where the object is, on a named support level or the table;
- ``rotation``: upright, upside down, on its side, flat, a handle or opening facing a direction;
- ``position+rotation``: both at once;
- ``pattern``: extend a line, fill the empty place of a triangle, square, grid, circle or X;
- ``referring``: a level-0 goal whose object is named by colour and size, by place (on the shelf,
  nearest an object, leftmost), or by order (second from the left).

Each goal is kept only when it is achievable in that scene: a *witness* pose is searched for (a
collision-free pose on the right surface that satisfies the predicate), placed in PyBullet and let
settle, and the predicate must still hold on the settled pose. Directions are the robot's
(``dream2real.benchmark.frame``). Several phrasings are drawn for each relation and each way of
naming an object; phrasing and naming are recorded with the episode.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation
from shapely.geometry import Point

from dream2real.benchmark.frame import DIRECTIONS
from dream2real.benchmark.open.naming import Thing, refer, simplest, things
from dream2real.benchmark.open.scenes import TABLE_AREA
from dream2real.benchmark.open.witness import Witness, quat_for

CATEGORIES = ("position-0", "position-1", "rotation", "position+rotation", "pattern", "referring")

PHRASES: dict[str, tuple[str, ...]] = {
    "left_of": ("put the {m} to the left of the {r}", "place the {m} on the left side of the {r}",
                "move the {m} so that it is left of the {r}"),
    "right_of": ("put the {m} to the right of the {r}", "place the {m} on the right side of the {r}",
                 "move the {m} so that it is right of the {r}"),
    "in_front_of": ("put the {m} in front of the {r}", "place the {m} just in front of the {r}",
                    "move the {m} to the front of the {r}"),
    "behind": ("put the {m} behind the {r}", "place the {m} at the back of the {r}",
               "move the {m} so that it is behind the {r}"),
    "on_top_of": ("put the {m} on top of the {r}", "place the {m} on the {r}", "stack the {m} on the {r}"),
    "inside": ("put the {m} inside the {r}", "place the {m} in the {r}", "drop the {m} into the {r}"),
    "between": ("put the {m} between the {r} and the {s}", "place the {m} in between the {r} and the {s}",
                "move the {m} so that it sits between the {r} and the {s}"),
    "centre_of": ("put the {m} in the middle of the other objects", "place the {m} at the centre of the {r}",
                  "move the {m} to the centre of the {r}"),
    "near": ("put the {m} near the {r}", "move the {m} close to the {r}", "place the {m} by the {r}"),
    "next_to": ("put the {m} next to the {r}", "place the {m} right next to the {r}", "set the {m} beside the {r}"),
    "away_from": ("put the {m} far from the {r}", "move the {m} away from the {r}",
                  "place the {m} well away from the {r}"),
    "offset": ("put the {m} {d} cm {dir} the {r}", "place the {m} {d} cm {dir} the {r}"),
    "displaced": ("move the {m} {d} cm {dir2}", "slide the {m} {d} cm {dir2}", "shift the {m} {d} cm {dir2}"),
    "on_support": ("put the {m} on the {l}", "place the {m} on the {l}", "move the {m} onto the {l}"),
    "upright": ("stand the {m} upright", "put the {m} upright", "set the {m} the right way up"),
    "upside_down": ("turn the {m} upside down", "flip the {m} upside down", "put the {m} upside down"),
    "on_side": ("lay the {m} on its side", "put the {m} on its side", "tip the {m} over onto its side"),
    "flat": ("lay the {m} flat", "put the {m} down flat", "lay the {m} down flat on the table"),
    "facing": ("turn the {m} so that its {part} points {fdir}", "rotate the {m} so its {part} faces {fdir}"),
    "extend_line": ("add the {m} to the end of the row of {p}", "extend the line of {p} with the {m}",
                    "put the {m} at the end of the row of {p}"),
    "pattern_gap": ("complete the {shape} of {p} with the {m}", "fill the empty place in the {shape} of {p} "
                    "with the {m}", "use the {m} to complete the {shape} of {p}"),
}
OFFSET_WORDS = {"left": "to the left of", "right": "to the right of", "front": "in front of", "behind": "behind"}
DISPLACE_WORDS = {"left": "to the left", "right": "to the right", "front": "towards the front",
                  "behind": "towards the back"}
FACING_WORDS = {"left": "to the left", "right": "to the right", "front": "towards the front",
                "behind": "towards the back", "up": "up"}
SHAPE_WORDS = {"line": "row", "triangle": "triangle", "square_outline": "square", "grid": "grid",
               "circle": "circle", "x": "X"}


@dataclass
class Episode:
    name: str
    instruction: str
    movable: str
    success: dict[str, Any]
    category: str
    relation: str
    refer: str  # how the moved object was named: name | colour | size | place | order
    phrasing: int
    witness: dict[str, Any] = field(default_factory=dict)

    def to_task(self, scene_path: str) -> dict[str, Any]:
        import json

        # through JSON: numpy scalars become plain numbers and strings, as a YAML task file needs
        return json.loads(json.dumps(self._task(scene_path), default=lambda v: v.item()))

    def _task(self, scene_path: str) -> dict[str, Any]:
        return {"name": self.name, "scene": scene_path, "instruction": self.instruction, "movable": self.movable,
                "success": self.success, "category": self.category, "repeats": 1,
                "meta": {"relation": self.relation, "refer": self.refer, "phrasing": self.phrasing,
                         "witness": self.witness}}




# ---------------------------------------------------------------------------- generation
QUOTAS = {"position-0": 2, "position-1": 2, "rotation": 2, "position+rotation": 1, "pattern": 4, "referring": 2}
TRIES = 40  # proposals per witness search
MAX_ATTEMPTS = 20  # goals tried per category and scene


def state(quat: Any) -> str:
    """upright | upside_down | on_side | tilted: where the object's own up axis points."""
    z = Rotation.from_quat(quat).as_matrix()[:, 2]
    angle = float(np.degrees(np.arccos(np.clip(z[2], -1, 1))))
    return "upright" if angle < 15 else "upside_down" if angle > 165 else "on_side" if 75 < angle < 105 else "tilted"


def level_words(furniture: Thing, index: int, n: int, rng: np.random.Generator) -> str:
    noun = furniture.noun
    if noun == "shelf":
        if index == n - 1:
            return str(rng.choice(["top shelf", "upper shelf" if n == 2 else "highest shelf"]))
        if index == 0:
            return str(rng.choice(["bottom shelf", "lower shelf" if n == 2 else "lowest shelf"]))
        return "middle shelf"
    if index == n - 1:
        return f"top of the {noun}"
    return f"bottom level of the {noun}" if index == 0 else f"middle level of the {noun}"


class Generator:
    """Episodes for one scene (deterministic for the scene's seed)."""

    def __init__(self, gt: dict[str, Any], info: dict[str, Any], scene_id: str, settler: Any) -> None:
        from dream2real.benchmark.success import _bottom

        self.gt, self.info, self.scene_id = gt, info, scene_id
        self.rng = np.random.default_rng([int(info.get("seed", 0)), 16])
        self.scene = things(gt)
        self.by_name = {t.name: t for t in self.scene}
        pattern = info.get("pattern") or {}
        self.pattern_tag = pattern.get("tag")
        self.members = [t for t in self.scene if self.pattern_tag and self.pattern_tag in t.gt.get("tags", [])]
        self.movables = [t for t in self.scene if t.kind and t.kind.movable and t not in self.members
                         and t.support != "other"]
        self.table = [t for t in self.scene if not t.furniture and t.support == "table"]
        self.furniture = [t for t in self.scene if t.furniture]
        self.witness = Witness(gt, settler, self.rng)
        self.bottom = {t.name: _bottom(t.gt) for t in self.scene}
        self.episodes: list[Episode] = []

    # ------------------------------------------------------------ helpers
    def phrase(self, rel: str, **words: str) -> tuple[str, int]:
        options = PHRASES[rel]
        i = int(self.rng.integers(len(options)))
        return options[i].format(**words), i

    def choose(self, options: Any) -> str:
        """One of several equivalent wordings of a name, drawn from the scene's stream."""
        return str(options[int(self.rng.integers(len(options)))])

    def named(self, t: Thing) -> tuple[str, str] | None:
        return simplest(t, self.scene, self.choose)

    def surface(self, t: Thing) -> float:
        return self.bottom[t.name]

    def yaw(self) -> float:
        return float(self.rng.uniform(-np.pi, np.pi))

    def around(self, centre: np.ndarray, r0: float, r1: float, z: float, quat: Callable[[], np.ndarray],
               direction: np.ndarray | None = None, spread: float = np.pi) -> Any:
        def gen(rng: np.random.Generator) -> list[tuple[np.ndarray, float, np.ndarray]]:
            base = 0.0 if direction is None else float(np.arctan2(direction[1], direction[0]))
            out = []
            for _ in range(TRIES):
                a = base + rng.uniform(-spread, spread)
                r = rng.uniform(r0, r1)
                out.append((centre + r * np.array([np.cos(a), np.sin(a)]), z, quat()))
            return out
        return gen

    def keep(self, m: Thing) -> Callable[[], np.ndarray]:
        return lambda: quat_for("keep", m, 0.0)

    def add(self, category: str, rel: str, m: Thing, success: dict[str, Any], instruction: str, phrasing: int,
            refer_mode: str, proposals: Any, ignore: set[str] = frozenset()) -> bool:
        if any(e.instruction == instruction for e in self.episodes):
            return False
        from dream2real.benchmark.success import evaluate

        if evaluate(success, self.gt, m.name, np.asarray(m.gt["position"], float),
                    np.asarray(m.gt["quaternion"], float)).success:
            return False  # already true: nothing to do is not a goal
        w = self.witness.find(m.name, success, proposals, ignore)
        if w is None:
            return False
        self.episodes.append(Episode(f"{self.scene_id}-e{len(self.episodes):02d}", instruction, m.name, success,
                                     category, rel, refer_mode, phrasing, w))
        return True

    @staticmethod
    def radius(t: Thing) -> float:
        return float(np.hypot(*t.gt["size"][:2]) / 2)

    # ------------------------------------------------------------ goals
    def level0(self, m: Thing, r: Thing, rel: str, m_words: tuple[str, str], category: str) -> bool:
        rn = self.named(r)
        if rn is None or r is m or r.furniture:
            return False
        quat = self.keep(m)
        if rel in ("left_of", "right_of", "in_front_of", "behind"):
            d = np.asarray(DIRECTIONS[{"left_of": "left", "right_of": "right", "in_front_of": "front",
                                       "behind": "behind"}[rel]], float)
            gap = self.radius(r) + self.radius(m)
            prop = self.around(r.xy, gap * 0.8, gap + 0.1, self.surface(r), quat, d, np.pi / 6)
            success = {"type": rel, "reference": r.name}
        elif rel == "on_top_of":
            if not (r.kind and "surface" in r.kind.roles) or m.volume > r.volume:
                return False
            top = float(r.gt["aabb_max"][2])
            prop = self.around(r.xy, 0.0, 0.015, top, quat)
            success = {"type": rel, "reference": r.name}
        elif rel == "inside":
            if not (r.kind and r.kind.container and r.kind.interior):
                return False
            shape_kind, dims = r.kind.interior(r.gt["shape"])
            if max(m.gt["size"][:2]) > 2 * min(dims) * 0.95:
                return False
            floor = self.surface(r) + 0.006
            prop = self.around(r.xy, 0.0, 0.2 * min(dims), floor, lambda: quat_for("upright", m, self.yaw())
                               if m.kind and "upright" in m.kind.rotations else quat_for("keep", m, 0.0))
            success = {"type": "inside", "container": r.name}
        else:
            return False
        text, i = self.phrase(rel, m=m_words[0], r=rn[0])
        return self.add(category, rel, m, success, text, i, m_words[1], prop,
                        {r.name} if rel in ("inside", "on_top_of") else set())

    def level1(self, m: Thing, rel: str, mw: tuple[str, str]) -> bool:
        others = [t for t in self.table if t is not m and t not in self.members]
        quat = self.keep(m)
        rng = self.rng
        if rel in ("near", "next_to", "away_from", "offset"):
            cands = [t for t in others if self.named(t)]
            if not cands:
                return False
            r = cands[int(rng.integers(len(cands)))]
            rn = self.named(r)
            assert rn is not None
            gap = self.radius(r) + self.radius(m)
            if rel in ("near", "next_to"):
                prop = self.around(r.xy, gap * 0.7, gap + 0.05, self.surface(r), quat)
                success = {"type": rel, "reference": r.name}
                text, i = self.phrase(rel, m=mw[0], r=rn[0])
            elif rel == "away_from":
                x0, y0, x1, y1 = TABLE_AREA
                z = self.surface(r)
                prop = lambda g: [(np.array([g.uniform(x0, x1), g.uniform(y0, y1)]), z, quat())  # noqa: E731
                                  for _ in range(TRIES)]
                success = {"type": rel, "reference": r.name}
                text, i = self.phrase(rel, m=mw[0], r=rn[0])
            else:
                dname = str(rng.choice(list(DIRECTIONS)))
                d = np.asarray(DIRECTIONS[dname], float)
                dist = int(rng.choice([5, 8, 10, 12]))
                from dream2real.benchmark.success import footprint, obj_vertices

                hull = np.asarray(footprint(obj_vertices(r.gt)).exterior.coords)
                reach = float((hull @ d).max() - r.xy @ d)
                centre = r.xy + d * (reach + dist / 100 + self.radius(m) * 0.7)
                prop = self.around(centre, 0.0, 0.03, self.surface(r), quat)
                success = {"type": "offset", "reference": r.name, "direction": dname, "distance": dist / 100}
                text, i = self.phrase("offset", m=mw[0], r=rn[0], d=str(dist), dir=OFFSET_WORDS[dname])
            return self.add("position-1", rel, m, success, text, i, mw[1], prop)
        if rel == "displaced":
            dname = str(rng.choice(list(DIRECTIONS)))
            dist = int(rng.choice([8, 10, 15]))
            target = m.xy + np.asarray(DIRECTIONS[dname], float) * dist / 100
            success = {"type": "displaced", "direction": dname, "distance": dist / 100,
                       "start": np.round(m.gt["position"], 5).tolist(), "start_bottom": round(self.surface(m), 5)}
            prop = self.around(target, 0.0, 0.01, self.surface(m), quat)
            text, i = self.phrase("displaced", m=mw[0], d=str(dist), dir2=DISPLACE_WORDS[dname])
            return self.add("position-1", rel, m, success, text, i, mw[1], prop)
        if rel == "between":
            named = [t for t in others if self.named(t)]
            pairs = [(a, b) for a in named for b in named if a.name < b.name
                     and 0.14 < np.linalg.norm(a.xy - b.xy) < 0.45]
            if not pairs:
                return False
            a, b = pairs[int(rng.integers(len(pairs)))]
            mid = (a.xy + b.xy) / 2
            prop = self.around(mid, 0.0, 0.03, self.surface(a), quat)
            success = {"type": "between", "references": [a.name, b.name]}
            text, i = self.phrase("between", m=mw[0], r=self.named(a)[0], s=self.named(b)[0])  # type: ignore[index]
            return self.add("position-1", rel, m, success, text, i, mw[1], prop)
        if rel == "centre_of":
            if len(others) < 3:
                return False
            group = others
            text, i = self.phrase("centre_of", m=mw[0], r="")
            if i > 0:
                named = [t for t in others if self.named(t)]
                if len(named) < 3:
                    return False
                pick = [named[j] for j in sorted(rng.choice(len(named), 3, replace=False))]
                words = [self.named(t)[0] for t in pick]  # type: ignore[index]
                group = pick
                text = PHRASES["centre_of"][i].format(m=mw[0], r=f"{words[0]}, the {words[1]} and the {words[2]}")
            centre = np.mean([t.xy for t in group], axis=0)
            prop = self.around(centre, 0.0, 0.03, self.surface(group[0]), quat)
            success = {"type": "centre_of", "references": [t.name for t in group]}
            return self.add("position-1", rel, m, success, text, i, mw[1], prop)
        if rel == "on_support":
            return self.on_support(m, mw, "position-1", None)
        return False

    def on_support(self, m: Thing, mw: tuple[str, str], category: str, rotation: str | None) -> bool:
        from dream2real.benchmark.success import support_levels

        rng = self.rng
        quat = (lambda: quat_for(rotation, m, self.yaw())) if rotation else self.keep(m)
        options: list[tuple[str, dict[str, Any], Any]] = []
        if m.support != "table":
            x0, y0, x1, y1 = TABLE_AREA
            prop = lambda g: [(np.array([g.uniform(x0, x1), g.uniform(y0, y1)]), 0.0, quat())  # noqa: E731
                              for _ in range(TRIES)]
            options.append(("table", {"type": "on_support", "support": "table"}, prop))
        for f in self.furniture:
            levels = support_levels(f.gt)
            for li, (z, poly) in enumerate(levels):
                if m.support == f"{f.name} level {li}":
                    continue
                shrunk = poly.buffer(-self.radius(m) * 0.8)
                if shrunk.is_empty:
                    continue
                bx0, by0, bx1, by1 = shrunk.bounds

                def prop(g: np.random.Generator, z: float = z, b: tuple = (bx0, by0, bx1, by1),
                         s: Any = shrunk) -> list[tuple[np.ndarray, float, np.ndarray]]:
                    pts = [np.array([g.uniform(b[0], b[2]), g.uniform(b[1], b[3])]) for _ in range(TRIES * 3)]
                    return [(p, z, quat()) for p in pts if s.contains(Point(*p))][:TRIES]

                options.append((level_words(f, li, len(levels), rng), {"type": "on_support", "support": f.name,
                                                                       "level": li}, prop))
        if not options:
            return False
        words, success, prop = options[int(rng.integers(len(options)))]
        if rotation:
            rot_text, i = self.phrase(rotation, m=mw[0], part="", fdir="")
            text = f"{rot_text} on the {words}"
            success = {"type": "all", "predicates": [{"type": rotation}, success]}
            return self.add(category, f"{rotation}+on_support", m, success, text, i, mw[1], prop)
        text, i = self.phrase("on_support", m=mw[0], l=words)
        return self.add(category, "on_support", m, success, text, i, mw[1], prop)

    def rotation(self, m: Thing, mw: tuple[str, str], position: str | None = None) -> bool:
        rng = self.rng
        if not m.kind:
            return False
        now = state(m.gt["quaternion"])
        goals = [r for r in ("upright", "upside_down", "on_side", "flat") if r in m.kind.rotations and r != now]
        if "handle" in m.kind.rotations and now == "upright":
            goals.append("handle")
        if "opening" in m.kind.rotations:
            goals.append("opening")
        if position:
            goals = [g for g in goals if g in ("upright", "upside_down", "on_side")]
        if not goals:
            return False
        goal = str(rng.choice(goals))
        success: dict[str, Any]
        if goal in ("handle", "opening"):
            dname = str(rng.choice(list(DIRECTIONS)))
            success = {"type": "facing", "part": goal, "direction": dname}
            text, i = self.phrase("facing", m=mw[0], part=goal, fdir=FACING_WORDS[dname])
            quat: Callable[[], np.ndarray] = lambda: quat_for(goal, m, 0.0, dname)  # noqa: E731
        else:
            success = {"type": goal}
            text, i = self.phrase(goal, m=mw[0])
            quat = lambda: quat_for(goal, m, self.yaw())  # noqa: E731
        z = self.surface(m)
        if position is None:
            prop = self.around(m.xy, 0.0, 0.08, z, quat)
            return self.add("rotation", goal, m, success, text, i, mw[1], prop)
        if position == "on_support":
            return self.on_support(m, mw, "position+rotation", goal)
        refs = [t for t in self.table if t is not m and t not in self.members and self.named(t)]
        if not refs:
            return False
        r = refs[int(rng.integers(len(refs)))]
        rn = self.named(r)
        assert rn is not None
        rel = position
        d = np.asarray(DIRECTIONS.get({"left_of": "left", "right_of": "right", "in_front_of": "front",
                                       "behind": "behind"}.get(rel, ""), (1.0, 0.0)), float)
        gap = self.radius(r) + self.radius(m)
        prop = self.around(r.xy, gap * 0.7, gap + 0.08, self.surface(r), quat, d if rel != "near" else None,
                           np.pi / 6 if rel != "near" else np.pi)
        where, _ = self.phrase(rel, m="X", r=rn[0])
        where = where.split("X", 1)[1].strip()
        success = {"type": "all", "predicates": [success, {"type": rel, "reference": r.name}]}
        return self.add("position+rotation", f"{goal}+{rel}", m, success, f"{text} {where}", i, mw[1], prop)

    def pattern(self, m: Thing, mw: tuple[str, str]) -> bool:
        from dream2real.benchmark.success import lattice_gaps, pattern_template

        p = self.info.get("pattern")
        if not p or len(self.members) < 2:
            return False
        words = {"p": p["plural"], "m": mw[0], "shape": SHAPE_WORDS[p["kind"]]}
        obs = np.array([t.gt["position"] for t in self.members], float)
        z = self.surface(self.members[0])
        quat = lambda: quat_for("upright", m, self.yaw()) if m.kind and "upright" in m.kind.rotations \
            else quat_for("keep", m, 0.0)  # noqa: E731
        if p["kind"] == "line":
            pts = obs[:, :2]
            c = pts.mean(0)
            u = np.linalg.svd(pts - c)[2][0]
            s = (pts - c) @ u
            spacing = float(np.median(np.diff(np.sort(s))))
            end = c + u * (s.max() + spacing) if self.rng.random() < 0.5 else c + u * (s.min() - spacing)
            success = {"type": "extend_line", "tag": self.pattern_tag}
            text, i = self.phrase("extend_line", **words)
            return self.add("pattern", "extend_line", m, success, text, i, mw[1], self.around(end, 0, 0.004, z, quat))
        gaps = lattice_gaps(obs[:, :2], pattern_template(p["template"]), 0.01)
        if len(gaps) != 1:
            return False
        success = {"type": "pattern_gap", "tag": self.pattern_tag, "template": p["template"]}
        text, i = self.phrase("pattern_gap", **words)
        return self.add("pattern", f"pattern_gap:{p['kind']}", m, success, text, i, mw[1],
                        self.around(gaps[0], 0, 0.004, z, quat))

    # ------------------------------------------------------------ per category
    def run(self, quotas: dict[str, int] | None = None) -> list[Episode]:
        quotas = quotas or QUOTAS
        rng = self.rng
        nameable = [(m, self.named(m)) for m in self.movables]
        nameable = [(m, w) for m, w in nameable if w]
        rng.permutation(len(nameable))  # unused, but drawn: the splits' files were generated with it in the stream

        def movers() -> list[tuple[Thing, tuple[str, str]]]:
            return [nameable[j] for j in rng.permutation(len(nameable))] if nameable else []

        l0 = ["left_of", "right_of", "in_front_of", "behind", "on_top_of", "inside"]
        l1 = ["between", "centre_of", "near", "next_to", "away_from", "offset", "displaced", "on_support"]
        attempts = {
            "position-0": lambda: [(lambda m=m, w=w, r=r, rel=rel: self.level0(m, r, rel, w, "position-0"))
                                   for rel in rng.permutation(l0) for m, w in movers()[:2]
                                   for r in [self.scene[j] for j in rng.permutation(len(self.scene))][:3]],
            "position-1": lambda: [(lambda m=m, w=w, rel=rel: self.level1(m, rel, w))
                                   for rel in rng.permutation(l1) for m, w in movers()[:2]],
            "rotation": lambda: [(lambda m=m, w=w: self.rotation(m, w)) for m, w in movers()],
            "position+rotation": lambda: [(lambda m=m, w=w, pos=pos: self.rotation(m, w, pos))
                                          for pos in rng.permutation(["on_support", "near", "left_of", "right_of",
                                                                      "in_front_of", "behind"])
                                          for m, w in movers()[:2]],
            "pattern": lambda: [(lambda m=m, w=w: self.pattern(m, w))
                                for m, w in sorted(movers(), key=lambda mw: "spare" not in mw[0].gt.get("tags", []))],
            "referring": lambda: [(lambda m=m, w=w, r=r, rel=rel: self.level0(m, r, rel, w, "referring"))
                                  for mode in rng.permutation(["colour", "size", "place", "order"])
                                  for m in self.movables
                                  for w in [(refer(m, self.scene, str(mode), self.choose), str(mode))]
                                  if w[0] for rel in rng.permutation(l0)[:2]
                                  for r in [self.scene[j] for j in rng.permutation(len(self.scene))][:2]],
        }
        for category in CATEGORIES:
            got = 0
            tries = attempts[category]()
            for attempt in tries[:MAX_ATTEMPTS]:
                if got >= quotas.get(category, 0):
                    break
                if attempt():
                    got += 1
            if category == "pattern" and got and got < quotas["pattern"]:
                # a second phrasing of a pattern goal is a separate episode (the scene has one pattern)
                for attempt in tries[:20]:
                    if got >= quotas["pattern"]:
                        break
                    if attempt():
                        got += 1
        return self.episodes


def generate_episodes(gt: dict[str, Any], info: dict[str, Any], scene_id: str,
                      quotas: dict[str, int] | None = None) -> list[Episode]:
    """The episodes of one generated scene (its ground truth as the scanner writes it)."""
    from dream2real.benchmark.open.physics import Settler

    with Settler(gt) as settler:
        return Generator(gt, info, scene_id, settler).run(quotas)
