"""Reference checks of pose validity against the meshes themselves (for tests and benchmarks).

- :func:`exact_check`: the definitions of :mod:`.validity` evaluated on the exact triangle meshes
  (Open3D ray casting; each closed part of a mesh has its own scene so overlapping parts cannot
  flip the inside/outside parity), at a dense sample of the moved object's surface.
- :func:`pybullet_check`: one PyBullet ``getClosestPoints`` query per pose and background body,
  as the published Dream2Real code does; used to time the one-by-one simulator approach.
"""

from __future__ import annotations

import time

import numpy as np

from dream2real.imagination.config import ImagineConfig
from dream2real.imagination.poses import field_surface
from dream2real.perception.model import ObjectModel, SceneModel


def _background_objects(model: SceneModel, movable_id: int) -> list[ObjectModel]:
    return [o for o in [model.support, *model.objects] if o.id != movable_id and len(o.mesh_triangles)]


def _surface_samples(obj: ObjectModel, n: int, seed: int = 0) -> np.ndarray:
    """Samples of the moved object's mesh plus its field's zero level set: a TSDF mesh holds only the observed
    surface, while the object is solid down to its support (the same solid as :mod:`.validity`'s)."""
    import trimesh

    mesh = trimesh.Trimesh(obj.mesh_vertices, obj.mesh_triangles, process=False)
    pts, _ = trimesh.sample.sample_surface(mesh, n, seed=seed)
    extra = [field_surface(obj.sdf)] if obj.sdf is not None else []
    return np.concatenate([pts, obj.mesh_vertices, *extra]).astype(np.float32)


def _inside(scenes: list, pts: np.ndarray) -> np.ndarray:
    """(N,) whether each (N, 3) point lies inside some closed background part (each part's own parity test)."""
    from dream2real.utils.o3d import import_open3d

    o3d = import_open3d()

    out = np.zeros(len(pts), bool)
    for sc, (blo, bhi) in scenes:
        near = np.nonzero(~out & np.all(pts >= blo - 1e-4, 1) & np.all(pts <= bhi + 1e-4, 1))[0]
        if len(near):
            out[near] = sc.compute_signed_distance(o3d.core.Tensor(pts[near])).numpy() < 0
    return out


