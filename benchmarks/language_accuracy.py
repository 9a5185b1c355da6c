"""Accuracy of the rules instruction parser on the test corpus (tests/language/corpus.yaml).

    python benchmarks/language_accuracy.py [--parser rules] [--verbose]

Prints the share of instructions whose movable and relevant objects are both
right, the relation accuracy, and how many of the must-fail instructions were
refused with the right kind of error.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import yaml

from dream2real.language import AmbiguityError, GroundingError, InstructionError, objects_from_data, parse_instruction

CORPUS = Path(__file__).resolve().parents[1] / "tests" / "language" / "corpus.yaml"
ERROR_KINDS = {"not_found": GroundingError, "ambiguous": AmbiguityError, "instruction": InstructionError}


def load_corpus(path: Path = CORPUS) -> tuple[dict[str, list], list[dict[str, Any]]]:
    data = yaml.safe_load(path.read_text())
    scenes = {name: objects_from_data(objs, f"scene {name}") for name, objs in data["scenes"].items()}
    return scenes, data["cases"]


def _kind(name: str) -> str:
    return [w for w in name.split() if not w.isdigit()][-1]


def expected_relevant(case: dict[str, Any], objects: list) -> set[str]:
    rel = case["relevant"]
    if rel == "*others":  # every object but the movable
        return {o.name for o in objects if o.name != case["movable"]}
    if rel == "*like":  # every other object of the movable's kind ("ball")
        return {o.name for o in objects if o.name != case["movable"] and _kind(o.name) == _kind(case["movable"])}
    return set(rel)


def expected_references(case: dict[str, Any], objects: list) -> set[str]:
    """The relation's references: the relevant objects unless the case names the pattern's members."""
    return set(case["references"]) if "references" in case else expected_relevant(case, objects)


def evaluate(parser: str = "rules", verbose: bool = False, **cfg) -> dict[str, Any]:
    scenes, cases = load_corpus()
    n_ok = n_rel = n_pos = n_err_ok = n_err = 0
    failures: list[str] = []
    t0 = time.perf_counter()
    for case in cases:
        objects = scenes[case["scene"]]
        want_error = case.get("error")
        try:
            spec = parse_instruction(case["text"], objects, parser=parser, **cfg)
        except InstructionError as exc:
            if want_error:
                n_err += 1
                kind = ERROR_KINDS[want_error]
                # "not found" must not be reported as the narrower "ambiguous"
                ok = isinstance(exc, kind) and not (want_error == "not_found" and isinstance(exc, AmbiguityError))
                n_err_ok += ok
                if not ok:
                    failures.append(f"[{case['scene']}] {case['text']!r}: expected {want_error}, got "
                                    f"{type(exc).__name__}: {exc}")
            else:
                n_pos += 1
                failures.append(f"[{case['scene']}] {case['text']!r}: unexpected {type(exc).__name__}: {exc}")
            continue
        d = spec.to_dict()
        if want_error:
            n_err += 1
            failures.append(f"[{case['scene']}] {case['text']!r}: expected {want_error}, got "
                            f"{d['movable']} -> {d['relevant']} ({d['relation']['type'] if d['relation'] else None})")
            continue
        n_pos += 1
        ok = d["movable"] == case["movable"] and set(d["relevant"]) == expected_relevant(case, objects)
        rel_ok = (d["relation"] is not None and d["relation"]["type"] == case["relation"]
                  and set(d["relation"]["references"]) == expected_references(case, objects))
        n_ok += ok
        n_rel += rel_ok
        if not (ok and rel_ok):
            failures.append(f"[{case['scene']}] {case['text']!r}: got {d['movable']} -> {d['relevant']} "
                            f"({d['relation']['type'] if d['relation'] else None}); want {case['movable']} -> "
                            f"{case['relevant']} ({case['relation']})")
        elif verbose:
            print(f"ok  [{case['scene']}] {case['text']!r}: {d['goal_caption']!r} / {d['normalising_caption']!r}"
                  + (f"  warnings: {d['warnings']}" if d["warnings"] else ""))
    elapsed = time.perf_counter() - t0
    return {"cases": len(cases), "positive": n_pos, "objects_correct": n_ok, "relation_correct": n_rel,
            "errors": n_err, "errors_correct": n_err_ok,
            "accuracy": n_ok / max(n_pos, 1), "relation_accuracy": n_rel / max(n_pos, 1),
            "error_accuracy": n_err_ok / max(n_err, 1), "failures": failures,
            "ms_per_instruction": 1000 * elapsed / max(len(cases), 1)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--parser", default="rules")
    ap.add_argument("--verbose", action="store_true")
    args = ap.parse_args(argv)
    r = evaluate(args.parser, args.verbose)
    for f in r["failures"]:
        print("FAIL", f)
    print(f"instructions: {r['cases']} ({r['positive']} to parse, {r['errors']} to refuse)")
    print(f"movable + relevant correct: {r['objects_correct']}/{r['positive']} = {100 * r['accuracy']:.1f}%")
    print(f"relation + references right: {r['relation_correct']}/{r['positive']} = "
          f"{100 * r['relation_accuracy']:.1f}%")
    print(f"refused with the right error: {r['errors_correct']}/{r['errors']} = {100 * r['error_accuracy']:.1f}%")
    print(f"time: {r['ms_per_instruction']:.2f} ms per instruction")
    return 0


if __name__ == "__main__":
    sys.exit(main())
