"""EVALUATION CODE (privileged): did the executed rearrangement succeed?

This module reads the simulator's ground truth (``scene.json`` / the simulated
bodies' true geometry). Nothing in the pipeline that decides what the robot does
may import it; only scoring after the fact.

- :func:`pose_error` (in :mod:`dream2real.execution.pick_place`) compares the
  achieved pose with the goal pose, for any task.
- :func:`success_region` maps a task to a ground-truth region test. The
  benchmark's per-task regions are registered in :data:`SUCCESS_REGIONS` by the
  benchmark code; the generic ones here cover "inside <receptacle>" and
  "beside <reference>" from the receptacle's true geometry.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from dream2real.registry import Registry

if TYPE_CHECKING:
    from dream2real.sim.world import SimWorld


@dataclass
class RegionResult:
    inside: bool
    region: str
    detail: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        return {"inside": bool(self.inside), "region": self.region, **self.detail}


# a region test: (world after execution, the moved object's name) -> RegionResult
RegionTest = Callable[["SimWorld", str], RegionResult]
SUCCESS_REGIONS: Registry[RegionTest] = Registry("success region")


def inside_receptacle(receptacle: str, shrink: float = 0.005) -> RegionTest:
    """Object's centre within the receptacle's true footprint and below its rim, resting on or in it."""

    def test(world: SimWorld, movable: str) -> RegionResult:
        lo, hi = world.object_aabb(receptacle)
        olo, ohi = world.object_aabb(movable)
        c = 0.5 * (olo + ohi)
        in_xy = bool(np.all(c[:2] >= lo[:2] + shrink) and np.all(c[:2] <= hi[:2] - shrink))
        below_rim = bool(olo[2] < hi[2])  # its bottom is under the rim: in it, not on top of something else
        return RegionResult(in_xy and below_rim, f"inside {receptacle}",
                            {"object_centre": np.round(c, 4).tolist(), "receptacle_aabb":
                             [np.round(lo, 4).tolist(), np.round(hi, 4).tolist()]})

    return test


def beside(reference: str, max_gap: float = 0.10) -> RegionTest:
    """Object on the table next to the reference (footprints within ``max_gap``, not overlapping)."""

    def test(world: SimWorld, movable: str) -> RegionResult:
        lo, hi = world.object_aabb(reference)
        olo, ohi = world.object_aabb(movable)
        gap = np.maximum(np.maximum(lo[:2] - ohi[:2], olo[:2] - hi[:2]), 0.0)
        dist = float(np.linalg.norm(gap))
        overlap = bool(np.all(gap == 0))
        on_table = bool(olo[2] < 0.01)
        return RegionResult((not overlap) and dist <= max_gap and on_table, f"beside {reference}",
                            {"gap_m": round(dist, 4), "on_table": on_table})

    return test


_RELATIONS = {"inside": inside_receptacle, "in": inside_receptacle, "into": inside_receptacle,
              "beside": beside, "next to": beside, "near": beside}


def _match_object(phrase: str, gt: dict[str, Any]) -> str | None:
    words = set(re.findall(r"[a-z]+", phrase.lower())) - {"the", "a", "an", "and", "of", "that", "this"}
    best, score = None, 0
    for o in gt.get("objects", []):
        name_words = set(re.findall(r"[a-z]+", o["name"].lower()))
        desc_words = set(re.findall(r"[a-z]+", o.get("description", "").lower()))
        s = 2 * len(words & name_words) + len(words & desc_words)
        if s > score:
            best, score = o["name"], s
    return best


def success_region(task_name: str, gt: dict[str, Any] | None = None) -> RegionTest | None:
    """The ground-truth region test of a task: a registered one, else parsed from the task's wording.

    ``task_name`` is a benchmark task id registered in :data:`SUCCESS_REGIONS` or an
    instruction like "put the apple inside the blue and white bowl"; ``gt`` (the
    scan's scene.json) resolves the reference object. Returns None when undefined.
    """
    if task_name in SUCCESS_REGIONS:
        return SUCCESS_REGIONS.get(task_name)
    if gt is None:
        return None
    text = task_name.lower()
    for rel in sorted(_RELATIONS, key=len, reverse=True):
        m = re.search(rf"\b{rel}\b(.*)$", text)
        if m:
            ref = _match_object(m.group(1), gt)
            return _RELATIONS[rel](ref) if ref else None
    return None


def evaluate_region(world: SimWorld, movable_body: int, task_name: str | None,
                    gt: dict[str, Any] | None) -> dict[str, Any] | None:
    """Apply the task's success region to the object the robot actually moved (found by its body)."""
    if not task_name:
        return None
    test = success_region(task_name, gt)
    if test is None:
        return None
    names = [n for n, o in world.objects.items() if o.body == movable_body]
    if not names:
        return None
    return test(world, names[0]).to_dict()
