"""End to end on the second robot: the Panda (on its driven pedestal) executes a predicted
grasp on the mug, drives it to the receiver, plans and delivers it, and the episode is
scored; result.json and config.json record the robot. (The take reading is off: nothing
here checks it.)"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

pytestmark = [pytest.mark.slow, pytest.mark.sim]


def test_the_panda_grasps_the_mug_and_delivers_it(tmp_path):
    from contacthandover import pipeline
    from contacthandover.config import PipelineConfig
    from contacthandover.pipeline.episode import write_episode

    base = PipelineConfig()
    config = dataclasses.replace(
        base, robot="panda", save_pictures=False, take=dataclasses.replace(base.take, enabled=False)
    )
    prepared = pipeline.prepare("mug", 0, config, out_dir=tmp_path)
    try:
        assert prepared.world.robot.description.name == "panda"
        # the grasps are panda_hand poses: the hand's z is the grasp's approach
        T = prepared.T_world_gripper
        assert np.allclose(T[:, :3, 2], prepared.grasps.T_world_grasp[:, :3, 2])
        result = write_episode(prepared, "ours", tmp_path)
        T_base = prepared.world.robot.T_world_base()
        T_ee = prepared.world.robot.T_world_ee()
    finally:
        prepared.close()
    assert result.robot == "panda"
    assert result.failure is None, result.failure
    grasp = result.grasp
    assert grasp["success"] and grasp["attempts"][-1]["outcome"] == "success", grasp["attempts"]
    # delivered: the arm planned a collision-free path and ended at the handover pose
    assert result.plan["success"] and result.safety["safe"] and result.safety["contacts"] == 0
    target = np.array(result.handover["orientation"]["T_world_gripper"])
    assert np.linalg.norm(T_ee[:3, 3] - target[:3, 3]) < 0.05
    # the base drove to the receiver: the pedestal's footprint faces the person
    assert np.allclose(T_base, result.robot_T_world_base_at_handover)
    assert np.linalg.norm(T_base[:2, 3]) > 0.5
    assert 0.0 <= result.visibility <= 1.0 and 0.0 <= result.reachability <= 1.0
    written = json.loads((tmp_path / "result.json").read_text())
    assert written["robot"] == "panda"
    assert json.loads((tmp_path / "config.json").read_text())["robot"] == "panda"
