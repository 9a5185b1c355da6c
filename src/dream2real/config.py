"""The whole configuration of a run, as one tree made of the stages' own configs.

::

    Dream2RealConfig
      perception   PerceptionConfig(segmenter, labels, voxel_size, ..., clip=ClipLabelsConfig, sam=..., llm=...)
      language     LanguageConfig(parser, rules=RulesConfig, llm=LLMConfig)
      imagination  ImagineConfig(grid, orientations, scorer, ..., clip=ClipScorerConfig, render=..., search=...,
                                 validity=...)
      execution    ExecutionConfig(grasp_planner, plan_time_s, max_goals, ...)

Every run folder stores the tree it ran with (``config.yaml``); ``--config FILE`` starts from one,
``--set path=value`` changes any leaf, and the named flags come from the fields' own declarations
(:func:`dream2real.utils.config.opt`). See docs/ARCHITECTURE.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from dream2real.execution.config import ExecutionConfig
from dream2real.imagination.config import ImagineConfig
from dream2real.language.config import LLMConfig, RulesConfig
from dream2real.perception.config import PerceptionConfig
from dream2real.utils import config as config_tree
from dream2real.utils.config import opt, sub


@dataclass
class LanguageConfig:
    """Which instruction parser runs, and each parser's own options."""

    parser: str = opt("rules", "instruction parser: rules (offline, no weights) | llm (an OpenAI-compatible "
                               "endpoint)", flag="--parser")
    rules: RulesConfig = sub(RulesConfig)
    llm: LLMConfig = sub(LLMConfig)

    def options(self) -> dict[str, Any]:
        """The chosen parser's options (its section of this config; none for a parser without one)."""
        section = getattr(self, self.parser, None)
        return config_tree.to_dict(section) if section is not None and config_tree.is_config(section) else {}


@dataclass
class Dream2RealConfig:
    perception: PerceptionConfig = sub(PerceptionConfig)
    language: LanguageConfig = sub(LanguageConfig)
    imagination: ImagineConfig = sub(ImagineConfig)
    execution: ExecutionConfig = sub(ExecutionConfig)

    def to_dict(self) -> dict[str, Any]:
        return config_tree.to_dict(self)
