"""Open3D imported without Dash and Plotly (``utils/o3d.py``), its Plotly viewer still there when asked for."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import dream2real


def _run(code: str) -> str:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()


def test_open3d_is_imported_without_dash_and_plotly() -> None:
    out = _run("import sys\nfrom dream2real.utils.o3d import import_open3d\no3d = import_open3d()\n"
               "print(o3d.core.Tensor.__name__, 'dash' in sys.modules, 'plotly' in sys.modules)")
    assert out == "Tensor False False"


def test_the_plotly_viewer_loads_on_its_first_call() -> None:
    out = _run("import sys\nimport numpy as np\nfrom dream2real.utils.o3d import import_open3d\n"
               "o3d = import_open3d()\n"
               "pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.random.default_rng(0).random((20, 3))))\n"
               "fig = o3d.visualization.get_plotly_fig([pcd])\n"
               "print(type(fig).__name__, len(fig.data), 'plotly' in sys.modules)")
    assert out == "Figure 1 True"


def test_the_package_imports_open3d_only_through_the_helper() -> None:
    # an ``import open3d`` anywhere else in the package, run first, would pull Dash and Plotly in again
    import ast

    src = Path(dream2real.__file__).parent
    found = []
    for path in src.rglob("*.py"):
        if path.name == "o3d.py" and path.parent.name == "utils":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            found += [f"{path.relative_to(src)}:{node.lineno}" for n in names if n.split(".")[0] == "open3d"]
    assert not found, f"import open3d outside dream2real.utils.o3d: {found}"
