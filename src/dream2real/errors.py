"""User-facing errors.

Anything a user can cause (bad input, missing files, missing weights) raises a
subclass of :class:`UserError`. The CLI prints its message on one line and exits
non-zero instead of showing a traceback; library callers can catch it.
"""

from __future__ import annotations


class UserError(Exception):
    """An error caused by input the user can fix. The message says what to do."""

    exit_code = 2


class SceneError(UserError):
    """A scene name or scene file is unknown or invalid."""


class ScanError(UserError):
    """A scan folder is missing, incomplete or inconsistent."""


class OutputExistsError(UserError):
    """The output folder exists and is not empty."""


class WeightsNotFoundError(UserError):
    """Pretrained model weights could not be found locally."""
