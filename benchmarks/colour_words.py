"""How often the weight-free colour words name an object's colour (run on demand, not a unit test).

EVALUATION CODE. Reads bench folders of the open suite (``dream2real bench --split dev --perception
oracle-labels,basic-labels --out DIR``): for every scan with both a basic and an oracle scene model, each
perceived object is matched to its simulated object through the oracle model (same segmentation, so the same
ids), and its colour words (as the basic labeller measures them) are compared with the word for the colour
the scene file gives the object (its albedo, named by the same colour bins under white light). Reported: how
often the first measured word is that word, and how often it is among the measured words, with the white
balance of perception/colour.py and, for comparison, the pooled estimate it had before surfaces were judged
one by one, and none at all.

    python benchmarks/colour_words.py /tmp/bench_dev [/tmp/bench_dev2 ...] [--misses]
"""

from __future__ import annotations

import argparse
import glob
import json
from collections import Counter
from pathlib import Path

import numpy as np
import yaml


def _models(scan: Path) -> dict[str, Path]:
    """label source -> model folder, for the scan's cached scene models."""
    out = {}
    for p in [scan / "scene_model" / "model.json", *scan.glob("scene_models/*/model.json")]:
        if p.is_file():
            objs = json.loads(p.read_text())["objects"]
            if objs:
                out.setdefault(objs[0].get("label_source", ""), p.parent)
    return out


def _albedos(root: Path, scene: str) -> dict[str, list[float]]:
    files = glob.glob(str(root / "suite" / "*" / "scenes" / f"{scene}.yaml"))
    if not files:
        return {}
    data = yaml.safe_load(Path(files[0]).read_text())
    return {o["name"]: o["shape"]["color"] for o in data["objects"] if o.get("shape", {}).get("color")}


def main() -> None:
    from dream2real.perception.colour import colour_words, object_colours, white_balance, white_level
    from dream2real.perception.model import SceneModel

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("bench", type=Path, nargs="+")
    ap.add_argument("--misses", action="store_true", help="list the (true word, measured words) missed")
    args = ap.parse_args()
    tally: Counter = Counter()
    misses: Counter = Counter()
    for root in args.bench:
        for scan in sorted((root / "scans").iterdir()):
            models = _models(scan)
            if "basic" not in models or "oracle" not in models:
                continue
            names = {o["id"]: o["name"] for o in json.loads((models["oracle"] / "model.json").read_text())["objects"]}
            albedo = _albedos(root, scan.name.split("-seed")[0])
            model = SceneModel.load(models["basic"], scan)
            surfaces = [o.colors for o in [model.support, *model.objects] if len(o.colors)]
            pooled = np.concatenate(surfaces)
            balances = {"now": white_balance(pooled, surfaces), "pooled": white_balance(pooled),
                        "none": np.ones(3)}
            for o in model.objects:
                base = names.get(o.id, "").rstrip("0123456789 ")
                if base not in albedo:
                    continue
                truth = str(colour_words(np.array([albedo[base]]), 0.75)[0])
                for tag, gains in balances.items():
                    got = object_colours(o, gains, white_level(pooled, gains))
                    tally[tag, "objects"] += 1
                    tally[tag, "first"] += got[:1] == [truth]
                    tally[tag, "among"] += truth in got
                    if tag == "now" and got[:1] != [truth]:
                        misses[truth, tuple(got)] += 1
    for tag in ("now", "pooled", "none"):
        n, first, among = tally[tag, "objects"], tally[tag, "first"], tally[tag, "among"]
        print(f"{tag:7s} {n} objects: first word right {first} ({100 * first / max(n, 1):.1f} %), "
              f"among the words {among} ({100 * among / max(n, 1):.1f} %)")
    if args.misses:
        for (truth, got), k in misses.most_common():
            print(f"  {k:3d}  {truth:7s} measured {', '.join(got)}")


if __name__ == "__main__":
    main()
