"""The Franka Panda from ``pybullet_data`` with a wrist-mounted RGB-D camera."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

if TYPE_CHECKING:
    from dream2real.sim.world import SimWorld

from dream2real.sim.world import PANDA_HOME

PANDA_BASE = (-0.5, 0.0, 0.0)
TOOL_LINK_NAME = "panda_grasptarget"
# Camera frame relative to the tool frame: optical axis along the tool's z (out of the
# gripper), 3 cm ahead of the fingertips so the fingers stay out of view.
CAMERA_IN_TOOL = np.array([[1.0, 0, 0, 0.0], [0, 1.0, 0, 0.0], [0, 0, 1.0, 0.03], [0, 0, 0, 1.0]])


def pose_matrix(pos, quat_xyzw) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(quat_xyzw).as_matrix()
    T[:3, 3] = pos
    return T


class Panda:
    def __init__(self, world: SimWorld, base_position=PANDA_BASE) -> None:
        import pybullet_data

        p, cid = world.p, world.client
        self.p, self.cid = p, cid
        self.base_position = tuple(float(x) for x in base_position)
        self.body = p.loadURDF(f"{pybullet_data.getDataPath()}/franka_panda/panda.urdf", list(base_position),
                               useFixedBase=True, flags=p.URDF_USE_SELF_COLLISION, physicsClientId=cid)
        self.arm_joints: list[int] = []
        self.finger_joints: list[int] = []
        self.lower, self.upper = [], []
        self.tool_link = -1
        for j in range(p.getNumJoints(self.body, physicsClientId=cid)):
            info = p.getJointInfo(self.body, j, physicsClientId=cid)
            jtype, link = info[2], info[12].decode()
            if link == TOOL_LINK_NAME:
                self.tool_link = j
            if jtype == p.JOINT_REVOLUTE:
                self.arm_joints.append(j)
                self.lower.append(info[8])
                self.upper.append(info[9])
            elif jtype == p.JOINT_PRISMATIC:
                self.finger_joints.append(j)
        if self.tool_link < 0 or len(self.arm_joints) != 7:
            raise RuntimeError("unexpected Panda URDF: tool link or 7 arm joints not found")
        self.set_joints(PANDA_HOME)
        for j in self.finger_joints:
            p.resetJointState(self.body, j, 0.04, physicsClientId=cid)
        # the real hand's fingers are coupled and close symmetrically about the hand's centre line; independent
        # joints let the first finger to touch push the object aside (a ball rolls away from the grasp)
        gear = p.createConstraint(self.body, self.finger_joints[0], self.body, self.finger_joints[1],
                                  p.JOINT_GEAR, [1, 0, 0], [0, 0, 0], [0, 0, 0], physicsClientId=cid)
        p.changeConstraint(gear, gearRatio=-1, erp=0.1, maxForce=50, physicsClientId=cid)
        # the finger pads are rubber of about a square centimetre, not points: they resist an object turning
        # about the line between them (torque about 0.2 N m at the hand's force). Bullet's default of none lets a
        # bottle held off its centre swing about the fingers
        for j in self.finger_joints:
            p.changeDynamics(self.body, j, spinningFriction=0.005, physicsClientId=cid)

    # -------------------------------------------------------------- kinematics
    def set_joints(self, q) -> None:
        for j, v in zip(self.arm_joints, q, strict=True):
            self.p.resetJointState(self.body, j, float(v), physicsClientId=self.cid)

    def set_fingers(self, opening: float) -> None:
        """Each finger ``opening`` (m) from the hand's centre line, without physics (0 closed, 0.04 wide open)."""
        for j in self.finger_joints:
            self.p.resetJointState(self.body, j, float(opening), physicsClientId=self.cid)

    def fingers(self) -> np.ndarray:
        return np.array([self.p.getJointState(self.body, j, physicsClientId=self.cid)[0] for j in self.finger_joints])

    def joints(self) -> np.ndarray:
        return np.array([self.p.getJointState(self.body, j, physicsClientId=self.cid)[0] for j in self.arm_joints])

    def tool_pose(self) -> np.ndarray:
        st = self.p.getLinkState(self.body, self.tool_link, computeForwardKinematics=True, physicsClientId=self.cid)
        return pose_matrix(st[4], st[5])

    def camera_pose(self) -> np.ndarray:
        """Camera-to-world (OpenCV axes) of the wrist camera at the current joints."""
        return self.tool_pose() @ CAMERA_IN_TOOL

    def solve_ik(self, tool_target: np.ndarray, iterations: int = 8,
                 rest=PANDA_HOME) -> tuple[np.ndarray, float, float]:
        """Iterated damped IK for a tool pose; returns (q, position error m, angle error deg).

        PyBullet's single IK call is approximate for 7-DoF arms; re-solving from the
        last solution a few times converges to sub-millimetre error.
        """
        p = self.p
        pos = tool_target[:3, 3].tolist()
        quat = Rotation.from_matrix(tool_target[:3, :3]).as_quat().tolist()
        lower, upper = np.array(self.lower), np.array(self.upper)
        self.set_joints(rest)
        q = np.array(rest, float)
        for _ in range(iterations):
            sol = p.calculateInverseKinematics(
                self.body, self.tool_link, pos, quat, lowerLimits=self.lower, upperLimits=self.upper,
                jointRanges=(upper - lower).tolist(), restPoses=list(rest), maxNumIterations=100,
                residualThreshold=1e-6, physicsClientId=self.cid)
            q = np.clip(np.array(sol[:7]), lower, upper)
            self.set_joints(q)
        T = self.tool_pose()
        pos_err = float(np.linalg.norm(T[:3, 3] - tool_target[:3, 3]))
        rot_err = float(np.rad2deg((Rotation.from_matrix(T[:3, :3]).inv() * Rotation.from_matrix(tool_target[:3, :3]))
                                   .magnitude()))
        return q, pos_err, rot_err

    def in_collision(self, margin: float = 0.0) -> bool:
        """True if the arm touches anything in the world (self-contacts of adjacent links excluded)."""
        p = self.p
        p.performCollisionDetection(physicsClientId=self.cid)
        for c in p.getContactPoints(bodyA=self.body, physicsClientId=self.cid):
            if c[2] != self.body and c[8] < -margin:
                return True
        return False
