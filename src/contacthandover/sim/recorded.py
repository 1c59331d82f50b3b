"""The PyBullet settings that PyBullet cannot read back, set and recorded in one place.

``pb.saveState``/``saveBullet`` keep positions, velocities and contacts but neither the motor
commands (targets, forces, the velocity clamp, which persists across calls) nor the
``changeDynamics`` and ``setPhysicsEngineParameter`` settings. A world snapshot needs them
(`contacthandover.sim.world.HandoverWorld.snapshot`), so the sim modules set them through
the functions here: the PyBullet functions of the same names and arguments, which also
note, per client, the motor command in force for every (body, joint) (the keywords of all
calls merged: a clamp given once stays, as in PyBullet), the ``changeDynamics`` keywords per
(body, link) and the engine parameters. `removeBody` drops a body's entries (PyBullet
reuses body ids), `disconnect`/`resetSimulation` the client's.

A body whose settings are not set here (the receiver's MPL hand, held by a constraint, which
a snapshot refuses) is not recorded; `settings` leaves out the entries of a body id that now
names another body (removed with ``pb.removeBody`` directly and its id reused).
"""

from __future__ import annotations

import pybullet as pb

_MOTOR2_ARGS = (
    "bodyUniqueId",
    "jointIndex",
    "controlMode",
    "targetPosition",
    "targetVelocity",
    "force",
    "positionGain",
    "velocityGain",
    "maxVelocity",
)
_MOTOR_ARRAY_ARGS = (
    "bodyUniqueId",
    "jointIndices",
    "controlMode",
    "targetPositions",
    "targetVelocities",
    "forces",
    "positionGains",
    "velocityGains",
)
_ARRAY_TO_ONE = {
    "targetPositions": "targetPosition",
    "targetVelocities": "targetVelocity",
    "forces": "force",
    "positionGains": "positionGain",
    "velocityGains": "velocityGain",
}

# per client: {(body, joint): keywords}, {(body, link): keywords}, {keyword: value}
_MOTORS: dict[int, dict[tuple[int, int], dict]] = {}
_DYNAMICS: dict[int, dict[tuple[int, int], dict]] = {}
_ENGINE: dict[int, dict] = {}
_NAMES: dict[int, dict[int, bytes]] = {}  # per client: body -> its name when first recorded


def _named(names, args, kwargs) -> dict:
    out = dict(zip(names, args, strict=False))
    out.update(kwargs)
    return out


def _body_name(body: int, client: int) -> bytes:
    try:
        return pb.getBodyInfo(body, physicsClientId=client)[1]
    except pb.error:
        return b""


def _note_body(client: int, body: int) -> None:
    names = _NAMES.setdefault(client, {})
    if body not in names:
        names[body] = _body_name(body, client)


def setJointMotorControl2(*args, **kwargs) -> None:
    """``pb.setJointMotorControl2``, recorded."""
    pb.setJointMotorControl2(*args, **kwargs)
    kw = _named(_MOTOR2_ARGS, args, kwargs)
    c = int(kw.pop("physicsClientId", 0))
    key = (int(kw.pop("bodyUniqueId")), int(kw.pop("jointIndex")))
    _note_body(c, key[0])
    _MOTORS.setdefault(c, {}).setdefault(key, {}).update(kw)


def setJointMotorControlArray(*args, **kwargs) -> None:
    """``pb.setJointMotorControlArray``, recorded per joint."""
    pb.setJointMotorControlArray(*args, **kwargs)
    kw = _named(_MOTOR_ARRAY_ARGS, args, kwargs)
    c = int(kw.pop("physicsClientId", 0))
    body, joints = int(kw.pop("bodyUniqueId")), list(kw.pop("jointIndices"))
    mode = kw.pop("controlMode")
    _note_body(c, body)
    table = _MOTORS.setdefault(c, {})
    for k, j in enumerate(joints):
        one = {"controlMode": mode}
        for many, single in _ARRAY_TO_ONE.items():
            if kw.get(many) is not None:
                one[single] = kw[many][k]
        table.setdefault((body, int(j)), {}).update(one)


def changeDynamics(*args, **kwargs) -> None:
    """``pb.changeDynamics``, recorded."""
    pb.changeDynamics(*args, **kwargs)
    kw = _named(("bodyUniqueId", "linkIndex"), args, kwargs)
    c = int(kw.pop("physicsClientId", 0))
    key = (int(kw.pop("bodyUniqueId")), int(kw.pop("linkIndex")))
    _note_body(c, key[0])
    _DYNAMICS.setdefault(c, {}).setdefault(key, {}).update(kw)


def setPhysicsEngineParameter(**kwargs) -> None:
    """``pb.setPhysicsEngineParameter``, recorded."""
    pb.setPhysicsEngineParameter(**kwargs)
    kw = dict(kwargs)
    _ENGINE.setdefault(int(kw.pop("physicsClientId", 0)), {}).update(kw)


def removeBody(*args, **kwargs) -> None:
    """``pb.removeBody``; the body's records go with it."""
    pb.removeBody(*args, **kwargs)
    kw = _named(("bodyUniqueId",), args, kwargs)
    _forget_body(int(kw.get("physicsClientId", 0)), int(kw["bodyUniqueId"]))


def _forget_body(client: int, body: int) -> None:
    for table in (_MOTORS, _DYNAMICS):
        for key in [k for k in table.get(client, {}) if k[0] == body]:
            del table[client][key]
    _NAMES.get(client, {}).pop(body, None)


def forget_client(client: int) -> None:
    """Drop every record of the client (it was disconnected or reset)."""
    for table in (_MOTORS, _DYNAMICS, _ENGINE, _NAMES):
        table.pop(int(client), None)


def disconnect(physicsClientId: int = 0) -> None:
    """``pb.disconnect``; the client's records go with it."""
    try:
        pb.disconnect(physicsClientId=physicsClientId)
    finally:
        forget_client(physicsClientId)


def resetSimulation(physicsClientId: int = 0) -> None:
    """``pb.resetSimulation``; the client's records go with it."""
    pb.resetSimulation(physicsClientId=physicsClientId)
    forget_client(physicsClientId)


def motor_keys(client: int) -> set[tuple[int, int]]:
    """The (body, joint) pairs with a recorded motor command in the client."""
    return set(_MOTORS.get(client, {}))


def settings(client: int) -> tuple[dict, dict, dict]:
    """Copies of the client's (motors, dynamics, engine) records, less the entries of a body
    id that now names another body than the one recorded (dropped here for good)."""
    for body, name in list(_NAMES.get(client, {}).items()):
        if _body_name(body, client) != name:
            _forget_body(client, body)
    return (
        {k: dict(v) for k, v in _MOTORS.get(client, {}).items()},
        {k: dict(v) for k, v in _DYNAMICS.get(client, {}).items()},
        dict(_ENGINE.get(client, {})),
    )
