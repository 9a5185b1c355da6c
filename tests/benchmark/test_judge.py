"""Which success region judges an instruction outside the benchmark (execute, demo): one registry for both."""

from __future__ import annotations

from dream2real.benchmark.judge import success_for
from dream2real.benchmark.tasks import builtin_tasks

OBJECTS = [{"name": "bowl", "description": "a blue and white bowl"}, {"name": "apple", "description": "a red apple"}]


def test_a_builtin_task_of_the_same_scene_uses_its_task_file_region():
    task = next(t for t in builtin_tasks() if t.name == "apple-in-bowl")
    movable, success = success_for("Put the apple inside the blue and white bowl.", {"scene": task.scene,
                                                                                      "objects": OBJECTS})
    assert movable == task.movable and success == task.success


def test_other_wordings_are_read_into_the_same_region_types():
    gt = {"scene": "my-scene", "objects": OBJECTS}
    assert success_for("put the apple inside the blue and white bowl", gt) == (None, {"type": "inside",
                                                                                      "container": "bowl"})
    assert success_for("put the apple next to that bowl", gt) == (None, {"type": "beside", "reference": "bowl"})
    assert success_for("dance", gt) is None
    assert success_for("put it inside the piano", gt) is None  # names nothing in the scene
    assert success_for(None, gt) is None


def test_relations_that_start_with_in_are_not_read_as_inside():
    gt = {"scene": "my-scene", "objects": [*OBJECTS, {"name": "book", "description": "a green book"}]}
    # "in between the bowl and the book" is not "inside the bowl" (a glass beside a metal box was judged
    # outside "the metal box" after being placed between it and a book): no region, rather than a wrong one
    assert success_for("place the apple in between the bowl and the book", gt) is None
    assert success_for("put the apple in front of the bowl", gt) is None
    assert success_for("put the apple in the bowl", gt) == (None, {"type": "inside", "container": "bowl"})
