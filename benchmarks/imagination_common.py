"""Shared helpers of the imagination benchmarks: SceneModels of the benchmark scenes built straight
from their procedural assets (ground-truth geometry, no scanning or perception: these benchmarks
time the imagination stage alone) and the paper's tasks."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

os.environ.setdefault("DREAM2REAL_QUIET", "1")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

from dream2real.perception.model import ObjectModel, SceneModel, mesh_parts_field  # noqa: E402
from dream2real.scan.camera import Intrinsics  # noqa: E402

TASKS = [  # (scene, instruction, grid preset)
    ("shopping", "put the apple inside the blue and white bowl", "shopping"),
    ("shopping", "put the apple beside the blue and white bowl", "shopping"),
    ("shopping", "put the orange inside the blue and white bowl", "shopping"),
    ("shopping", "put the cookies inside the square metal box", "shopping"),
    ("shopping", "put the banana inside the wicker basket", "shopping"),
    ("pool", "complete the triangle with the black ball", "pool"),
    ("pool-x", "complete the X with the black ball", "pool"),
    ("shelf", "put the lying bottle upright in a row with the other bottles", "shelf"),
    ("shelf", "put the lying bottle in front of the book", "shelf"),
    ("shelf", "put the lying bottle near the plant", "shelf"),
]
TABLETOP = ("shopping", "pool", "pool-x")


def _object(obj_id: int, name: str, desc: str, verts: np.ndarray, faces: np.ndarray, face_colors: np.ndarray,
            density: float = 2.0e5, voxel: float = 0.004, seed: int = 0) -> ObjectModel:
    import trimesh

    mesh = trimesh.Trimesh(verts, faces, process=False)
    n = int(np.clip(mesh.area * density, 1500, 12000))
    pts, face = trimesh.sample.sample_surface(mesh, n, seed=seed)
    cols = np.asarray(face_colors, np.float32)[face]
    sdf = mesh_parts_field(mesh, voxel)
    vc = np.zeros((len(verts), 3), np.float32)
    vc[faces.reshape(-1)] = np.repeat(np.asarray(face_colors, np.float32), 3, axis=0)
    return ObjectModel(obj_id, name, desc, pts.astype(np.float32), cols, mesh.face_normals[face].astype(np.float32),
                       np.asarray(verts, np.float32), np.asarray(faces, np.int32), vc, sdf, label_source="benchmark")


def scene_model(scene_name: str, seed: int | None = None) -> SceneModel:
    """SceneModel of a benchmark scene (shuffled with ``seed`` when given)."""
    import trimesh
    from scipy.spatial.transform import Rotation

    from dream2real.sim.assets import generate
    from dream2real.sim.scanner import ScanConfig, hemisphere_trajectory
    from dream2real.sim.scene import load_scene
    from dream2real.sim.shuffle import shuffle_scene
    from dream2real.sim.world import rest_position, spec_quaternion

    spec = load_scene(scene_name)
    if seed is not None:
        spec = shuffle_scene(spec, seed=seed)
    objs = []
    for k, o in enumerate(spec.objects, start=1):
        asset = generate(o.shape)
        q = spec_quaternion(o)
        pos = rest_position(o, asset, q)
        R = Rotation.from_quat(q).as_matrix()
        v = np.asarray(asset.mesh.vertices) @ R.T + pos
        objs.append(_object(k, o.name, o.description, v, np.asarray(asset.mesh.faces), asset.face_colors, seed=k))
    xmin, ymin, xmax, ymax = spec.workspace
    allp = np.concatenate([o.points for o in objs])
    lo = np.minimum(allp[:, :2].min(0), [xmin, ymin]) - 0.1
    hi = np.maximum(allp[:, :2].max(0), [xmax, ymax]) + 0.1
    table = trimesh.creation.box([*(hi - lo), 0.04]).apply_translation([*(0.5 * (lo + hi)), -0.02])
    support = _object(0, "support", "table", np.asarray(table.vertices), np.asarray(table.faces),
                      np.tile([0.55, 0.42, 0.3], (len(table.faces), 1)), density=1.5e5, voxel=0.006)
    cfg = ScanConfig()
    first = hemisphere_trajectory(spec.scan, 1, np.random.default_rng(0), 0.0)[0]
    intr: Intrinsics = cfg.intrinsics
    return SceneModel(Path("."), intr, first[None], objs, support, np.zeros((1, intr.height, intr.width), np.uint8),
                      np.array([0.0, 0.0, 1.0, 0.0]), config={"source": f"benchmark:{scene_name}"})


def task_for(model: SceneModel, instruction: str):
    from dream2real.language import ObjectInfo, parse_instruction

    objects = [ObjectInfo(int(s["id"]), s["name"], s["description"], tuple(s["centroid"]), tuple(s["size"]))
               for s in model.summaries()]
    return parse_instruction(instruction, objects, parser="rules")


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)
