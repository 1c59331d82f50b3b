"""sim.recorded: the settings PyBullet cannot read back go through it, and it keeps them."""

from __future__ import annotations

import re
from pathlib import Path

import pybullet as pb
import pybullet_data

from contacthandover.sim import recorded

PACKAGE = Path(recorded.__file__).parents[1]
_CALL = re.compile(
    r"\bpb\.(setJointMotorControl2|setJointMotorControlArray|changeDynamics|"
    r"setPhysicsEngineParameter|removeBody|resetSimulation)\("
)
# bodies never snapshotted: the receiver's MPL hand is held by a constraint (a snapshot is
# refused while one exists) and removed before the world is snapshotted again; the Panda
# (sim/panda.py) is not built by HandoverWorld
NOT_SNAPSHOTTED = {"sim/receiver_hand.py", "sim/panda.py", "sim/recorded.py"}


def test_the_package_sets_unreadable_settings_through_the_recorder():
    direct = [
        f"{path.relative_to(PACKAGE)}:{text[: m.start()].count(chr(10)) + 1}: {m.group(0)}"
        for path in sorted(PACKAGE.rglob("*.py"))
        if str(path.relative_to(PACKAGE)) not in NOT_SNAPSHOTTED
        for text in [path.read_text()]
        for m in _CALL.finditer(text)
    ]
    assert direct == []


def test_records_merge_forget_removed_bodies_and_reused_ids():
    c = pb.connect(pb.DIRECT)
    try:
        box = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.1] * 3, physicsClientId=c)
        a = pb.createMultiBody(1.0, box, -1, [0, 0, 1], physicsClientId=c)
        recorded.changeDynamics(a, -1, lateralFriction=0.3, physicsClientId=c)
        recorded.changeDynamics(a, -1, spinningFriction=0.01, physicsClientId=c)
        recorded.setPhysicsEngineParameter(numSolverIterations=77, physicsClientId=c)
        assert pb.getDynamicsInfo(a, -1, physicsClientId=c)[1] == 0.3  # PyBullet got it
        motors, dynamics, engine = recorded.settings(c)
        assert dynamics == {(a, -1): {"lateralFriction": 0.3, "spinningFriction": 0.01}}
        assert engine == {"numSolverIterations": 77} and motors == {}
        recorded.removeBody(a, physicsClientId=c)
        assert recorded.settings(c)[1] == {}
        b = pb.createMultiBody(1.0, box, -1, [0, 0, 1], physicsClientId=c)
        recorded.changeDynamics(b, -1, lateralFriction=0.5, physicsClientId=c)
        pb.removeBody(b, physicsClientId=c)  # behind the recorder's back ...
        d = pb.loadURDF(
            str(Path(pybullet_data.getDataPath()) / "cube_small.urdf"), physicsClientId=c
        )
        assert d == b  # ... and its id reused by another body
        assert recorded.settings(c)[1] == {}
    finally:
        recorded.disconnect(physicsClientId=c)
    assert recorded.settings(c) == ({}, {}, {})
