"""Open3D, imported without its Plotly viewer until something asks for it.

``import open3d`` imports ``open3d.visualization.draw_plotly`` unconditionally, and with it Dash and Plotly: a
third of Open3D's import time (0.3 s of 0.9 s on this 2-core machine), paid by every command that fuses or
meshes, though nothing here draws with Plotly. :func:`import_open3d` imports Open3D with that one module stood in
for by a stub whose functions import the real module on their first call, so ``o3d.visualization.
draw_plotly(...)`` still works in a process that imported Open3D this way.
"""

from __future__ import annotations

import importlib
import sys
import types
from collections.abc import Callable
from typing import Any

_PLOTLY = "open3d.visualization.draw_plotly"


def _deferred(name: str) -> Callable[..., Any]:
    """Module ``__getattr__`` of the stub: a function that imports the real module and calls its ``name``."""
    if name.startswith("__"):
        raise AttributeError(name)

    def call(*args: Any, **kwargs: Any) -> Any:
        return getattr(importlib.import_module(_PLOTLY), name)(*args, **kwargs)

    call.__name__ = call.__qualname__ = name
    return call


def import_open3d() -> types.ModuleType:
    """The ``open3d`` module, imported without Dash and Plotly when it was not imported yet."""
    mod = sys.modules.get("open3d")
    if mod is not None:
        return mod
    stub = types.ModuleType(_PLOTLY)
    stub.__getattr__ = _deferred  # type: ignore[attr-defined]  # PEP 562: any name it is asked for
    sys.modules[_PLOTLY] = stub
    try:
        import open3d as o3d
    finally:
        # out of the way, so a later ``import open3d.visualization.draw_plotly`` (or a deferred function's first
        # call) loads the real module
        if sys.modules.get(_PLOTLY) is stub:
            del sys.modules[_PLOTLY]
    return o3d
