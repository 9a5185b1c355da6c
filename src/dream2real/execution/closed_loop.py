"""Closed loop: after letting go, look with the wrist camera where the object should be; if it is not there, try
once more from where it is.

The robot's own view decides, not the simulator: the wrist camera's depth image is back-projected, what the scene
model already explains (the support and the other objects, as scanned) is removed, the cluster nearest the goal is
taken for the object, and the object's perceived points are registered to it (ICP from the goal pose and from
tipped and turned poses at the cluster, since a dropped object may lie on its side; chosen by the share of the
seen points it explains less the share of it the camera sees through). The object is then where
that registration puts it: its points moved there are what the second attempt grasps, and each goal becomes the
motion from there.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import product
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy import ndimage
from scipy.spatial.transform import Rotation

from dream2real.execution.planning import CollisionChecker
from dream2real.scan.camera import project

if TYPE_CHECKING:
    from dream2real.execution.pick_place import PickPlace
    from dream2real.perception.model import VoxelField
    from dream2real.scan.camera import Intrinsics

VIEW_SIZE = (320, 240)
VIEW_FOV_DEG = 60.0
# the registration's correspondence distances from each guess: fine only (a guess near the pose: a coarse step
# could pull it onto a neighbour the cluster took in), and coarse to fine (a guess placed by a partial view's
# centre is centimetres off)
ICP_SCHEDULES_M = ((0.008,), (0.03, 0.015, 0.008))
SEEN_THROUGH_WINDOW_PX = 5  # about 4 mm at the view's 0.3-0.45 m
# a registration the camera sees through more than this is not the object (right ones on the dev split: at most 0.29)
MAX_SEEN_THROUGH = 0.4


@dataclass
class Sighting:
    """What the wrist camera saw of the object after the attempt."""

    motion: np.ndarray | None  # the object's scan pose -> where it is now (None: not found)
    error_m: float | None  # the perceived distance of its centroid from the goal's
    points: int  # depth points taken for the object
    fitness: float  # the fraction of them the registered object explains (within 8 mm)
    message: str
    seen_through: float = 0.0  # the share of the registered object in view that the camera sees past

    def to_dict(self) -> dict[str, Any]:
        return {"found": self.motion is not None, "error_m": None if self.error_m is None else round(self.error_m, 4),
                "points": self.points, "fitness": round(self.fitness, 3),
                "seen_through": round(self.seen_through, 3), "message": self.message}


def _view_pose(centre: np.ndarray, base: np.ndarray) -> list[np.ndarray]:
    """Camera poses looking at ``centre`` from above, leaning towards the robot's base (most reachable first)."""
    from dream2real.scan.camera import look_at

    towards = np.asarray(base, float)[:2] - centre[:2]
    towards = towards / max(np.linalg.norm(towards), 1e-9)
    out = []
    for back, up in ((0.2, 0.35), (0.1, 0.4), (0.3, 0.25), (0.0, 0.45)):
        eye = centre + np.array([*(towards * back), up])
        out.append(look_at(eye, centre))
    return out