def exact_check(model: SceneModel, movable: ObjectModel, rotations: np.ndarray, translations: np.ndarray,
                cfg: ImagineConfig, workspace: tuple[np.ndarray, np.ndarray] | None = None,
                samples: int = 3000, effective: dict | None = None) -> dict[str, np.ndarray]:
    """``effective``: a ValidityResult's quantised stability shift / support gap, to compare like with like."""
    import trimesh

    from dream2real.utils.o3d import import_open3d

    o3d = import_open3d()

    scenes, all_scene = [], o3d.t.geometry.RaycastingScene()
    for o in _background_objects(model, movable.id):
        mesh = trimesh.Trimesh(o.mesh_vertices, o.mesh_triangles, process=False)
        for part in mesh.split(only_watertight=False):
            sc = o3d.t.geometry.RaycastingScene()
            v = o3d.core.Tensor(np.asarray(part.vertices, np.float32))
            f = o3d.core.Tensor(np.asarray(part.faces, np.uint32))
            sc.add_triangles(v, f)
            all_scene.add_triangles(v, f)
            scenes.append((sc, np.asarray(part.bounds, np.float32)))
    q = _surface_samples(movable, samples) - movable.centroid.astype(np.float32)
    n = len(rotations)
    coll = np.zeros(n, bool)
    sup = np.zeros((5, n), bool)
    outside = np.zeros(n, bool)
    sx, sy = (effective or {}).get("stability_shift", (cfg.validity.stability_shift, cfg.validity.stability_shift))
    gap = float((effective or {}).get("support_gap", cfg.validity.support_gap))
    shifts = np.array([[0, 0], [sx, 0], [-sx, 0], [0, sy], [0, -sy]], np.float32)
    chunk = 64
    for s in range(0, n, chunk):
        R = rotations[s:s + chunk].astype(np.float32)
        t = translations[s:s + chunk].astype(np.float32)
        p = np.einsum("bij,nj->bni", R, q) + t[:, None]  # (b, P, 3)
        lo, hi = p.min(1), p.max(1)
        dmin = np.full(len(p), np.inf, np.float32)
        for sc, (blo, bhi) in scenes:  # only parts whose box meets the moved object's box
            near = np.nonzero(np.all(lo <= bhi + 0.01, 1) & np.all(hi >= blo - 0.01, 1))[0]
            if len(near):
                d = sc.compute_signed_distance(o3d.core.Tensor(p[near].reshape(-1, 3))).numpy()
                dmin[near] = np.minimum(dmin[near], d.reshape(len(near), -1).min(1))
        coll[s:s + chunk] = dmin < -cfg.validity.collision_tolerance
        low = p[:, :, 2] <= p[:, :, 2].min(1, keepdims=True) + cfg.validity.support_band
        for k, sh in enumerate(shifts):
            o = p.copy()
            o[:, :, :2] += sh
            o[:, :, 2] += 0.001  # start just above the point, so a touching support is found
            rays = np.concatenate([o.reshape(-1, 3), np.tile(np.float32([0, 0, -1]), (o.shape[0] * o.shape[1], 1))], 1)
            hit = all_scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))["t_hit"].numpy().reshape(low.shape)
            ok = low & (hit <= gap + 0.001)
            # A ray that starts inside the background measures the way out of it (a table's thickness, a wall's
            # height), not the gap below: such a point rests in the background (within the collision tolerance,
            # or the pose collides anyway), so "something within the gap below" holds. Without this, a point
            # 1-2 mm deep in a table or touching a wall's side was "unsupported".
            ok[low] |= _inside(scenes, o[low])
            sup[k, s:s + chunk] = np.any(ok, 1)
        if workspace is not None:
            wlo, whi = workspace
            outside[s:s + chunk] = np.any(lo[:, :2] < wlo[:2] - 1e-6, 1) | np.any(hi[:, :2] > whi[:2] + 1e-6, 1)
    unsupported = ~sup[0]
    unstable = ~sup.all(0)
    return {"valid": ~(coll | unsupported | unstable | outside), "colliding": coll, "unsupported": unsupported,
            "unstable": unstable, "outside": outside}


def pybullet_check(model: SceneModel, movable: ObjectModel, rotations: np.ndarray, translations: np.ndarray,
                   cfg: ImagineConfig) -> tuple[np.ndarray, float]:
    """Collision flags from one ``getClosestPoints`` call per pose and body; returns (colliding, seconds)."""
    import tempfile
    from pathlib import Path

    import pybullet as p
    import trimesh
    from scipy.spatial.transform import Rotation

    cid = p.connect(p.DIRECT)
    tmp = Path(tempfile.mkdtemp(prefix="d2r-pb-"))
    try:
        bodies = []
        for o in _background_objects(model, movable.id):
            f = tmp / f"bg_{o.id}.obj"
            trimesh.Trimesh(o.mesh_vertices, o.mesh_triangles, process=False).export(f)
            col = p.createCollisionShape(p.GEOM_MESH, fileName=str(f), flags=p.GEOM_FORCE_CONCAVE_TRIMESH,
                                         physicsClientId=cid)
            bodies.append(p.createMultiBody(0, col, physicsClientId=cid))
        f = tmp / "movable.obj"
        trimesh.Trimesh(movable.mesh_vertices - movable.centroid, movable.mesh_triangles, process=False).export(f)
        col = p.createCollisionShape(p.GEOM_MESH, fileName=str(f), physicsClientId=cid)
        body = p.createMultiBody(0.1, col, physicsClientId=cid)
        quats = Rotation.from_matrix(rotations).as_quat()
        out = np.zeros(len(rotations), bool)
        t0 = time.perf_counter()
        for k in range(len(rotations)):  # the one-by-one simulator loop being compared against
            p.resetBasePositionAndOrientation(body, translations[k].tolist(), quats[k].tolist(), physicsClientId=cid)
            for b in bodies:
                pts = p.getClosestPoints(body, b, 0.0, physicsClientId=cid)
                if any(c[8] < -cfg.validity.collision_tolerance for c in pts):
                    out[k] = True
                    break
        return out, time.perf_counter() - t0
    finally:
        p.disconnect(cid)
        import shutil

        shutil.rmtree(tmp, ignore_errors=True)
