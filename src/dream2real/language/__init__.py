"""Instruction + the scene's object descriptions -> TaskSpec.

Back-ends (``PARSERS``): ``rules`` (default, no weights, no network) and
``llm`` (any OpenAI-compatible chat endpoint). Both return the same
:class:`TaskSpec`; errors are one-line :class:`GroundingError` /
:class:`AmbiguityError` messages that list the scene's objects.
"""

from __future__ import annotations

from typing import Protocol

from dream2real.errors import UserError
from dream2real.frame import ViewFrame
from dream2real.language.errors import AmbiguityError, GroundingError, InstructionError
from dream2real.language.llm import LLMConfig, LLMParser
from dream2real.language.objects import ObjectInfo, load_objects, objects_from_data
from dream2real.language.rules import RulesConfig, RulesParser
from dream2real.language.taskspec import PATTERN_TYPES, RELATION_TYPES, Relation, TaskSpec
from dream2real.registry import Registry


class InstructionParser(Protocol):
    name: str

    def parse(self, instruction: str, objects: list[ObjectInfo], view: ViewFrame | None = None) -> TaskSpec: ...


PARSERS: Registry[InstructionParser] = Registry("instruction parser")


@PARSERS.register("rules")
def _rules(**cfg) -> InstructionParser:
    return RulesParser(RulesConfig.make(**cfg))


@PARSERS.register("llm")
def _llm(**cfg) -> InstructionParser:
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
