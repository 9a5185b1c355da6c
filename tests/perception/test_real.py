"""The shared real RGB-D frames (skipped when absent): one-frame scans, camera at the origin.

Overview images go to ``$DREAM2REAL_OVERVIEW_DIR`` when set (else the test's tmp folder) so a
person can judge them.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from dream2real.perception import PerceptionConfig, build_scene_model
from dream2real.perception.geometry import edges_blurred, find_support, make_view
from dream2real.perception.pipeline import save_overview
from dream2real.scan.format import load_scan
from tests.perception.conftest import real_frame_scan

# What a person sees in each frame: for every object resting on the table, one or more pixels (u, v) on it,
# read off the colour images (several for objects made of differently coloured or separately seen parts: a
# drill's body and battery, a mug and its handle). Each object must be found as one perceived object, and no
# perceived object may cover pixels of two of them. The frames differ in the objects present and in how
# they touch:
#   0: ten objects standing apart (mustard bottle, drill, blue mug, pepper can, white mug, cracker box,
#      meat tin, teal bowl, white bowl, tomato can);
#   1: the same objects, the tomato can right behind the blue mug;
#   2: the drill lying against the cracker box, a pepper can standing inside the teal bowl, the tomato can
#      standing on the meat tin (nine objects);
#   3: frame 2's layout plus a translucent water bottle, the blue mug turned.
OBJECTS: dict[int, dict[str, list[tuple[int, int]]]] = {
    0: {"mustard": [(285, 110)], "drill": [(365, 135), (345, 175)], "blue mug": [(205, 190), (200, 165)],
        "pepper can": [(175, 265)], "white mug": [(300, 250), (338, 240)], "cracker box": [(500, 240)],
        "meat tin": [(75, 305)], "teal bowl": [(230, 420), (230, 340)], "white bowl": [(400, 340), (372, 372)],
        "tomato can": [(540, 365)]},
    1: {"tomato can": [(170, 185)], "blue mug": [(222, 225)], "pepper can": [(155, 240)], "mustard": [(280, 180)],
        "drill": [(385, 170)], "white mug": [(325, 275), (365, 262)], "cracker box": [(480, 320)],
        "meat tin": [(70, 315)], "teal bowl": [(150, 330)], "white bowl": [(300, 420)]},
    2: {"cracker box": [(260, 70)], "mustard": [(190, 150)], "tomato can": [(145, 180)], "meat tin": [(155, 260)],
        "drill": [(380, 125), (400, 178)], "blue mug": [(480, 135)], "teal bowl": [(275, 220), (322, 252)],
        "pepper can": [(310, 210)], "white bowl": [(420, 250)]},
    3: {"cracker box": [(260, 70)], "mustard": [(190, 150)], "tomato can": [(145, 180)], "meat tin": [(155, 260)],
        "drill": [(380, 125), (400, 178)], "blue mug": [(485, 120)], "water bottle": [(530, 200), (565, 45),
                                                                                       (553, 209)],
        "teal bowl": [(275, 220)], "pepper can": [(310, 210)], "white bowl": [(420, 260)]},
}
# The tomato can standing on the meat tin (frames 2 and 3) shows neither a depth step nor a colour change where
# its bottom rim rests on the tin's lid; the segmenter tells it apart as an object standing on another (the tin's
# lid is a flat ledge at its foot), see fragments.py.
# Known limitations, not asserted:
# - the drill lying down (frames 2 and 3): its battery pack meets the black handle at a concave crease with a
#   colour change, what two touching objects show, and is a second object.
# The translucent water bottle (frame 3): the sensor reads through it above its foot, which is seen apart and
# folded into it as the piece right under it (associate.py, join_feet).
ALLOWED_MERGES: dict[int, set[frozenset[str]]] = {}
ALLOWED_SPLITS: dict[int, set[str]] = {2: {"drill"}, 3: {"drill"}}
# Objects found, per frame: the named ones, less the allowed merges, plus the allowed splits and at most one
# more (frame 3: a piece of the cart beyond the table's far edge, seen just above it).
COUNTS = {0: (10, 10), 1: (10, 10), 2: (9, 11), 3: (10, 12)}
# (upper, lower): an object standing on another (a tomato can is about 10 cm tall)
STACKED = {2: [("tomato can", "meat tin")], 3: [("tomato can", "meat tin")]}


def _overview_dir(tmp_path: Path) -> Path:
    out = Path(os.environ.get("DREAM2REAL_OVERVIEW_DIR", tmp_path))
    out.mkdir(parents=True, exist_ok=True)
    return out


def _label_at(lab: np.ndarray, u: int, v: int) -> int:
    """The object most of the 5x5 window around (u, v) belongs to (0: none)."""
    win = lab[v - 2:v + 3, u - 2:u + 3].ravel()
    win = win[win > 0]
    return int(np.bincount(win).argmax()) if len(win) else 0


@pytest.mark.parametrize("index", [0, 1, 2, 3])
def test_real_frame_separates_the_objects_on_the_table(real_tabletop_dir, tmp_path, index):
    scan = load_scan(real_frame_scan(real_tabletop_dir, index, tmp_path / "s"))
    view = make_view(0, scan.rgb(0), scan.depth(0), scan.poses[0], scan.intrinsics)
    sup = find_support(view, 0.004)
    assert sup.plane[3] > 0  # normal toward the camera at the origin
    assert sup.plane[1] < -0.5  # y is down in camera axes: the table's up is -y-ish
    assert edges_blurred(scan.depth(0))  # a real sensor: the blurred-edge cues are on

    model = build_scene_model(scan, PerceptionConfig(labels="basic", voxel_size=0.006))
    out = _overview_dir(tmp_path)
    assert save_overview(model, scan, out / f"real-tabletop-{index:06d}-overview.png").is_file()
    lab = model.labels[0].astype(np.int32)

    owner: dict[int, set[str]] = {}
    for name, pixels in OBJECTS[index].items():
        ids = {_label_at(lab, u, v) for u, v in pixels}
        assert 0 not in ids, f"frame {index}: {name} not found"
        assert len(ids) == 1 or name in ALLOWED_SPLITS.get(index, set()), f"frame {index}: {name} is in pieces"
        for i in ids:
            owner.setdefault(i, set()).add(name)
    merged = [names for names in owner.values() if len(names) > 1
              and frozenset(names) not in ALLOWED_MERGES.get(index, set())]
    assert not merged, f"frame {index}: one object covers {merged}"
    lo, hi = COUNTS[index]
    assert lo <= len(model.objects) <= hi, len(model.objects)
    # the table and the floor are not objects
    sizes = np.bincount(lab.ravel(), minlength=len(model.objects) + 1)[1:]
    assert sizes.max() < 0.15 * lab.size
    for o in model.objects:
        assert o.sdf is not None and len(o.points) > 0
        assert float(np.max(o.size)) < 0.5
    # an object standing on another is described there, and as tall as it is (its solid, carved down past the
    # lid it hides, does not reach the table)
    by_id = {o.id: o for o in model.objects}
    for upper, lower in STACKED.get(index, ()):
        d = by_id[_label_at(lab, *OBJECTS[index][upper][0])].extra["describe"]
        below = by_id[_label_at(lab, *OBJECTS[index][lower][0])].name
        assert d["place"] == f"on the {below}" and 0.08 < d["height"] < 0.13, (upper, d["place"], d["height"])
    # one view of the teal bowl: a stretch of its rim is hidden or seen edge-on, its inside still enclosed
    teal = next(o for o in model.objects if o.id == _label_at(lab, *OBJECTS[index]["teal bowl"][0]))
    assert teal.extra["describe"]["shape"] == "bowl", teal.extra["describe"]
    # the cracker box, seen on two of its sides (and cut by the border in one frame), is a box: its sides are
    # planes at right angles, whatever one view's carving made of its footprint
    box = by_id[_label_at(lab, *OBJECTS[index]["cracker box"][0])]
    assert box.extra["describe"]["shape"] == "box", box.extra["describe"]


# what a person calls the colour of objects in frame 0 whose colour the camera shows plainly (the mustard
# bottle reads orange in this camera's image, and the dark-blue mug near black: not asserted)
COLOURS = {"white bowl": "white", "teal bowl": "teal", "cracker box": "red", "drill": "red", "white mug": "white"}


def test_real_frame_objects_are_described_in_the_colours_a_person_sees(real_tabletop_dir, tmp_path):
    from dream2real.perception.describe import Description

    scan = load_scan(real_frame_scan(real_tabletop_dir, 0, tmp_path / "s"))
    model = build_scene_model(scan, PerceptionConfig(labels="basic", voxel_size=0.006))
    lab = model.labels[0].astype(np.int32)
    by_id = {o.id: o for o in model.objects}
    for name, colour in COLOURS.items():
        oid = _label_at(lab, *OBJECTS[0][name][0])
        d = Description.from_dict(by_id[oid].extra["describe"])
        assert d.colours[0] == colour, f"{name}: {d.colours}"
        assert by_id[oid].name.startswith(colour) and by_id[oid].label_source == "basic"
