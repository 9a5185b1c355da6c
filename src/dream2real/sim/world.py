"""A headless PyBullet world: table, Franka Panda with a wrist RGB-D camera, scene objects."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from dream2real.scan.camera import CV_TO_GL, Intrinsics
from dream2real.sim.assets import Asset, asset_cache_dir, generate, write_obj
from dream2real.sim.scene import ObjectSpec, SceneSpec

ROBOT_MASK_ID = 255  # mask value of the robot's own pixels
PANDA_HOME = (0.0, -0.6, 0.0, -2.4, 0.0, 1.9, 0.785)
TABLE_HEIGHT = 0.75  # the table top is the world's z = 0; the floor is at -TABLE_HEIGHT


@dataclass(frozen=True)
class RenderConfig:
    near: float = 0.03
    far: float = 4.0
    shadows: bool = True
    light_direction: tuple[float, float, float] = (0.4, -0.3, 1.0)


@dataclass
class PlacedObject:
    spec: ObjectSpec
    instance_id: int  # 1..N, the value in ground-truth masks
    body: int
    asset: Asset


def _pb():
    import pybullet

    return pybullet


def rest_position(spec: ObjectSpec, asset: Asset, quat_xyzw: np.ndarray) -> np.ndarray:
    """Base position that rests the rotated object on its support (or the explicit z)."""
    if len(spec.position) == 3:
        return np.asarray(spec.position, float)
    R = Rotation.from_quat(quat_xyzw).as_matrix()
    min_z = (asset.mesh.vertices @ R.T)[:, 2].min()
    return np.array([spec.position[0], spec.position[1], spec.support_z - min_z])


def spec_quaternion(spec: ObjectSpec) -> np.ndarray:
    return Rotation.from_euler("xyz", spec.orientation_deg, degrees=True).as_quat()


ROLLING_FRICTION_M = 0.0005


class SimWorld:
    """Owns one PyBullet client. Use as a context manager so the client is closed."""

    def __init__(self, scene: SceneSpec, with_robot: bool = True, render: RenderConfig | None = None) -> None:
        p = _pb()
        self.p = p
        self.scene = scene
        self.render_cfg = render or RenderConfig()
        self.client = p.connect(p.DIRECT)
        self._asset_dir = asset_cache_dir()
        p.setGravity(0, 0, -9.81, physicsClientId=self.client)
        self.objects: dict[str, PlacedObject] = {}
        self._table = self._add_static(generate({"type": "table"}), [0, 0, -TABLE_HEIGHT])
        floor = generate({"type": "box", "extents": [4.0, 4.0, 0.02], "color": [0.55, 0.55, 0.58]})
        self._floor = self._add_static(floor, [0, 0, -TABLE_HEIGHT - 0.01])
        for i, spec in enumerate(scene.objects, start=1):
            asset = generate(spec.shape)
            quat = spec_quaternion(spec)
            body = self._add_body(asset, rest_position(spec, asset, quat), quat, spec.fixed, spec.mass)
            self.objects[spec.name] = PlacedObject(spec, i, body, asset)
        self.robot = None
        if with_robot:
            from dream2real.sim.robot import Panda

            self.robot = Panda(self)
        self._uid_to_mask = {o.body: o.instance_id for o in self.objects.values()}
        if self.robot is not None:
            self._uid_to_mask[self.robot.body] = ROBOT_MASK_ID

    # ------------------------------------------------------------------ bodies
    def _shapes(self, asset: Asset, concave_ok: bool) -> tuple[int, int]:
        p = self.p
        vis, col = write_obj(asset, self._asset_dir)
        vshape = p.createVisualShape(p.GEOM_MESH, fileName=str(vis), physicsClientId=self.client)
        if asset.sphere_radius is not None:
            return vshape, p.createCollisionShape(p.GEOM_SPHERE, radius=asset.sphere_radius,
                                                  physicsClientId=self.client)
        if asset.cylinders:
            zs, radii, lengths = zip(*asset.cylinders, strict=True)
            cshape = p.createCollisionShapeArray([p.GEOM_CYLINDER] * len(zs), radii=list(radii), lengths=list(lengths),
                                                 collisionFramePositions=[[0.0, 0.0, z] for z in zs],
                                                 physicsClientId=self.client)
            return vshape, cshape
        if asset.concave and concave_ok and asset.boxes:
            centres, halves = zip(*asset.boxes, strict=True)
            cshape = p.createCollisionShapeArray([p.GEOM_BOX] * len(centres), halfExtents=[h.tolist() for h in halves],
                                                 collisionFramePositions=[c.tolist() for c in centres],
                                                 physicsClientId=self.client)
            return vshape, cshape
        flags = p.GEOM_FORCE_CONCAVE_TRIMESH if (asset.concave and concave_ok) else 0
        cshape = p.createCollisionShape(p.GEOM_MESH, fileName=str(col), flags=flags, physicsClientId=self.client)
        return vshape, cshape

    def _add_static(self, asset: Asset, pos) -> int:
        vshape, cshape = self._shapes(asset, True)
        # the generated mesh is centred on its bounding box; put its top face at pos z + height
        base = np.asarray(pos, float) + np.array([0, 0, -asset.mesh.bounds[0, 2]])
        return self.p.createMultiBody(0, cshape, vshape, basePosition=base.tolist(), physicsClientId=self.client)

    def _add_body(self, asset: Asset, pos, quat, fixed: bool, mass: float) -> int:
        # PyBullet only supports concave triangle meshes on static bodies; dynamic ones use the convex hull
        vshape, cshape = self._shapes(asset, fixed)
        body = self.p.createMultiBody(0.0 if fixed else mass, cshape, vshape, basePosition=list(pos),
                                      baseOrientation=list(quat), physicsClientId=self.client)
        if not fixed:
            # a little rolling and spinning resistance, as real objects have (about 0.5 mm: glass or a ball on wood
            # or felt). Without it a round body set down at rest creeps away on contact noise (1-2 cm in 3 s)
            self.p.changeDynamics(body, -1, rollingFriction=ROLLING_FRICTION_M, spinningFriction=ROLLING_FRICTION_M,
                                  physicsClientId=self.client)
        return body

    # ------------------------------------------------------------------ poses
    def object_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        pos, quat = self.p.getBasePositionAndOrientation(self.objects[name].body, physicsClientId=self.client)
        return np.array(pos), np.array(quat)

    def set_object_pose(self, name: str, pos, quat) -> None:
        self.p.resetBasePositionAndOrientation(self.objects[name].body, list(pos), list(quat),
                                               physicsClientId=self.client)

    def object_aabb(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = self.p.getAABB(self.objects[name].body, physicsClientId=self.client)
        return np.array(lo), np.array(hi)

    # ------------------------------------------------------------------ camera
    def render(self, intr: Intrinsics, cam_to_world: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Render RGB (uint8), z-depth in metres (0 where nothing is hit) and instance mask."""
        p, rc = self.p, self.render_cfg
        view = (CV_TO_GL @ np.linalg.inv(cam_to_world)).T.reshape(-1).tolist()  # PyBullet wants column-major
        proj = intr.gl_projection(rc.near, rc.far).T.reshape(-1).tolist()
        _, _, rgba, zbuf, seg = p.getCameraImage(
            intr.width, intr.height, view, proj, renderer=p.ER_TINY_RENDERER, shadow=int(rc.shadows),
            lightDirection=list(rc.light_direction), physicsClientId=self.client)
        rgba = np.asarray(rgba, np.uint8).reshape(intr.height, intr.width, 4)
        zbuf = np.asarray(zbuf, np.float64).reshape(intr.height, intr.width)
        seg = np.asarray(seg, np.int64).reshape(intr.height, intr.width)
        depth = rc.far * rc.near / (rc.far - (rc.far - rc.near) * zbuf)
        depth[(seg < 0) | (zbuf >= 1.0)] = 0.0
        mask = np.zeros(seg.shape, np.uint8)
        for uid, mid in self._uid_to_mask.items():
            mask[seg == uid] = mid
        return rgba[..., :3].copy(), depth.astype(np.float32), mask

    # ------------------------------------------------------------------ ground truth
    def ground_truth(self) -> dict[str, Any]:
        """The privileged scene description written as ``scene.json`` in simulated scans."""
        objs = []
        for o in self.objects.values():
            pos, quat = self.object_pose(o.spec.name)
            lo, hi = self.object_aabb(o.spec.name)
            objs.append({
                "id": o.instance_id, "name": o.spec.name, "description": o.spec.description,
                "position": pos.round(6).tolist(), "quaternion": quat.round(8).tolist(),
                "size": o.asset.mesh.extents.round(6).tolist(), "aabb_min": lo.round(6).tolist(),
                "aabb_max": hi.round(6).tolist(), "shape": o.spec.shape, "fixed": o.spec.fixed,
                "group": o.spec.group, "tags": list(o.spec.tags),
            })
        gt: dict[str, Any] = {
            "scene": self.scene.name, "source": self.scene.source, "frame": "world, z up, metres; table top z = 0",
            "quaternion_order": "xyzw", "table_height": 0.0, "workspace": list(self.scene.workspace),
            "objects": objs, "robot_mask_id": ROBOT_MASK_ID,
        }
        if self.robot is not None:
            gt["robot"] = {"name": "franka_panda", "base_position": list(self.robot.base_position)}
        return gt

    def close(self) -> None:
        if self.client is not None:
            self.p.disconnect(physicsClientId=self.client)
            self.client = None

    def __enter__(self) -> SimWorld:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
