"""Grasp candidates on the movable object's observed surface.

The paper's robot used a compliant suction cup: a grasp is a point on the surface
plus an approach direction along the inward normal. Planners are registered by
name in :data:`GRASP_PLANNERS`, so another grasp planner (e.g. a learned grasp
network) plugs in by registering a factory that returns a :class:`GraspPlanner`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from dream2real.registry import Registry


@dataclass
class GraspCandidate:
    """A suction grasp: touch ``position`` with the tool moving along ``approach``."""

    position: np.ndarray  # (3,) world point on the object's surface
    approach: np.ndarray  # (3,) unit direction the tool moves in to make contact (= -surface normal)
    quality: float  # higher is better, in [0, 1]
    scores: dict[str, float] = field(default_factory=dict)  # the terms of the quality score

    def tool_pose(self, yaw: float = 0.0) -> np.ndarray:
        """Tool (``panda_grasptarget``) pose at contact: z along the approach, roll ``yaw`` about it.

        The roll reference is world x (the Panda's canonical top-down hand has x = world x),
        falling back to world y when the approach is nearly horizontal along x.
        """
        z = self.approach / np.linalg.norm(self.approach)
        ref = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        x = ref - ref.dot(z) * z
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        c, s = np.cos(yaw), np.sin(yaw)
        x, y = c * x + s * y, -s * x + c * y
        T = np.eye(4)
        T[:3, :3] = np.stack([x, y, z], axis=1)
        T[:3, 3] = self.position
        return T

    def to_dict(self) -> dict[str, Any]:
        return {"position": np.round(self.position, 5).tolist(), "approach": np.round(self.approach, 5).tolist(),
                "quality": round(float(self.quality), 4),
                "scores": {k: round(float(v), 4) for k, v in self.scores.items()}}


class GraspPlanner(Protocol):
    """Anything that proposes ranked grasps (best first) from an object's surface points."""

    def candidates(self, points: np.ndarray, normals: np.ndarray) -> list[GraspCandidate]: ...


GRASP_PLANNERS: Registry[GraspPlanner] = Registry("grasp planner")


@dataclass
class SuctionConfig:
    cup_radius: float = 0.012  # patch that must be flat for the cup to seal (m)
    max_tilt_deg: float = 60.0  # approach at most this far from straight down (the table blocks the rest)
    flat_tol: float = 0.0015  # RMS distance of the patch from its plane at which flatness scores exp(-1)
    com_sigma: float = 0.025  # lever arm (m) from the centre of mass at which that term scores exp(-1/2)
    clearance_radius: float = 0.02  # the fingertip pads' half-diagonal: this disc must be free above the contact
    max_protrusion: float = 0.002  # surface within the disc above the contact plane by more: a dimple, rejected
    min_neighbours: int = 8  # fewer surface points in the patch: not enough evidence of a surface
    max_samples: int = 400  # candidate centres examined
    nms_radius: float = 0.01  # keep one candidate per this distance
    top_k: int = 20
    seed: int = 0
    weights: tuple[float, float, float] = (0.4, 0.4, 0.2)  # flatness, centre of mass, uprightness


@GRASP_PLANNERS.register("suction")
class SuctionGraspPlanner:
    """Analytic suction grasps: flat patches near the centre of mass, approached along the normal."""

    def __init__(self, cfg: SuctionConfig | None = None) -> None:
        self.cfg = cfg or SuctionConfig()

    def candidates(self, points: np.ndarray, normals: np.ndarray) -> list[GraspCandidate]:
        from scipy.spatial import cKDTree

        cfg = self.cfg
        pts = np.asarray(points, np.float64)
        nrm = np.asarray(normals, np.float64)
        if len(pts) < cfg.min_neighbours or pts.shape != nrm.shape:
            return []
        nrm = nrm / np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-9)
        # centre of mass: the centroid of the observed surface, its height taken from the bounding
        # box because a scan sees the top more densely than the sides
        com = pts.mean(0)
        com[2] = 0.5 * (pts[:, 2].min() + pts[:, 2].max())
        tree = cKDTree(pts)
        rng = np.random.default_rng(cfg.seed)
        cos_tilt = np.cos(np.deg2rad(cfg.max_tilt_deg))
        eligible = np.flatnonzero(nrm[:, 2] >= cos_tilt)
        if len(eligible) == 0:
            return []
        if len(eligible) > cfg.max_samples:
            # favour points near the centre of mass without excluding the rest
            d = np.linalg.norm(pts[eligible, :2] - com[:2], axis=1)
            w = np.exp(-0.5 * (d / (2 * cfg.com_sigma)) ** 2) + 0.05
            eligible = rng.choice(eligible, cfg.max_samples, replace=False, p=w / w.sum())
        cands: list[GraspCandidate] = []
        wf, wc, wu = cfg.weights
        for i in eligible:
            nb = tree.query_ball_point(pts[i], cfg.cup_radius)
            if len(nb) < cfg.min_neighbours:
                continue
            patch = pts[nb]
            centre = patch.mean(0)
            _, s, vt = np.linalg.svd(patch - centre, full_matrices=False)
            n = vt[2]
            if n.dot(nrm[nb].mean(0)) < 0:
                n = -n  # outward, like the fused normals
            if n[2] < cos_tilt:
                continue
            # the cup's footprint must not sink into a dimple: nothing nearby may rise above the contact plane
            around = pts[tree.query_ball_point(pts[i], cfg.clearance_radius)]
            if np.max((around - pts[i]) @ n) > cfg.max_protrusion:
                continue
            rms = float(s[2] / np.sqrt(len(nb)))
            flat = float(np.exp(-rms / cfg.flat_tol))
            # lever arm of gravity about the contact: distance of the CoM from the approach line
            rel = com - pts[i]
            arm = float(np.linalg.norm(rel - rel.dot(n) * n))
            com_score = float(np.exp(-0.5 * (arm / cfg.com_sigma) ** 2))
            upright = float(n[2])
            q = wf * flat + wc * com_score + wu * upright
            cands.append(GraspCandidate(pts[i].copy(), -n, q, {"flatness": flat, "centre_of_mass": com_score,
                                                              "upright": upright, "patch_rms_m": rms}))
        cands.sort(key=lambda c: -c.quality)
        kept: list[GraspCandidate] = []
        for c in cands:  # non-maximum suppression so the top-k are spread over the surface
            if all(np.linalg.norm(c.position - k.position) >= cfg.nms_radius for k in kept):
                kept.append(c)
            if len(kept) >= cfg.top_k:
                break
        return kept
