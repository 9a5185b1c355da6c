"""Point-splat renders: the object appears where its pose projects; distractors hidden."""

from __future__ import annotations

import numpy as np

from dream2real.imagination.render import PointRenderer, square_intrinsics
from dream2real.scan.camera import project


def _pose(x, y, z):
    T = np.eye(4)
    T[:3, 3] = [x, y, z]
    return T


def test_object_appears_where_its_pose_projects(scene):
    r = PointRenderer(scene, 1, [2], size=96)
    poses = np.stack([_pose(-0.1, 0.1, 0.03), _pose(0.15, -0.12, 0.03)])
    ims = r.render(poses).numpy()
    assert ims.shape == (2, 1, 3, 96, 96) and ims.dtype == np.uint8
    intr = square_intrinsics(scene.intrinsics, 96)
    for k, T in enumerate(poses):
        uv, _ = project(T[None, :3, 3], intr, scene.poses[0])
        u, v = np.rint(uv[0]).astype(int)
        assert tuple(ims[k, 0, :, v, u]) == (255, 0, 0)  # the ball is pure red
        # and it is gone from where it was scanned
        uv0, _ = project(scene.object(1).centroid[None], intr, scene.poses[0])
        u0, v0 = np.rint(uv0[0]).astype(int)
        assert tuple(ims[k, 0, :, v0, u0]) != (255, 0, 0)


def test_distractors_hidden_unless_shown_and_several_views(scene):
    hidden = PointRenderer(scene, 1, [2], size=64, views=(0, 1))
    shown = PointRenderer(scene, 1, [2, 3], size=64, views=(0, 1))
    green = np.array([0, 255, 0])[:, None, None]
    bg_h = hidden.render_background(0).numpy()
    bg_s = shown.render_background(0).numpy()
    assert not np.any(np.all(bg_h == green, axis=0))
    assert np.any(np.all(bg_s == green, axis=0))
    ims = hidden.render(np.stack([_pose(-0.1, 0.1, 0.03)]))
    assert ims.shape == (1, 2, 3, 64, 64)


def test_one_view_visual_model(scene):
    r = PointRenderer(scene, 1, [2], size=64, visual="one_view")
    assert len(r.q) == len(scene.object(1).first_view_points)
