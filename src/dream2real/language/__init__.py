"""Instruction + the scene's object descriptions -> TaskSpec.

Back-ends (``PARSERS``): ``rules`` (default, no weights, no network) and
``llm`` (any OpenAI-compatible chat endpoint). Both return the same
:class:`TaskSpec`; errors are one-line :class:`GroundingError` /
:class:`AmbiguityError` messages that list the scene's objects.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any, Protocol

from dream2real.errors import UserError
from dream2real.language.config import LLMConfig, RulesConfig
from dream2real.registry import Registry

if TYPE_CHECKING:
    from dream2real.frame import ViewFrame
    from dream2real.language.objects import ObjectInfo
    from dream2real.language.taskspec import TaskSpec

# the parsers and scene types load on first use (numpy, scipy): the config tree imports this package's configs
# for every command's --help (PEP 562 lazy attributes)
_LAZY = {"AmbiguityError": "errors", "GroundingError": "errors", "InstructionError": "errors", "LLMParser": "llm",
         "ObjectInfo": "objects", "load_objects": "objects", "objects_from_data": "objects", "RulesParser": "rules",
         "PATTERN_TYPES": "taskspec", "RELATION_TYPES": "taskspec", "Relation": "taskspec", "TaskSpec": "taskspec"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class InstructionParser(Protocol):
    name: str

    def parse(self, instruction: str, objects: list[ObjectInfo], view: ViewFrame | None = None) -> TaskSpec: ...


PARSERS: Registry[InstructionParser] = Registry("instruction parser")


@PARSERS.register("rules")
def _rules(**cfg) -> InstructionParser:
    from dream2real.language.rules import RulesParser

    return RulesParser(RulesConfig.make(**cfg))


@PARSERS.register("llm")
def _llm(**cfg) -> InstructionParser:
    from dream2real.language.llm import LLMParser

    return LLMParser(LLMConfig.make(**cfg))


def parse_instruction(instruction: str, objects: list[ObjectInfo], parser: str = "rules",
                      view: ViewFrame | None = None, **cfg) -> TaskSpec:
    """Interpret ``instruction`` against the scene's ``objects`` with the named back-end.

    ``view`` says which way left and front are (:class:`~dream2real.frame.ViewFrame`; default: a robot at -x
    looking along +x). ``cfg`` fills the back-end's config dataclass (``RulesConfig`` / ``LLMConfig``).
    """
    if not isinstance(instruction, str) or not instruction.strip():
        raise UserError("the instruction is empty; say what to move and where, "
                        'e.g. "put the apple inside the bowl"')
    if len(instruction) > MAX_INSTRUCTION:
        raise UserError(f"the instruction is {len(instruction)} characters long (\"{instruction[:40]}...\"); keep it "
                        f"to {MAX_INSTRUCTION}: one object and where it goes")
    if not objects:
        raise UserError("the scene has no objects to rearrange")
    return PARSERS.create(parser, **cfg).parse(instruction, list(objects), view)


MAX_INSTRUCTION = 500  # characters: an instruction moves one object; longer input is a mistake (a pasted file)


__all__ = [
    "PARSERS", "PATTERN_TYPES", "RELATION_TYPES", "AmbiguityError", "GroundingError", "InstructionError",
    "InstructionParser", "LLMConfig", "LLMParser", "ObjectInfo", "Relation", "RulesConfig", "RulesParser",
    "TaskSpec", "load_objects", "objects_from_data", "parse_instruction",
]
