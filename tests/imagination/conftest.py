"""SceneModels built from trimesh primitives (no scan, no perception): a table, a block, a box
receptacle, a distractor cylinder and a movable ball, seen by a top-down camera."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from dream2real.language.taskspec import Relation, TaskSpec
from dream2real.perception.model import ObjectModel, SceneModel, mesh_parts_field
from dream2real.scan.camera import Intrinsics, look_at


def make_object(obj_id: int, name: str, mesh: trimesh.Trimesh, color, n: int = 3000, seed: int = 0,
                voxel: float = 0.004) -> ObjectModel:
    pts, face = trimesh.sample.sample_surface(mesh, n, seed=seed)
    normals = mesh.face_normals[face]
    col = np.tile(np.asarray(color, np.float32), (n, 1))
    sdf = mesh_parts_field(mesh, voxel)
    return ObjectModel(obj_id, name, name, pts.astype(np.float32), col, normals.astype(np.float32),
                       np.asarray(mesh.vertices, np.float32), np.asarray(mesh.faces, np.int32),
                       np.tile(np.asarray(color, np.float32), (len(mesh.vertices), 1)), sdf,
                       first_view_points=pts[pts[:, 2] > np.median(pts[:, 2])].astype(np.float32),
                       first_view_colors=col[pts[:, 2] > np.median(pts[:, 2])])


def open_box(extents, wall: float, center) -> trimesh.Trimesh:
    ex, ey, ez = extents
    parts = [trimesh.creation.box([ex, ey, wall]).apply_translation([0, 0, wall / 2])]
    for sx in (-1, 1):
        parts.append(trimesh.creation.box([wall, ey, ez]).apply_translation([sx * (ex - wall) / 2, 0, ez / 2]))
    for sy in (-1, 1):
        wall_y = trimesh.creation.box([ex - 2 * wall, wall, ez])
        parts.append(wall_y.apply_translation([0, sy * (ey - wall) / 2, ez / 2]))
    return trimesh.util.concatenate(parts).apply_translation(center)


def build_scene(with_box: bool = True) -> SceneModel:
    table = trimesh.creation.box([0.6, 0.6, 0.04]).apply_translation([0, 0, -0.02])
    support = make_object(0, "support", table, [0.6, 0.6, 0.6], n=20000, voxel=0.006)
    objs = [
        make_object(1, "ball", trimesh.creation.icosphere(3, 0.03).apply_translation([-0.15, -0.15, 0.03]),
                    [1.0, 0.0, 0.0]),
        make_object(2, "block", trimesh.creation.box([0.08, 0.08, 0.05]).apply_translation([0.1, 0.0, 0.025]),
                    [0.0, 0.0, 1.0]),
        make_object(3, "can", trimesh.creation.cylinder(0.03, 0.1).apply_translation([-0.1, 0.15, 0.05]),
                    [0.0, 1.0, 0.0]),
    ]
    if with_box:
        objs.append(make_object(4, "box", open_box([0.14, 0.14, 0.05], 0.01, [0.05, -0.17, 0.0]),
                                [0.9, 0.9, 0.1], n=5000))
    intr = Intrinsics.from_fov(320, 240, 60.0)
    poses = np.stack([look_at([0.0, 0.0, 0.7], [0.0, 0.0, 0.0]),
                      look_at([-0.5, 0.0, 0.5], [0.0, 0.0, 0.0])])
    labels = np.zeros((2, 240, 320), np.uint8)
    return SceneModel(Path("."), intr, poses, objs, support, labels, np.array([0.0, 0.0, 1.0, 0.0]),
                      config={"workspace": [-0.25, -0.25, 0.25, 0.25]})


def make_task(relation: str = "beside", refs=(2,), movable: int = 1, relevant=None) -> TaskSpec:
    names = {1: "ball", 2: "block", 3: "can", 4: "box"}
    relevant = list(refs) if relevant is None else list(relevant)
    return TaskSpec(f"put the ball {relation} the {names[refs[0]]}", movable, relevant,
                    [i for i in names if i != movable and i not in relevant],
                    f"a ball {relation} a {names[refs[0]]}", f"a ball and a {names[refs[0]]}",
                    Relation(relation, list(refs)), names, "test")


@pytest.fixture(scope="session")
def scene() -> SceneModel:
    return build_scene()


@pytest.fixture
def task_beside() -> TaskSpec:
    return make_task("beside", (2,))
