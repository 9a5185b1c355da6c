"""Suction grasp candidates on synthetic observed surfaces."""

from __future__ import annotations

import numpy as np
import pytest

from dream2real.errors import UserError
from dream2real.execution.grasp import GRASP_PLANNERS, GraspCandidate, SuctionConfig, SuctionGraspPlanner


def box_surface(extents=(0.1, 0.06, 0.04), n_per_m2: float = 4e5, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Points and outward normals on a box's top and four sides (its bottom is on the table, unseen)."""
    rng = np.random.default_rng(seed)
    ex = np.asarray(extents) / 2
    pts, nrm = [], []
    for axis in range(3):
        for sign in (1.0, -1.0):
            if axis == 2 and sign < 0:
                continue
            others = [a for a in range(3) if a != axis]
            area = 4 * ex[others[0]] * ex[others[1]]
            k = int(area * n_per_m2)
            p = np.zeros((k, 3))
            p[:, axis] = sign * ex[axis]
            for a in others:
                p[:, a] = rng.uniform(-ex[a], ex[a], k)
            n = np.zeros((k, 3))
            n[:, axis] = sign
            pts.append(p)
            nrm.append(n)
    pts = np.vstack(pts) + np.array([0.0, 0.0, ex[2]])
    return pts + rng.normal(0, 0.0003, pts.shape), np.vstack(nrm)


def test_box_top_preferred_and_approach_along_normal():
    pts, nrm = box_surface()
    cands = SuctionGraspPlanner().candidates(pts, nrm)
    assert cands, "a box's flat top must give suction grasps"
    best = cands[0]
    assert best.position[2] == pytest.approx(0.04, abs=2e-3)  # on the top face
    assert np.allclose(best.approach, [0, 0, -1], atol=0.05)  # straight down, along the inward normal
    assert np.linalg.norm(best.position[:2]) < 0.02  # near the centre of mass
    qualities = [c.quality for c in cands]
    assert qualities == sorted(qualities, reverse=True)
    # non-maximum suppression spreads the candidates out
    P = np.array([c.position for c in cands])
    d = np.linalg.norm(P[:, None] - P[None], axis=-1) + np.eye(len(P))
    assert d.min() >= SuctionConfig().nms_radius - 1e-9


def test_sphere_approach_follows_the_normal():
    rng = np.random.default_rng(1)
    n = rng.normal(size=(6000, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    centre = np.array([0.1, -0.1, 0.04])
    pts = centre + 0.04 * n
    cands = SuctionGraspPlanner(SuctionConfig(flat_tol=0.004)).candidates(pts, n)
    assert cands
    for c in cands:
        radial = (c.position - centre) / np.linalg.norm(c.position - centre)
        assert np.dot(-c.approach, radial) > 0.97
        assert c.approach[2] < -np.cos(np.deg2rad(60)) + 1e-6  # never from below
    assert cands[0].approach[2] < -0.95  # the top is nearest to the centre of mass line


def test_tool_pose_is_rigid_and_points_along_approach():
    c = GraspCandidate(np.array([0.1, 0.2, 0.3]), np.array([0.3, 0.0, -0.95]) / np.linalg.norm([0.3, 0, -0.95]), 1.0)
    for yaw in (0.0, 1.0, -2.0):
        T = c.tool_pose(yaw)
        R = T[:3, :3]
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.linalg.det(R) == pytest.approx(1.0)
        assert np.allclose(R[:, 2], c.approach)
        assert np.allclose(T[:3, 3], c.position)


def test_no_candidates_without_upward_surface():
    pts, nrm = box_surface()
    assert SuctionGraspPlanner().candidates(pts, -np.abs(nrm) - [0, 0, 1]) == []  # all facing down
    assert SuctionGraspPlanner().candidates(np.zeros((3, 3)), np.tile([0, 0, 1.0], (3, 1))) == []


def test_planner_registry_is_pluggable():
    assert "suction" in GRASP_PLANNERS.names()
    with pytest.raises(UserError, match="unknown grasp planner"):
        GRASP_PLANNERS.get("no-such-planner")

    class TopCentre:
        def candidates(self, points, normals):
            return [GraspCandidate(points.mean(0), np.array([0, 0, -1.0]), 1.0)]

    if "test-top-centre" not in GRASP_PLANNERS:
        GRASP_PLANNERS.register("test-top-centre")(TopCentre)
    pts, nrm = box_surface()
    assert len(GRASP_PLANNERS.create("test-top-centre").candidates(pts, nrm)) == 1


def test_dimple_is_avoided():
    """A pit in the middle of the top (like an apple's stem cavity): the cup's pads would hit its rim."""
    pts, nrm = box_surface(extents=(0.08, 0.08, 0.04))
    r = np.linalg.norm(pts[:, :2], axis=1)
    top = np.isclose(pts[:, 2], 0.04, atol=2e-3)
    pit = top & (r < 0.015)
    pts[pit, 2] -= 0.008 * (1 - r[pit] / 0.015)  # a cone-shaped dimple, 8 mm deep at the centre
    cands = SuctionGraspPlanner().candidates(pts, nrm)
    assert cands
    for c in cands:
        assert np.linalg.norm(c.position[:2]) > 0.015 or c.position[2] < 0.035  # never in or at the pit's edge
    assert np.linalg.norm(cands[0].position[:2]) > 0.02


def cylinder_surface(radius=0.028, length=0.15, lying=True, n=3000, seed=0) -> tuple[np.ndarray, np.ndarray]:
    """A can or bottle body's side, lying along y on the table (or standing), without the unseen underside."""
    rng = np.random.default_rng(seed)
    ang = rng.uniform(0, 2 * np.pi, n)
    s = rng.uniform(-length / 2, length / 2, n)
    if lying:
        nrm = np.stack([np.cos(ang), np.zeros(n), np.sin(ang)], 1)
        pts = nrm * radius + np.stack([np.zeros(n), s, np.full(n, radius)], 1)
    else:
        nrm = np.stack([np.cos(ang), np.sin(ang), np.zeros(n)], 1)
        pts = nrm * radius + np.stack([np.zeros(n), np.zeros(n), s + length / 2], 1)
    keep = nrm[:, 2] > -0.3
    return pts[keep], nrm[keep]


def test_antipodal_grasps_close_across_a_lying_cylinder():
    from dream2real.execution.grasp import AntipodalGraspPlanner

    pts, nrm = cylinder_surface()
    cands = GRASP_PLANNERS.create("antipodal").candidates(pts, nrm)
    assert cands and isinstance(GRASP_PLANNERS.create("antipodal"), AntipodalGraspPlanner)
    for g in cands[:10]:
        assert g.closing is not None and g.width is not None
        assert abs(g.closing[1]) < 0.2  # across the body, not along its axis (y)
        assert 0.045 < g.width < 0.058  # a chord near the diameter (5.6 cm), inside the friction cone
        assert abs(g.approach @ g.closing) < 1e-6 and g.approach[2] <= 0.2  # perpendicular, never from below
        # the centre lies near the axis (the line x = 0, z = r)
        assert np.hypot(g.position[0], g.position[2] - 0.028) < 0.012
        T = g.tool_pose(0.0)
        np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-9)
        np.testing.assert_allclose(T[:3, 1], g.closing / np.linalg.norm(g.closing), atol=1e-9)  # fingers slide on y
        np.testing.assert_allclose(T[:3, 2], g.approach, atol=1e-9)
    assert cands[0].approach[2] < -0.8  # the best come from above
    assert cands[0].to_dict()["width_m"] == round(cands[0].width, 5)


def test_antipodal_grasps_keep_the_palm_off_a_tall_object():
    pts, nrm = cylinder_surface(radius=0.03, length=0.2, lying=False)
    cands = GRASP_PLANNERS.create("antipodal").candidates(pts, nrm)
    assert cands
    for g in cands:
        if g.approach[2] < -0.9:  # from above: the grasp is within the finger length of the top
            assert 0.2 - g.position[2] <= 0.04 + 1e-6


def test_no_antipodal_grasp_on_an_object_wider_than_the_hand_opens():
    pts, nrm = box_surface(extents=(0.12, 0.12, 0.04))  # sides 12 cm apart; the top has no opposite face
    assert GRASP_PLANNERS.create("antipodal").candidates(pts, nrm) == []


def test_the_jaw_opens_past_what_its_fingers_sweep_not_only_the_contacts():
    """A solid standing on its narrow end (a frustum, 2.4 cm across at its foot, 5 cm at its top): contacts
    near the foot are close together, but fingers coming from above pass the wide top on their way down."""
    rng = np.random.default_rng(0)
    n, h, r0, r1 = 4000, 0.04, 0.012, 0.025
    z = rng.uniform(0, h, n)
    ang = rng.uniform(0, 2 * np.pi, n)
    r = r0 + (r1 - r0) * z / h
    pts = np.stack([r * np.cos(ang), r * np.sin(ang), z], 1)
    slope = (r1 - r0) / h
    nrm = np.stack([np.cos(ang), np.sin(ang), np.full(n, -slope)], 1)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    cands = GRASP_PLANNERS.create("antipodal").candidates(pts, nrm)
    low = [g for g in cands if g.position[2] < 0.02 and g.approach[2] < -0.9]
    assert low, "expected grasps on the narrow lower part, from above"
    for g in low:
        assert g.width < 2 * r1 - 0.005  # the contacts are on the narrow part ...
        # ... but the open fingers clear the wide top they pass (its radius, and a margin)
        assert 0.5 * g.width + g.spread >= r1 + 0.01
    # the hand opens that far (capped at its travel), and first tries wide open
    from dream2real.execution.hands import HANDS, MAX_OPENING

    jaw = HANDS.create("parallel-jaw")
    g = low[0]
    assert jaw.opening(g, False) == pytest.approx(min(MAX_OPENING, 0.5 * g.width + g.spread))
    assert jaw.variants(g)[0].spread == pytest.approx(MAX_OPENING - 0.5 * g.width) and jaw.variants(g)[-1] is g
