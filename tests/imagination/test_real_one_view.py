"""D2R-One-View on a real RGB-D frame (skipped when ../shared/data/real-tabletop is absent): one frame, camera
at the world origin, so the scene model is built in a support-aligned frame and the goal lands in a bowl."""

from __future__ import annotations

import numpy as np
import pytest

from dream2real.imagination import ImagineConfig, imagine
from dream2real.imagination.poses import solid_points
from dream2real.language.taskspec import Relation, TaskSpec
from dream2real.perception import PerceptionConfig, build_scene_model
from dream2real.perception.fragments import rim_circle
from dream2real.scan.format import load_scan
from tests.perception.conftest import real_frame_scan

# pixels on objects in frame 0 (see tests/perception/test_real.py)
PIXELS = {"pepper can": (175, 265), "white bowl": (400, 340), "teal bowl": (230, 420), "white mug": (300, 250)}


@pytest.fixture(scope="module")
def frame0(real_tabletop_dir, tmp_path_factory):
    scan = load_scan(real_frame_scan(real_tabletop_dir, 0, tmp_path_factory.mktemp("real") / "s"))
    model = build_scene_model(scan, PerceptionConfig(labels="basic", voxel_size=0.006))
    ids = {}
    for name, (u, v) in PIXELS.items():
        win = model.labels[0][v - 2:v + 3, u - 2:u + 3].ravel()
        ids[name] = int(np.bincount(win[win > 0]).argmax())
    return model, ids


def _task(model, ids, movable: str, relation: str, ref: str) -> TaskSpec:
    names = {o.id: o.name for o in model.objects}
    m, r = ids[movable], ids[ref]
    return TaskSpec(f"put the {movable} {relation} the {ref}", m, [r], [i for i in names if i not in (m, r)],
                    f"a {movable} {relation} a {ref}", f"a {movable} and a {ref}", Relation(relation, [r]), names,
                    "test")


def test_frame_is_support_aligned(frame0):
    model, _ = frame0
    n, d = model.support_plane[:3], model.support_plane[3]
    assert n[2] > 0.999 and abs(d) < 0.005  # z up, the table at z = 0
    cam = model.poses[0][:3, 3]
    assert 0.5 < cam[2] < 1.0  # the camera is above the table (not at the origin any more)


@pytest.mark.parametrize("bowl", ["white bowl", "teal bowl"])
def test_pepper_can_goes_inside_a_bowl(frame0, bowl):
    model, ids = frame0
    res = imagine(model, _task(model, ids, "pepper can", "inside", bowl), ImagineConfig(scorer="relations"),
                  show_progress=False)
    b = model.object(ids[bowl])
    cen, r, top = rim_circle(b.points[:, 2], b.points[:, :2])
    solid = solid_points(model.object(ids["pepper can"]))  # its unseen underside included
    moved = solid @ res.goal_motion[:3, :3].T + res.goal_motion[:3, 3]
    assert np.linalg.norm(res.goal_position[:2] - cen) < r - 0.01  # within the rim
    assert moved[:, 2].min() < top - 0.02  # sunk into the bowl, not standing on its rim
    assert moved[:, 2].min() > 0.003  # and not through the bowl's floor onto the table


def test_result_gives_the_goal_in_the_scan_frame_too(frame0):
    model, ids = frame0
    res = imagine(model, _task(model, ids, "pepper can", "inside", "white bowl"),
                  ImagineConfig(scorer="relations"), show_progress=False)
    sf = res.to_dict()["goal"]["scan_frame"]
    S = model.scan_to_model
    c_scan = np.linalg.inv(S) @ np.r_[model.object(ids["pepper can"]).centroid, 1.0]  # scanned centroid, camera frame
    goal_scan = np.array(sf["motion"]) @ c_scan
    assert np.allclose(goal_scan[:3], np.array(sf["transform"])[:3, 3], atol=1e-5)
    assert np.allclose(S @ goal_scan, np.r_[res.goal_position, 1.0], atol=1e-5)
    assert goal_scan[2] > 0.3  # in front of the camera (OpenCV z forward), where the table is
