"""Everyday nouns on the shared real RGB-D frames (run on demand, not a unit test).

Each of the four frames in ../shared/data/real-tabletop is perceived as a one-frame scan with the weight-free
back-ends (geometric segmentation, basic labels), and each noun phrase a person would use for the objects
there ("the mug", "the tomato can", ...) is grounded against what perception measured. Which object a
perceived one is comes from the hand-read pixel table of tests/perception/test_real.py (evaluation only).
Each outcome is one of: right; refused, listing it; refused without listing it; refused, none there; wrong
(another object chosen); wrong, none there (an object chosen for a noun no object in the frame is).

    python benchmarks/real_frame_nouns.py [--frames 0 1 2 3] [--data DIR] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the pixel table and the frame importer live with the tests

# phrase -> the objects of the frames it may mean (a person's reading)
MEANS: dict[str, set[str]] = {
    "the mug": {"blue mug", "white mug"}, "the blue mug": {"blue mug"}, "the white mug": {"white mug"},
    "the cup": {"blue mug", "white mug"}, "the bowl": {"teal bowl", "white bowl"}, "the teal bowl": {"teal bowl"},
    "the white bowl": {"white bowl"}, "the can": {"pepper can", "tomato can", "meat tin"},
    "the tin": {"meat tin", "tomato can", "pepper can"}, "the tomato can": {"tomato can"},
    "the box": {"cracker box"}, "the cracker box": {"cracker box"}, "the bottle": {"mustard", "water bottle"},
    "the mustard bottle": {"mustard"}, "the drill": {"drill"}, "the water bottle": {"water bottle"},
}


def frame_outcomes(data: Path, index: int, work: Path) -> list[dict]:
    from tests.perception.conftest import real_frame_scan
    from tests.perception.test_real import OBJECTS, _label_at

    from dream2real.errors import UserError
    from dream2real.language.grounding import GROUND_STOP, Grounder
    from dream2real.language.objects import objects_from_data
    from dream2real.language.text import content_words, tokenize
    from dream2real.perception import PerceptionConfig, build_scene_model
    from dream2real.scan.format import load_scan

    scan = load_scan(real_frame_scan(data, index, work / f"frame{index}"))
    model = build_scene_model(scan, PerceptionConfig(labels="basic", voxel_size=0.006))
    lab = model.labels[0].astype(np.int32)
    truth: dict[int, set[str]] = {}
    for name, pixels in OBJECTS[index].items():
        for u, v in pixels:
            truth.setdefault(_label_at(lab, u, v), set()).add(name)
    objects = objects_from_data(model.summaries())
    grounder = Grounder(objects)
    seen = {n for names in truth.values() for n in names}
    rows = []
    for phrase, means in MEANS.items():
        present = seen & means
        try:
            got = grounder.one(phrase, content_words(tokenize(phrase), GROUND_STOP))
            chosen = set().union(*[truth.get(i, {"?"}) for i in got.ids])
            outcome = ("right" if chosen & means else "wrong") if present else "wrong, none there"
            detail = f"{', '.join(sorted(chosen))} ({got.score:.2f})"
        except UserError as e:
            msg = str(e).split("; objects")[0]
            listed = {n for o in objects if f"{o.name} (" in msg for n in truth.get(o.id, set())}
            if not present:
                outcome = "refused, none there"
            elif "ambiguous" in msg or "could each" in msg:
                outcome = "refused, listing it" if listed & present else "refused without listing it"
            else:
                outcome = "refused without listing it"
            detail = msg[:160]
        rows.append({"frame": index, "phrase": phrase, "outcome": outcome, "detail": detail})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, nargs="+", default=[0, 1, 2, 3])
    ap.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data" / "real-tabletop")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    if not (args.data / "camera_params.json").is_file():
        sys.exit(f"error: no real frames at {args.data}; pass --data DIR (the folder with camera_params.json)")
    rows: list[dict] = []
    with tempfile.TemporaryDirectory() as tmp:
        for index in args.frames:
            rows += frame_outcomes(args.data, index, Path(tmp))
    for r in rows:
        print(f"frame {r['frame']}  {r['phrase']:<20} {r['outcome']:<28} {r['detail']}")
    tally = Counter(r["outcome"] for r in rows)
    print("; ".join(f"{k}: {v}" for k, v in sorted(tally.items(), key=lambda kv: -kv[1])))
    if args.json:
        args.json.write_text(json.dumps({"rows": rows, "tally": dict(tally)}, indent=2) + "\n")


if __name__ == "__main__":
    main()
