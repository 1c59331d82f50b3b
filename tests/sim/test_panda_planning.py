"""The planner's collision checker on the Panda: its link groups come from the joint tree
(`ArmRobot.planning_links`) and its pedestal is an obstacle like the table."""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def panda_world(sim_assets):
    from contacthandover.sim.world import HandoverWorld

    with HandoverWorld(None, 0, robot="panda") as w:
        yield w


def test_panda_link_groups_from_its_joint_tree(panda_world):
    groups = panda_world.robot.planning_links
    d = panda_world.robot.description
    assert groups.chain[0] == "panda_link0" and groups.chain[-1] == d.ee_link
    assert groups.chain[1:8] == tuple(f"panda_link{k}" for k in range(1, 8))
    assert set(groups.holding) == {"panda_link7", "panda_link8", d.ee_link, *d.gripper.finger_links}
    assert groups.static == ("panda_link0",) and groups.torso == ()


def test_pedestal_is_an_obstacle(panda_world):
    from contacthandover.sim.planning import CollisionChecker

    checker = CollisionChecker(panda_world, attach_object=False)
    assert checker.why(np.array(panda_world.robot.description.home)) is None
    # the hand down beside the pedestal, clear of everything else (found among random
    # configurations: valid when the pedestal is not an obstacle)
    q = np.array([-1.287, 1.455, 0.088, -2.16, -1.887, 1.812, -0.717])
    assert checker.why(q) == "the robot's pedestal"
    checker.obstacles = [o for o in checker.obstacles if "pedestal" not in o[0]]
    checker._targets = None  # the static boxes are rebuilt without it
    assert checker.why(q) is None
    checker.restore()
