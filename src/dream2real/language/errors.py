"""Errors of instruction interpretation. Each message is one line and lists the scene's objects."""

from __future__ import annotations

from dream2real.errors import UserError


class InstructionError(UserError):
    """The instruction could not be turned into a task (no goal, unsupported form)."""


class GroundingError(InstructionError):
    """A noun phrase matches no object in the scene (or none could be found)."""


class AmbiguityError(GroundingError):
    """A noun phrase matches two or more objects equally well."""


def scene_list(names: list[str], limit: int = 40) -> str:
    """"objects: apple, orange, ..." for the end of an error message."""
    shown = names[:limit]
    more = f", ... ({len(names) - limit} more)" if len(names) > limit else ""
    return "objects: " + ", ".join(shown) + more
