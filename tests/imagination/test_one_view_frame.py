"""D2R-One-View on a synthetic one-frame capture whose world is the camera frame (runs without the real data):
a ray-cast hemispherical bowl and a can behind it, seen from 45 degrees above. The model is built in a
support-aligned frame, the bowl's hidden inside is free, and the can is imagined into the bowl."""

from __future__ import annotations

import numpy as np

from dream2real.imagination import ImagineConfig, imagine
from dream2real.imagination.poses import solid_points
from dream2real.language.taskspec import Relation, TaskSpec
from dream2real.perception import PerceptionConfig, build_scene_model
from dream2real.scan.format import load_scan
from tests.perception.conftest import R_IN, R_OUT, bowl_frame, write_one_frame

CAN = ((0.0, 0.118), 0.022, 0.0, 0.05)  # a short can behind the bowl, clear of it


def test_can_goes_into_the_bowl_of_a_camera_frame_capture(tmp_path):
    rgb, depth, _, intr, cam_to_table = bowl_frame([CAN])
    model = build_scene_model(load_scan(write_one_frame(tmp_path / "s", rgb, depth, intr)),
                              PerceptionConfig(labels="basic", voxel_size=0.004))
    assert not np.allclose(model.scan_to_model, np.eye(4))  # the capture's z is the camera's optical axis
    table_to_model = model.scan_to_model @ np.linalg.inv(cam_to_table)
    bowl_c = table_to_model[:3, :3] @ np.zeros(3) + table_to_model[:3, 3]
    can_c = table_to_model[:3, :3] @ np.array([0.0, 0.118, 0.025]) + table_to_model[:3, 3]
    bowl = min(model.objects, key=lambda o: np.linalg.norm(o.centroid[:2] - bowl_c[:2]))
    can = min(model.objects, key=lambda o: np.linalg.norm(o.centroid - can_c))
    assert bowl.id != can.id
    names = {o.id: o.name for o in model.objects}
    task = TaskSpec("put the can inside the bowl", can.id, [bowl.id], [i for i in names if i not in (can.id,
                    bowl.id)], "a can inside a bowl", "a can and a bowl", Relation("inside", [bowl.id]), names, "test")
    res = imagine(model, task, ImagineConfig(scorer="relations"), show_progress=False)
    moved = solid_points(can) @ res.goal_motion[:3, :3].T + res.goal_motion[:3, 3]
    # within the rim, down in the bowl (the floor's inside is R_OUT - R_IN above the table), not through it
    assert np.linalg.norm(res.goal_position[:2] - bowl_c[:2]) < R_IN - 0.02
    assert R_OUT - R_IN - 0.004 < moved[:, 2].min() < 0.5 * R_OUT
    sf = res.to_dict()["goal"]["scan_frame"]
    assert np.allclose(np.linalg.inv(model.scan_to_model) @ np.r_[res.goal_position, 1.0],
                       np.array(sf["transform"])[:, 3], atol=1e-6)
