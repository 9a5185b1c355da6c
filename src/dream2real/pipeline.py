"""The one pipeline every entry point drives: scan -> perceive -> parse -> imagine -> execute.

The CLI commands, the demo and the benchmark all build a :class:`Pipeline` from a
:class:`~dream2real.config.Dream2RealConfig` and call its stages, so how a scene model
becomes the parser's object list, which model of a scan is used, and what a run folder
records are written once, here.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from dream2real.config import Dream2RealConfig
from dream2real.utils import config as config_tree

if TYPE_CHECKING:
    from dream2real.imagination import ImagineResult
    from dream2real.language import ObjectInfo, TaskSpec
    from dream2real.perception import SceneModel

CONFIG_FILE = "config.yaml"  # in every run folder: the whole tree the run used, and its inputs


@dataclass
class Plan:
    """What the pipeline decided for one instruction: the model it used, the task, the goal, and the seconds."""

    model: SceneModel
    task: TaskSpec
    result: ImagineResult
    timings: dict[str, float] = field(default_factory=dict)


def scene_objects(model: SceneModel) -> list[ObjectInfo]:
    """The scene model's objects as the language stage sees them.

    The same records as ``SCAN/scene_model/objects.json`` (rounded the same way), so ``dream2real parse``
    on that file and every other command ground an instruction identically.
    """
    from dream2real.language import objects_from_data

    return objects_from_data(model.summaries(), "the scene model's objects")


class Pipeline:
    """The stages, configured once.

    ``chosen`` holds the dotted config paths the user set (flags, ``--set``, a ``--config`` file). When
    none is under ``perception.``, :meth:`perceive` uses the scan's perceived model whatever options built
    it; otherwise it uses (or builds, beside the scan's model) the model of the chosen options.
    """

    def __init__(self, config: Dream2RealConfig | None = None, chosen: Iterable[str] = ()) -> None:
        self.config = config or Dream2RealConfig()
        self.chosen = set(chosen)
        for device in (self.config.perception.device, self.config.imagination.clip.device):
            if device not in ("auto", "cpu"):  # a device asked for must exist, whichever stage would use it
                from dream2real.imagination.scorers import resolve_device

                resolve_device(device)

    @property
    def perception_chosen(self) -> bool:
        return any(p == "perception" or p.startswith("perception.") for p in self.chosen)

    # ------------------------------------------------------------------ stages
    def perceive(self, scan: Path, rebuild: bool = False) -> SceneModel:
        """The scan's scene model (see :func:`dream2real.perception.load_or_build` for which one)."""
        from dream2real.perception import load_or_build
        from dream2real.perception.pipeline import cached_config

        cfg = self.config.perception if self.perception_chosen else None
        model = load_or_build(Path(scan), cfg, rebuild=rebuild)
        # record the options that really built the model, so the run's config.yaml reproduces it
        used = cached_config(model.config)
        if used is not None:
            used.device = self.config.perception.device
            self.config.perception = used
            self.chosen.add("perception")
        return model

    def parse(self, model: SceneModel, instruction: str) -> TaskSpec:
        from dream2real.frame import ViewFrame
        from dream2real.language import parse_instruction

        lang = self.config.language
        return parse_instruction(instruction, scene_objects(model), parser=lang.parser,
                                 view=ViewFrame.from_poses(model.poses), **lang.options())

    def imagine(self, model: SceneModel, task: TaskSpec, predictor: Callable[..., Any] | None = None,
                show_progress: bool | None = None) -> ImagineResult:
        """Dream2Real's imagination, or a plug-in ``predictor(model, task, cfg)`` (a benchmark baseline)."""
        if predictor is not None:
            return predictor(model, task, self.config.imagination)
        from dream2real.imagination import imagine

        return imagine(model, task, self.config.imagination, show_progress=show_progress)

    def plan(self, scan: Path, instruction: str, rebuild: bool = False,
             predictor: Callable[..., Any] | None = None) -> Plan:
        """perceive -> parse -> imagine, timed."""
        t0 = time.perf_counter()
        model = self.perceive(scan, rebuild=rebuild)
        t1 = time.perf_counter()
        task = self.parse(model, instruction)
        t2 = time.perf_counter()
        result = self.imagine(model, task, predictor)
        timings = {"scene_model": t1 - t0, "parse": t2 - t1, **result.timings}
        timings["total"] = sum(v for k, v in timings.items() if k != "total")
        result.timings = timings
        return Plan(model, task, result, timings)

    def write(self, result: ImagineResult, out: Path, scan: Path, instruction: str, overwrite: bool = False,
              figures: bool = True) -> None:
        """The run folder: imagination's outputs plus ``config.yaml`` (the tree and the inputs); ``figures=False``
        leaves the figures to :func:`dream2real.imagination.output.write_figures`."""
        from dream2real.imagination import write_run

        write_run(result, out, overwrite=overwrite, extra_files={CONFIG_FILE: self.record(scan, instruction)},
                  figures=figures)

    def write_figures(self, result: ImagineResult, out: Path) -> None:
        """The figures of a run folder written with ``figures=False`` (heatmap, best, top-k)."""
        from dream2real.imagination.output import write_figures

        write_figures(result, out)

    def record(self, scan: Path, instruction: str) -> str:
        import yaml

        data = {"config": config_tree.to_dict(self.config),
                "inputs": {"scan": str(Path(scan).resolve()), "instruction": instruction}}
        return "# the config this run used: rerun with  dream2real imagine SCAN \"INSTRUCTION\" --config THIS_FILE\n" \
            + yaml.safe_dump(data, sort_keys=False)

    def view(self, scan: Path, out: Path, run_dir: Path | None = None) -> tuple[Path, list[str]]:
        """A 3D recording (rerun .rrd) of the scan's scene model and, given a run, its candidates, goal and
        execution; returns the file and notes on what could not be shown."""
        from dream2real.viewer import ViewInputs, read_run, write_recording

        inp = ViewInputs(self.perceive(scan), Path(scan), run_dir)
        if run_dir is not None:
            inp.result, inp.scores, inp.execution = read_run(Path(run_dir))
        return write_recording(inp, out), inp.notes

    def execute(self, scan: Path, run_dir: Path, gif: bool = True) -> dict[str, Any]:
        from dream2real.execution import execute_run

        return execute_run(Path(scan), Path(run_dir), self.config.execution, gif=gif)
