"""``dream2real name``: say what the objects of a perceived scan are, for every later command."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "name"
HELP = "name objects of a perceived scan by id (as shown by perceive and in overview.png): kept with the scan"
DESCRIPTION = (HELP + ". Example: dream2real name SCAN 3=\"green mug\" 5=bowl. The names go to SCAN/names.json "
               "and into the scene model; parse, imagine, demo and view use them. With no ID=NAME, lists the objects.")
ORDER = 31


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scan", type=Path, help="scan folder with a scene model (run `dream2real perceive` first)")
    parser.add_argument("names", nargs="*", metavar="ID=NAME", help="an object's id and its name, e.g. 3=\"green mug\"")
    parser.add_argument("--clear", type=int, action="append", default=[], metavar="ID",
                        help="take back the name given to object ID (perception's name returns); repeatable")


def _table(model) -> None:
    rows = [("id", "name", "source", "perception's description")]
    for o in model.objects:
        rows.append((str(o.id), o.name, o.label_source or "-", o.description))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for k, r in enumerate(rows):
        print("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip())
        if k == 0:
            print("  ".join("-" * w for w in widths))


def run(args: argparse.Namespace) -> int:
    from dream2real.perception.names import name_objects, parse_assignments
    from dream2real.perception.pipeline import CACHE_DIR, save_overview
    from dream2real.pipeline import Pipeline
    from dream2real.scan.format import load_scan

    assign = parse_assignments(args.names)
    scan_dir = Path(args.scan)
    folder = scan_dir / CACHE_DIR
    from dream2real.utils.io import require_dir

    require_dir(scan_dir, "scan folder", "give a perceived scan folder")
    if not (folder / "model.json").is_file():
        from dream2real.errors import UserError

        raise UserError(f"{scan_dir} has no scene model yet; run `dream2real perceive {scan_dir}` first and look at "
                        f"{folder / 'overview.png'} for the ids")
    model = Pipeline().perceive(scan_dir)
    if not assign and not args.clear:
        _table(model)
        return 0
    names = name_objects(scan_dir, model, assign, args.clear)
    model.save_meta(folder, atomic=True)
    save_overview(model, load_scan(scan_dir), folder / "overview.png")
    for oid in sorted(assign):
        o = model.object(oid)
        print(f"object {oid}: {o.name} (perceived as: {o.extra.get('perceived', {}).get('name', o.name)})")
    for oid in args.clear:
        print(f"object {oid}: name taken back, now {model.object(oid).name}")
    print(f"{len(names)} name(s) kept in {scan_dir / 'names.json'}; objects: {folder / 'objects.json'}")
    return 0
