"""Task files load and validate; bad task files and names give one-line errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from dream2real.benchmark.success import TaskError
from dream2real.benchmark.tasks import builtin_tasks, load_task_file, select_tasks


def test_builtin_tasks_are_the_papers_ten() -> None:
    tasks = builtin_tasks(check=True)
    assert [t.scene for t in tasks].count("shopping") == 5
    assert {t.scene for t in tasks} == {"shopping", "pool", "pool-x", "shelf"}
    assert len(tasks) == 10
    repeats = {t.scene: t.repeats for t in tasks}
    assert repeats == {"shopping": 7, "pool": 5, "pool-x": 5, "shelf": 10}


def test_select_by_task_scene_and_file(tmp_path: Path) -> None:
    assert [t.name for t in select_tasks(["pool-x"])] == ["pool-x"]  # a task name wins over the scene name
    assert len(select_tasks(["shelf"])) == 3
    assert len(select_tasks(None)) == 10
    f = tmp_path / "mine.yaml"
    f.write_text("scene: shopping\nrepeats: 2\ntasks:\n"
                 "  - {name: orange-in-basket, instruction: put the orange in the basket, movable: orange,\n"
                 "     success: {type: inside, container: basket}}\n")
    mine = select_tasks([str(f), "apple-in-bowl"])
    assert [t.name for t in mine] == ["orange-in-basket", "apple-in-bowl"]
    assert mine[0].repeats == 2


@pytest.mark.parametrize("body, needle", [
    ("tasks: []", "non-empty"),
    ("scene: shopping\ntasks:\n  - {name: a, instruction: x, movable: pear, success: {type: inside, container: bowl}}",
     "no object 'pear'"),
    ("scene: shopping\ntasks:\n  - {name: a, instruction: x, movable: apple, success: {type: inside, container: sink}}",
     "container 'sink'"),
    ("scene: shopping\ntasks:\n  - {name: a, instruction: x, movable: apple, success: {type: teleport}}",
     "success needs a 'type'"),
    ("scene: shopping\ntasks:\n  - {name: a, instruction: x, movable: apple, success: {type: inside, bowl: 1}}",
     "no parameter"),
    ("scene: shopping\ntasks:\n  - {name: a, movable: apple, success: {type: inside, container: bowl}}",
     "missing 'instruction'"),
    ("tasks: [", "not valid YAML"),
])
def test_bad_task_files(tmp_path: Path, body: str, needle: str) -> None:
    f = tmp_path / "bad.yaml"
    f.write_text(body)
    with pytest.raises(TaskError, match=needle.replace("(", r"\(")):
        load_task_file(f)


def test_unknown_task_name() -> None:
    with pytest.raises(TaskError, match="unknown task 'apple-on-moon'"):
        select_tasks(["apple-on-moon"])
