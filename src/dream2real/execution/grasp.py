"""Grasp candidates on the movable object's observed surface.

The paper's robot used a compliant suction cup: a suction grasp is a point on the surface
plus an approach direction along the inward normal (``suction``). The Panda's own
parallel-jaw hand needs two contacts facing each other across the object (``antipodal``):
a grasp centre, a closing axis, an opening width and an approach perpendicular to the
closing axis. Planners are registered by name in :data:`GRASP_PLANNERS`, so another grasp
planner (e.g. a learned grasp network) plugs in by registering a factory that returns a
:class:`GraspPlanner`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from dream2real.registry import Registry


@dataclass
class GraspCandidate:
    """A suction grasp (touch ``position`` with the tool moving along ``approach``) or, with ``closing`` and
    ``width``, a parallel-jaw grasp (the fingers close along ``closing`` on the two sides of ``position``)."""

    position: np.ndarray  # (3,) world point: on the surface (suction) or between the two contacts (jaw)
    approach: np.ndarray  # (3,) unit direction the tool moves in to make contact (suction: -surface normal)
    quality: float  # higher is better, in [0, 1]
    scores: dict[str, float] = field(default_factory=dict)  # the terms of the quality score
    closing: np.ndarray | None = None  # (3,) unit axis the fingers close along (jaw grasps only)
    width: float | None = None  # distance between the two contacts (m; jaw grasps only)
    # each finger's opening beyond half the width on the way in (m; jaw grasps only; None: the hand's default)
    spread: float | None = None

    def tool_pose(self, yaw: float = 0.0) -> np.ndarray:
        """Tool (``panda_grasptarget``) pose at contact: z along the approach, roll ``yaw`` about it.

        For a jaw grasp y is the closing axis (the Panda's fingers slide along its hand's y), so only ``yaw`` 0
        and pi (the hand turned over) give the same grasp. Otherwise the roll reference is world x (the
        Panda's canonical top-down hand has x = world x), falling back to world y when the approach is nearly
        horizontal along x.
        """
        z = self.approach / np.linalg.norm(self.approach)
        if self.closing is not None:
            y = self.closing - self.closing.dot(z) * z
            y /= np.linalg.norm(y)
            x = np.cross(y, z)
        else:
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
        d = {"position": np.round(self.position, 5).tolist(), "approach": np.round(self.approach, 5).tolist(),
             "quality": round(float(self.quality), 4),
             "scores": {k: round(float(v), 4) for k, v in self.scores.items()}}
        if self.closing is not None and self.width is not None:
            d.update(closing=np.round(self.closing, 5).tolist(), width_m=round(float(self.width), 5))
        if self.spread is not None:
            d["spread_m"] = round(float(self.spread), 5)
        return d


class GraspPlanner(Protocol):
    """Anything that proposes ranked grasps (best first) from an object's surface points, for one hand."""

    hand: str  # the hand (``execution.hand``) its grasps are for

    def candidates(self, points: np.ndarray, normals: np.ndarray) -> list[GraspCandidate]: ...


GRASP_PLANNERS: Registry[GraspPlanner] = Registry("grasp planner")


def _surface(points: np.ndarray, normals: np.ndarray,
             min_points: int) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(points, unit normals, centre of mass) of an observed surface; None when too few or mismatched.

    The centre of mass is the surface's centroid, its height taken from the bounding box because a scan sees
    the top more densely than the sides."""
    pts = np.asarray(points, np.float64)
    nrm = np.asarray(normals, np.float64)
    if len(pts) < min_points or pts.shape != nrm.shape:
        return None
    nrm = nrm / np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-9)
    com = pts.mean(0)
    com[2] = 0.5 * (pts[:, 2].min() + pts[:, 2].max())
    return pts, nrm, com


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

    hand = "suction"

    def __init__(self, cfg: SuctionConfig | None = None) -> None:
        self.cfg = cfg or SuctionConfig()

    def candidates(self, points: np.ndarray, normals: np.ndarray) -> list[GraspCandidate]:
        from scipy.spatial import cKDTree

        cfg = self.cfg
        surface = _surface(points, normals, cfg.min_neighbours)
        if surface is None:
            return []
        pts, nrm, com = surface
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


@dataclass
class AntipodalConfig:
    max_width: float = 0.075  # the Panda opens 8 cm (what the open fingers may touch is checked on the real scene)
    min_width: float = 0.008
    friction_deg: float = 20.0  # each contact normal within this of the closing line (inside the friction cone)
    max_points: int = 500  # surface points paired (a random subset: all pairs are scored at once)
    max_pairs: int = 3000  # antipodal pairs kept for the approaches
    approaches: int = 12  # approach directions tried around each closing axis
    max_rise: float = 0.2  # an approach's z at most this: from above or the side, never from below (the support)
    palm_depth: float = 0.04  # the palm is this far behind the grasp centre: the object may not reach further back
    com_sigma: float = 0.03  # distance of the grasp centre from the centre of mass that scores exp(-1/2)
    nms_radius: float = 0.01  # one candidate per this distance and ...
    nms_angle_deg: float = 25.0  # ... per this angle between approaches
    top_k: int = 40
    seed: int = 0
    weights: tuple[float, float, float] = (0.3, 0.4, 0.3)  # antipodality, centre of mass, from above
    # what the open fingers sweep about the grasp centre (the Panda's): as wide as a finger (lateral half-width),
    # from their tips (1 cm beyond the centre) back along the approach over the finger's length, plus the hand's
    # back-off from a support (the tool point may be set back up to 14 mm)
    finger_half_width: float = 0.017
    finger_reach: tuple[float, float] = (-0.05, 0.01)
    open_margin: float = 0.012  # each finger opens this much beyond the furthest it must pass
    max_reach: float = 0.039  # the furthest the object may reach from the centre there (a finger travels 4 cm)


@GRASP_PLANNERS.register("antipodal")
class AntipodalGraspPlanner:
    """Parallel-jaw grasps from pairs of surface points whose normals face away from each other along the line
    joining them (both inside the friction cone), approached perpendicular to that line."""

    hand = "parallel-jaw"

    def __init__(self, cfg: AntipodalConfig | None = None) -> None:
        self.cfg = cfg or AntipodalConfig()

    def _reach(self, pts: np.ndarray, centre: np.ndarray, axis: np.ndarray, approach: np.ndarray) -> float:
        """How far the object reaches from the grasp centre along the closing axis within the slab the open
        fingers sweep on their way in (m). A pair of contacts near the foot of a banana is narrower than the
        banana is higher up, where the open fingers also pass: opened only past the pair they would run into it."""
        cfg = self.cfg
        q = pts - centre
        t = q @ approach
        lateral = q @ np.cross(axis, approach)
        band = (t >= cfg.finger_reach[0]) & (t <= cfg.finger_reach[1]) & (np.abs(lateral) <= cfg.finger_half_width)
        return float(np.abs(q[band] @ axis).max()) if band.any() else 0.0

    def candidates(self, points: np.ndarray, normals: np.ndarray) -> list[GraspCandidate]:
        cfg = self.cfg
        surface = _surface(points, normals, 2)
        if surface is None:
            return []
        pts, nrm, com = surface
        rng = np.random.default_rng(cfg.seed)
        if len(pts) > cfg.max_points:
            keep = rng.choice(len(pts), cfg.max_points, replace=False)
            pts_s, nrm_s = pts[keep], nrm[keep]
        else:
            pts_s, nrm_s = pts, nrm
        # every pair at once: u runs from i to j; the outward normal at i must point along -u, at j along +u
        d = pts_s[None, :, :] - pts_s[:, None, :]
        w = np.linalg.norm(d, axis=2)
        u = d / np.maximum(w, 1e-9)[..., None]
        cos_i = -np.einsum("ik,ijk->ij", nrm_s, u)
        cos_j = np.einsum("jk,ijk->ij", nrm_s, u)
        cos_f = np.cos(np.deg2rad(cfg.friction_deg))
        ok = (w >= cfg.min_width) & (w <= cfg.max_width) & (cos_i >= cos_f) & (cos_j >= cos_f)
        ok &= np.triu(np.ones_like(ok), 1)  # each unordered pair once
        ii, jj = np.nonzero(ok)
        if len(ii) == 0:
            return []
        if len(ii) > cfg.max_pairs:
            pick = rng.choice(len(ii), cfg.max_pairs, replace=False)
            ii, jj = ii[pick], jj[pick]
        centre = 0.5 * (pts_s[ii] + pts_s[jj])
        axis = u[ii, jj]
        anti = 0.5 * (cos_i[ii, jj] + cos_j[ii, jj])
        # approaches: unit vectors perpendicular to the closing axis, at evenly spaced angles about it
        ref = np.where(np.abs(axis[:, 2:3]) < 0.9, np.array([[0.0, 0.0, 1.0]]), np.array([[1.0, 0.0, 0.0]]))
        e1 = np.cross(axis, ref)
        e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
        e2 = np.cross(axis, e1)
        ang = np.linspace(0.0, 2 * np.pi, cfg.approaches, endpoint=False)
        appr = np.cos(ang)[None, :, None] * e1[:, None, :] + np.sin(ang)[None, :, None] * e2[:, None, :]
        down = -appr[..., 2]  # 1 for straight down
        # how far the object reaches back towards the palm from the grasp centre, per approach
        # max over points of (p - c) . (-a) = c . a - min over points of p . a
        behind = np.einsum("kd,kad->ka", centre, appr) - (appr.reshape(-1, 3) @ pts_s.T).min(axis=1).reshape(
            appr.shape[:2])
        valid = (appr[..., 2] <= cfg.max_rise) & (behind <= cfg.palm_depth)
        com_score = np.exp(-0.5 * (np.linalg.norm(centre - com, axis=1) / cfg.com_sigma) ** 2)
        wa, wc, wd = cfg.weights
        q = wa * anti[:, None] + wc * com_score[:, None] + wd * np.clip(down, 0.0, 1.0)
        q = np.where(valid, q, -np.inf)
        order = np.argsort(-q, axis=None, kind="stable")
        cos_nms = np.cos(np.deg2rad(cfg.nms_angle_deg))
        kept: list[GraspCandidate] = []
        for flat in order:  # greedy suppression over the best first; stops after top_k (a few hundred looks)
            k, a = divmod(int(flat), cfg.approaches)
            if not np.isfinite(q[k, a]):
                break
            c, ap = centre[k], appr[k, a]
            if any(np.linalg.norm(c - g.position) < cfg.nms_radius and float(ap @ g.approach) > cos_nms
                   for g in kept):
                continue
            width = float(w[ii[k], jj[k]])
            reach = max(self._reach(pts, c, axis[k], ap), 0.5 * width)
            if reach > cfg.max_reach:
                continue  # the object is wider than the hand opens where the fingers pass: they cannot straddle it
            kept.append(GraspCandidate(c.copy(), ap.copy(), float(q[k, a]),
                                       {"antipodal": float(anti[k]), "centre_of_mass": float(com_score[k]),
                                        "from_above": float(max(down[k, a], 0.0))},
                                       closing=axis[k].copy(), width=width,
                                       spread=reach - 0.5 * width + cfg.open_margin))
            if len(kept) >= cfg.top_k:
                break
        return kept
