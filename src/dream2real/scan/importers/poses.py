"""Camera poses: rigid 4x4 checks and fix-ups, quaternion poses, rigid transforms read from files."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dream2real.errors import ScanError
from dream2real.scan.importers.files import read_numbers, read_text, require_file
from dream2real.scan.importers.options import ImportLog

# Rotations whose columns are this far from orthonormal are rounding noise and
# get re-orthonormalised; beyond it the pose is not rigid and is rejected.
ORTHO_FIX_TOL = 1e-2
# Below this the error is just numbers printed with few decimals: fixed without a warning.
QUIET_FIX_TOL = 1e-4


def rigid_pose(T: Any, where: str, log: ImportLog) -> np.ndarray:
    """Return ``T`` as a rigid 4x4 transform, re-orthonormalising a rotation that is slightly off.

    NaN/inf, a wrong last row, a reflection or a rotation error above
    ``ORTHO_FIX_TOL`` raise a one-line ScanError naming ``where``.
    """
    try:
        T = np.array(T, dtype=np.float64)
    except (TypeError, ValueError):
        raise ScanError(f"{where}: pose is not a 4x4 matrix of numbers") from None
    if T.shape == (3, 4):  # some tools drop the constant last row
        T = np.vstack([T, [0.0, 0.0, 0.0, 1.0]])
    if T.shape != (4, 4):
        raise ScanError(f"{where}: pose must be a 4x4 matrix (got shape {T.shape})")
    if not np.all(np.isfinite(T)):
        raise ScanError(f"{where}: pose contains NaN or infinite values")
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=1e-6):
        raise ScanError(f"{where}: pose's last row is {T[3].round(4).tolist()}, expected [0, 0, 0, 1]")
    R = T[:3, :3]
    err = float(np.abs(R.T @ R - np.eye(3)).max())
    det = float(np.linalg.det(R))
    if det <= 0:
        raise ScanError(f"{where}: pose rotation has determinant {det:.3g} (a reflection or degenerate); "
                        "poses must be rigid camera-to-world transforms")
    if err >= ORTHO_FIX_TOL:
        raise ScanError(f"{where}: pose is not rigid (rotation error {err:.2g}, tolerance {ORTHO_FIX_TOL:g}); "
                        "poses must be rotation + translation, without scale or shear")
    if err > 1e-9:
        U, _, Vt = np.linalg.svd(R)
        T[:3, :3] = U @ Vt  # nearest rotation (det stays +1 because the error is small)
    log.note_pose(err if err > QUIET_FIX_TOL else None)
    return T


def quat_pose(t: Sequence[float], q_xyzw: Sequence[float], where: str, log: ImportLog) -> np.ndarray:
    """4x4 pose from a translation and an [x, y, z, w] quaternion (normalised when slightly off)."""
    from scipy.spatial.transform import Rotation

    q = np.asarray(q_xyzw, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(t))):
        raise ScanError(f"{where}: pose contains NaN or infinite values")
    n = float(np.linalg.norm(q))
    if abs(n - 1.0) >= ORTHO_FIX_TOL:
        raise ScanError(f"{where}: quaternion norm is {n:.3g}, not 1, so the pose is not a rotation; "
                        "expected 'timestamp tx ty tz qx qy qz qw'")
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(q / n).as_matrix()
    T[:3, 3] = t
    log.note_pose(abs(n - 1.0) if abs(n - 1.0) > QUIET_FIX_TOL else None)
    return T


def read_rigid(path: Path, what: str) -> np.ndarray:
    """A 4x4 (or 3x4) rigid transform from a text file of numbers or a JSON matrix; one-line errors."""
    path = Path(path)
    require_file(path, what)
    if path.suffix.lower() == ".json":
        try:
            d = json.loads(read_text(path, what))
            if isinstance(d, dict):
                d = next((d[k] for k in ("transform", "matrix", "T", "extrinsics") if k in d), d)
            nums = np.asarray(d, dtype=np.float64).reshape(-1)
        except (json.JSONDecodeError, TypeError, ValueError) as exc:
            raise ScanError(f"{what} {path} is not a JSON 4x4 matrix ({exc})") from None
    else:
        nums = read_numbers(path, what)
    if nums.size not in (12, 16):
        raise ScanError(f"{what} {path} has {nums.size} numbers; expected a 4x4 (or 3x4) matrix")
    T = np.eye(4)
    T[:3] = nums.reshape(-1, 4)[:3]
    return rigid_pose(T, f"{what} {path}", ImportLog())