def look(pp: PickPlace, obj_points: np.ndarray, background: VoxelField | None, goal: np.ndarray,
         tol_m: float) -> Sighting:
    """Move the wrist camera over where ``goal`` (a motion of the object from its scan pose) puts the object,
    find the object in its depth image and register its perceived ``obj_points`` (scan pose) to it."""
    from dream2real.scan.camera import Intrinsics, backproject
    from dream2real.sim.robot import CAMERA_IN_TOOL
    from dream2real.utils.o3d import import_open3d

    o3d = import_open3d()
    c_scan = obj_points.mean(0)
    c_goal = goal[:3, :3] @ c_scan + goal[:3, 3]
    intr = Intrinsics.from_fov(*VIEW_SIZE, VIEW_FOV_DEG)
    q_view = None
    state = pp.p.saveState(physicsClientId=pp.cid)  # IK and the checks set joints: physics must not see that
    try:
        for cam in _view_pose(c_goal, np.asarray(pp.robot.base_position, float)):
            q = pp._ik(cam @ np.linalg.inv(CAMERA_IN_TOOL), pp.robot.joints())
            if q is not None and CollisionChecker(pp.world, margin=0.002).valid(q):
                q_view = q
                break
    finally:
        pp.p.restoreState(state, physicsClientId=pp.cid)
        pp.p.removeState(state, physicsClientId=pp.cid)
    if q_view is None or not pp.move_to(q_view):
        return Sighting(None, None, 0, 0.0, "the wrist camera could not be brought over the goal")
    cam_pose = pp.robot.camera_pose()
    _, depth, _ = pp.world.render(intr, cam_pose)  # the depth image only: no simulator labels
    pts, _ = backproject(depth, intr, cam_pose, stride=2)
    # what the scene model explains is not the object: the support and the other objects as scanned
    if background is not None and len(pts):
        pts = pts[background.query(pts.astype(np.float32)) > 0.006]
    pts = pts[np.linalg.norm(pts - c_goal, axis=1) < 0.35] if len(pts) else pts
    if len(pts) < 30:
        return Sighting(None, None, int(len(pts)), 0.0, "the wrist camera saw nothing off the scanned scene near the "
                                                           "goal")
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts.astype(np.float64)))
    labels = np.asarray(cloud.cluster_dbscan(eps=0.012, min_points=8))
    best, best_d = None, np.inf
    for k in set(labels.tolist()) - {-1}:
        member = pts[labels == k]
        if len(member) < 30:
            continue
        d = float(np.linalg.norm(member.mean(0) - c_goal))
        if d < best_d:
            best, best_d = member, d
    if best is None:
        return Sighting(None, None, 0, 0.0, "no cluster of depth points large enough for the object near the goal")
    seen = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(best.astype(np.float64)))
    P = np.asarray(obj_points, np.float64)
    model = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(P))
    # what the camera sees past: its depth image, each pixel the nearest reading about it (a model a few
    # millimetres larger than the object, or a registration a pixel off, is not seen through at its outline)
    nearest = ndimage.minimum_filter(depth, size=SEEN_THROUGH_WINDOW_PX)
    fit, through, score, motion = 0.0, 0.0, -np.inf, None
    for guess, schedule in product(_guesses(goal, c_scan, best.mean(0)), ICP_SCHEDULES_M):
        T = np.linalg.inv(guess)
        for dist in schedule:
            # observed -> scan pose: every observed point must be explained by the model (a scan sees all of it)
            reg = o3d.pipelines.registration.registration_icp(
                seen, model, dist, T, o3d.pipelines.registration.TransformationEstimationPointToPoint(),
                o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=40))
            T = np.asarray(reg.transformation)
        M = np.linalg.inv(T)
        # the one-sided fitness cannot tell a pose whose unseen part hangs where the camera sees the table:
        # the share of the model it sees past counts against it
        s_through = seen_through(P @ M[:3, :3].T + M[:3, 3], nearest, intr, cam_pose)
        if reg.fitness - s_through > score + 1e-6:
            fit, through, score, motion = float(reg.fitness), s_through, float(reg.fitness) - s_through, M
    if motion is None or fit < 0.6 or through > MAX_SEEN_THROUGH:
        # the camera sees past much of where the best registration puts the object: what it took for the object
        # is something else (a neighbour nearest the goal, while the object itself is hidden)
        return Sighting(None, None, int(len(best)), fit, f"the object model does not fit what the wrist camera saw "
                                                          f"(fitness {fit:.2f}, seen through {through:.2f})", through)
    c_now = motion[:3, :3] @ c_scan + motion[:3, 3]
    err = float(np.linalg.norm(c_now - c_goal))
    where = "at the goal" if err <= tol_m else f"{err * 100:.1f} cm from the goal"
    return Sighting(motion, err, int(len(best)), fit, f"the wrist camera sees it {where}", through)


def seen_through(points: np.ndarray, nearest_depth: np.ndarray, intr: Intrinsics, cam_to_world: np.ndarray,
                 margin: float = 0.01) -> float:
    """The share of ``points`` (world frame) in the camera's view that it sees past: each is more than
    ``margin`` in front of the nearest depth reading about its pixel, where the object would have hidden what
    the camera saw. 0 where none is in view; pixels without a reading (0) never count."""
    uv, z = project(points, intr, cam_to_world)
    h, w = nearest_depth.shape
    with np.errstate(invalid="ignore"):
        u, v = np.floor(uv[:, 0]), np.floor(uv[:, 1])
        inside = (z > 0) & (u >= 0) & (v >= 0) & (u < w) & (v < h)
    if not inside.any():
        return 0.0
    d = nearest_depth[v[inside].astype(np.int64), u[inside].astype(np.int64)]
    return float(np.mean(z[inside] < d - margin))


def _guesses(goal: np.ndarray, c_scan: np.ndarray, c_seen: np.ndarray) -> list[np.ndarray]:
    """Initial poses for the registration: the goal itself, then the goal's orientation, tipped onto each side
    and turned about the vertical, moved to the seen cluster's centre."""
    out = [goal]
    tips = [Rotation.identity()] + [Rotation.from_rotvec(np.deg2rad(a) * np.asarray(ax, float))
                                    for ax in ((1, 0, 0), (0, 1, 0)) for a in (90, -90)]
    for tip in tips:
        for yaw in (0.0, 90.0, 180.0, 270.0):
            R = (Rotation.from_euler("z", yaw, degrees=True) * tip).as_matrix() @ goal[:3, :3]
            T = np.eye(4)
            T[:3, :3] = R
            T[:3, 3] = c_seen - R @ c_scan
            out.append(T)
    return out
