"""EVALUATION CODE (privileged): place an object at a pose in the simulated scene and let it settle.

The open benchmark judges the pose an object *ends up in*, not the pose a method asked for: the
scene is rebuilt in PyBullet from the scan's ``scene.json``, the moved object is put at the
predicted pose, its penetration into the rest of the scene is measured, and the world is
stepped for a second; the predicate is then tested on the settled pose. One world is built per
scene and reset between episodes (building it is the expensive part).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

SETTLE_SECONDS = 1.0
TIME_STEP = 1.0 / 240.0
MAX_STATIC_DEPTH = 0.03


@dataclass
class Settled:
    position: np.ndarray
    quaternion: np.ndarray
    penetration: float  # metres the placed object went into the scene before settling (>= 0)
    settle_distance: float  # metres its centre moved while settling
    settle_rotation_deg: float
    others_moved: float  # the largest displacement of any other object beyond its own settling (knocked?)

    def to_dict(self) -> dict[str, Any]:
        return {"settled_position": np.round(self.position, 5).tolist(),
                "settled_quaternion": np.round(self.quaternion, 6).tolist(),
                "penetration": round(float(self.penetration), 5),
                "settle_distance": round(float(self.settle_distance), 5),
                "settle_rotation_deg": round(float(self.settle_rotation_deg), 3),
                "others_moved": round(float(self.others_moved), 5)}


class Settler:
    """A PyBullet world of one scan's ground truth, reused for every pose judged in that scene."""

    def __init__(self, gt: dict[str, Any]) -> None:
        from dream2real.sim.scene import scene_from_ground_truth
        from dream2real.sim.world import SimWorld

        self.gt = gt
        self.world = SimWorld(scene_from_ground_truth(gt), with_robot=False)
        p, c = self.world.p, self.world.client
        p.setTimeStep(TIME_STEP, physicsClientId=c)
        self._start = {o["name"]: (np.asarray(o["position"], float), np.asarray(o["quaternion"], float))
                       for o in gt["objects"]}
        self._baseline: dict[str, np.ndarray] | None = None
        self._scenes: list[tuple[str, Any]] | None = None  # Open3D raycasting scenes of the fixed bodies

    def baseline(self) -> dict[str, np.ndarray]:
        """Where every object is after a second with nothing placed (a scanned scene need not be at rest)."""
        if self._baseline is None:
            self._reset()
            for _ in range(int(round(SETTLE_SECONDS / TIME_STEP))):
                self.world.p.stepSimulation(physicsClientId=self.world.client)
            self._baseline = {n: self.world.object_pose(n)[0] for n in self._start}
        return self._baseline

    def close(self) -> None:
        self.world.close()

    def __enter__(self) -> Settler:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def _static_depth(self, name: str, pos: np.ndarray, quat: np.ndarray) -> float:
        """How deep the object's vertices go inside the fixed (concave) bodies.

        PyBullet's contact query against a static triangle mesh sees only crossing triangles, so an object
        sunk wholly inside a shelf board reports no contact; Open3D's signed distance to the true mesh does.
        """
        from dream2real.benchmark.success import local_vertices, obj_vertices
        from dream2real.utils.o3d import import_open3d

        o3d = import_open3d()

        if self._scenes is None:
            self._scenes = []
            from dream2real.sim.assets import generate

            for o in self.gt["objects"]:
                if not o.get("fixed"):
                    continue
                mesh = generate(o["shape"]).mesh
                verts = obj_vertices(o)  # the same vertex order, placed
                scene = o3d.t.geometry.RaycastingScene()
                scene.add_triangles(o3d.core.Tensor(verts.astype(np.float32)),
                                    o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)))
                self._scenes.append((o["name"], scene))
        v = local_vertices(next(o for o in self.gt["objects"] if o["name"] == name)["shape"])
        v = v[:: max(1, len(v) // 800)] @ Rotation.from_quat(quat).as_matrix().T + pos
        depth = 0.0
        for other, scene in self._scenes:
            if other == name:
                continue
            sd = scene.compute_signed_distance(o3d.core.Tensor(v.astype(np.float32)), nsamples=5).numpy()
            # the sign comes from ray parity, which generated meshes made of overlapping parts can fool far from
            # the surface: only points within a few centimetres of it count
            inside = sd[(sd < 0) & (sd > -MAX_STATIC_DEPTH)]
            depth = max(depth, float(-inside.min()) if inside.size else 0.0)
        return depth

    def _reset(self) -> None:
        p, c = self.world.p, self.world.client
        for name, (pos, quat) in self._start.items():
            body = self.world.objects[name].body
            p.resetBasePositionAndOrientation(body, pos.tolist(), quat.tolist(), physicsClientId=c)
            p.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=c)

    def settle(self, name: str, position: np.ndarray, quaternion: np.ndarray,
               seconds: float = SETTLE_SECONDS) -> Settled:
        """Put ``name`` at the pose (others at their scanned poses), step ``seconds``, return where it rests."""
        p, c, w = self.world.p, self.world.client, self.world
        rest = self.baseline()
        self._reset()
        body = w.objects[name].body
        pos, quat = np.asarray(position, float), np.asarray(quaternion, float)
        p.resetBasePositionAndOrientation(body, pos.tolist(), quat.tolist(), physicsClientId=c)
        others = [o.body for n, o in w.objects.items() if n != name] + [w._table]
        depth = self._static_depth(name, pos, quat)
        for other in others:
            for pt in p.getClosestPoints(body, other, 0.0, physicsClientId=c):
                depth = max(depth, -float(pt[8]))
        for _ in range(int(round(seconds / TIME_STEP))):
            p.stepSimulation(physicsClientId=c)
        end_pos, end_quat = w.object_pose(name)
        moved = 0.0
        for n in self._start:
            if n != name:  # compared with where it goes by itself
                moved = max(moved, float(np.linalg.norm(w.object_pose(n)[0] - rest[n])))
        rot = Rotation.from_quat(end_quat) * Rotation.from_quat(quat).inv()
        return Settled(end_pos, end_quat, depth, float(np.linalg.norm(end_pos - pos)),
                       float(np.degrees(rot.magnitude())), moved)
