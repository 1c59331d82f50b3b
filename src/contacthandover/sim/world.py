"""The handover world: floor, table, the robot (the Fetch, or an arm on its pedestal, from
its description in `robot.robots`), the standing receiver and one object.

Layout (world frame, metres, z up; `WorldConfig` defaults):

* robot base frame (the Fetch's ``base_link``, a pedestal's footprint) at the origin facing
  +x;
* table: a solid box 0.50 m deep (x) x 0.80 m wide (y), top at 0.73 m, its near edge
  0.40 m in front of the robot (centre at x = 0.65 m);
* the receiver (`ReceiverConfig`, default: the ``standing`` preset, 1.70 m, right-handed)
  stands 2.0 m behind the robot (base axis at x = -2.0 m) facing +x (the robot), so the robot
  turns around (yaw pi) to deliver; other receivers sit, reach with the left hand, stand
  elsewhere or face another way (`contacthandover.sim.human`);
* the object rests on the table top near its centre: per seed a yaw in [-pi, pi) and an xy
  offset in [-0.04, 0.04]^2 m drawn from ``np.random.default_rng(seed)``, dropped from
  2 mm above the top in the mesh's own orientation and left to settle under gravity.

Each world owns its PyBullet client (DIRECT unless ``gui``), so several can coexist.

**Snapshots.** ``pb.saveState``/``restoreState`` bring back positions, velocities and contacts
but neither the motor commands (targets, forces, the velocity clamp, which persists across
calls) nor ``changeDynamics``/``setPhysicsEngineParameter`` settings, and a client that has
run carries history the state does not hold (broadphase tree and pair order, persistent
manifolds): the same state restored after different histories steps differently (measured:
mm after one grasp). `HandoverWorld.snapshot` therefore writes the state to a ``.bullet``
file together with every motor command and dynamics setting in force (PyBullet cannot read
them back, so the sim modules set them through `contacthandover.sim.recorded`, which
records them), and
`HandoverWorld.from_snapshot` builds a fresh world the same way and loads it: the same
snapshot always steps the same, whatever ran before (bit for bit). Once the object is placed
Bullet's overlapping pairs are also sorted (`WorldConfig.sorted_pairs`): a fresh client
otherwise meets them in an order of its own, and the benchmark, which executes each grasp in
a fresh world from the pre-grasp snapshot, slipped grasps that held in the world they were
prepared in (5 objects x 5 seeds x ours, a1: 36 of 52 attempts held unsorted, 37 of 39
sorted; docs/grasps.md, "One order of contacts"). Sorting does not make a fresh world step
exactly as its source (the warm-start manifolds differ), only in one order whatever the
history.
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import os
import sys
import tempfile
import weakref
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pybullet as pb

from contacthandover import assets
from contacthandover.camera_model import PinholeCamera, RGBDView
from contacthandover.errors import InputError
from contacthandover.human_model import HumanModel
from contacthandover.robot.description import RobotDescription
from contacthandover.robot.robots import FETCH, robot_description
from contacthandover.sim import cameras, recorded
from contacthandover.sim._pb import body_aabb, get_T_world_base, set_T_world_base
from contacthandover.sim.cameras import RenderConfig
from contacthandover.sim.config import WorldConfig
from contacthandover.sim.fetch import Fetch
from contacthandover.sim.human import HumanFigure
from contacthandover.sim.objects import LoadedObject, load_object
from contacthandover.transforms import angle_between_rotations, make_T, rot_z

log = logging.getLogger(__name__)

TABLE_RGBA = (0.55, 0.38, 0.24, 1.0)
FLOOR_RGBA = (0.80, 0.80, 0.78, 1.0)
_DEFAULT_WORLD = WorldConfig()  # the default of the functions below


@dataclass(frozen=True, eq=False)
class WorldSnapshot:
    """A world's complete state, restorable into any world built like it
    (`HandoverWorld.from_snapshot`, `HandoverWorld.restore_state`): the physics state
    (``path``: a ``.bullet`` file, deleted with the snapshot), the motor command in force
    per (body, joint), the dynamics settings per (body, link), the engine parameters, and
    what the world was built from (object, seed, config, placement, body count)."""

    path: Path
    motors: dict
    dynamics: dict
    engine: dict
    object_name: str | None
    seed: int
    config: WorldConfig
    placement: ObjectPlacement | None
    n_bodies: int
    robot: RobotDescription = FETCH
    _finalizer: object = field(default=None, repr=False, compare=False)

    def discard(self) -> None:
        """Delete the state file now (else when the snapshot is collected or at exit)."""
        if self._finalizer is not None:
            self._finalizer()


@dataclass(frozen=True)
class ObjectPlacement:
    """Where the seed dropped the object and how it came to rest."""

    seed: int
    yaw_rad: float
    offset_xy_m: np.ndarray
    settled: bool
    settle_s: float
    on_table: bool


class HandoverWorld:
    """Build with ``HandoverWorld(object_name, seed)``; use as a context manager or call
    `close`. ``object_name=None`` builds the world without an object. ``robot``: a
    description or a name of `robot.robots`; ``world.robot`` is the loaded one (an
    `ArmRobot`), ``world.fetch`` the same robot where it is the Fetch."""

    def __init__(
        self,
        object_name: str | None = None,
        seed: int = 0,
        config: WorldConfig = _DEFAULT_WORLD,
        gui: bool = False,
        place: bool = True,
        robot: RobotDescription | str = FETCH,
    ):
        """``place=False`` loads the object without dropping it (`from_snapshot` sets its
        state)."""
        if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool):
            raise InputError(f"seed must be an integer, got {seed!r}")
        self.config = config
        self.object_name = object_name
        self.asset = assets.resolve_object(object_name) if object_name is not None else None
        d = robot if isinstance(robot, RobotDescription) else robot_description(robot)
        if d.base.kind != "pedestal" and d != FETCH:
            raise InputError(
                f"robot {d.name}: the world loads a wheeled robot only as the Fetch; "
                "describe an arm with a pedestal base"
            )
        self.robot_description = d
        robot_urdf = d.urdf_path()  # a missing URDF stops here, before a client is made
        human_urdf = assets.asset_path("human/human.urdf")
        if gui and sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
            raise InputError("--gui needs a display (DISPLAY is not set); drop --gui")
        self.client = pb.connect(pb.GUI if gui else pb.DIRECT)
        if self.client < 0:
            raise InputError("could not start a PyBullet client (GUI needs a display; drop --gui)")
        try:
            c = self.client
            pb.setGravity(0, 0, -9.81, physicsClientId=c)
            pb.setTimeStep(config.timestep_s, physicsClientId=c)
            if gui:
                pb.configureDebugVisualizer(pb.COV_ENABLE_GUI, 0, physicsClientId=c)
            self.floor = self._make_floor()
            self.table = self._make_table()
            if d == FETCH:
                self.fetch = self.robot = Fetch(c, robot_urdf, np.eye(4))
                self.fetch.point_head(self.table_top_centre_world())
                self.fetch.hold_position()
            else:  # on its pedestal where the Fetch stands, holding its home pose
                from contacthandover.sim.panda import PedestalArm

                self.robot = PedestalArm(c, np.eye(4), description=d)
            self.human = HumanFigure(c, human_urdf, config.receiver)
            self.obj: LoadedObject | None = None
            self.placement: ObjectPlacement | None = None
            if self.asset is not None:
                self.obj = load_object(self.asset, c, config.decomposition)
                if place:
                    self.place_object(int(seed))
            self._sort_pairs(config.sorted_pairs)  # also where no object was placed
        except BaseException:
            self.close()
            raise
        self.seed = int(seed)

    def __getattr__(self, name: str):
        if name == "fetch":  # only a world without the Fetch gets here
            robot = self.__dict__.get("robot_description")
            raise AttributeError(
                f"this world's robot is the {getattr(robot, 'name', '?')}, not the Fetch; "
                "use world.robot"
            )
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    # ---- construction --------------------------------------------------------------------
    def _make_floor(self) -> int:
        c = self.client
        col = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=c)
        vis = pb.createVisualShape(
            pb.GEOM_BOX,
            halfExtents=[6, 6, 0.005],
            rgbaColor=FLOOR_RGBA,
            visualFramePosition=[0, 0, -0.005],
            physicsClientId=c,
        )
        return pb.createMultiBody(0, col, vis, [0, 0, 0], physicsClientId=c)

    def _make_table(self) -> int:
        c, cfg = self.client, self.config
        half = [cfg.table_size_m[0] / 2, cfg.table_size_m[1] / 2, cfg.table_top_height_m / 2]
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=c)
        vis = pb.createVisualShape(
            pb.GEOM_BOX, halfExtents=half, rgbaColor=TABLE_RGBA, physicsClientId=c
        )
        x, y = cfg.table_centre_xy
        body = pb.createMultiBody(0, col, vis, [x, y, half[2]], physicsClientId=c)
        recorded.changeDynamics(body, -1, lateralFriction=0.8, physicsClientId=c)
        return body

    # ---- table ---------------------------------------------------------------------------
    @property
    def table_top_height_m(self) -> float:
        return float(self.config.table_top_height_m)

    @property
    def T_world_table(self) -> np.ndarray:
        """Pose of the table frame: centre of the top surface, axes along the world's."""
        x, y = self.config.table_centre_xy
        return make_T(t=[x, y, self.table_top_height_m])

    def table_top_centre_world(self) -> np.ndarray:
        return self.T_world_table[:3, 3].copy()

    # ---- object --------------------------------------------------------------------------
    def _require_object(self) -> LoadedObject:
        if self.obj is None:
            raise InputError("this world has no object; build it with an object name")
        return self.obj

    def T_world_obj(self) -> np.ndarray:
        """4x4 pose mapping the object's mesh-file coordinates into the world."""
        return self._require_object().T_world_obj(self.client)

    def object_aabb(self) -> tuple[np.ndarray, np.ndarray]:
        return body_aabb(self._require_object().body, self.client)

    def object_centre_world(self) -> np.ndarray:
        lo, hi = self.object_aabb()
        return 0.5 * (lo + hi)

    def place_object(self, seed: int) -> ObjectPlacement:
        """Drop the object at the seed's pose on the table and let it settle (with Bullet's
        pairs unsorted, as every placement has been: the rest poses do not depend on
        `WorldConfig.sorted_pairs`, which is back in force afterwards)."""
        obj, cfg, c = self._require_object(), self.config, self.client
        self._sort_pairs(False)
        rng = np.random.default_rng(seed)
        yaw = float(rng.uniform(-np.pi, np.pi))
        offset = rng.uniform(-cfg.object_offset_m, cfg.object_offset_m, size=2)
        # Lowest point of the object at that yaw (yaw does not change heights): place the
        # mesh frame, read the AABB, lift.
        xy = cfg.table_centre_xy + offset
        T = make_T(rot_z(yaw), [xy[0], xy[1], 0.0]) @ np.linalg.inv(obj.T_link_mesh)
        set_T_world_base(obj.body, T, c)
        lo, _ = body_aabb(obj.body, c)
        T[2, 3] += self.table_top_height_m + cfg.drop_clearance_m - lo[2]
        set_T_world_base(obj.body, T, c)
        settled, t = self._settle(obj.body)
        on_table = self.object_on_table()
        if not (settled and on_table):
            log.warning(
                "object %s (seed %d) did not come to rest on the table (settled=%s, on_table=%s)",
                obj.asset.name,
                seed,
                settled,
                on_table,
            )
        self.placement = ObjectPlacement(int(seed), yaw, offset, settled, t, on_table)
        self.seed = int(seed)
        self._sort_pairs(cfg.sorted_pairs)
        return self.placement

    def _sort_pairs(self, on: bool) -> None:
        """Bullet's overlapping pairs sorted or not (`WorldConfig.sorted_pairs`); recorded,
        so a snapshot carries the setting to a fresh world."""
        recorded.setPhysicsEngineParameter(
            deterministicOverlappingPairs=int(on), physicsClientId=self.client
        )

    def object_on_table(self) -> bool:
        """Whether the object touches the table top, not the floor, with its centre of mass
        above the table (contact points, exact even for tilted compound shapes whose
        PyBullet AABB is loose)."""
        obj, c, cfg = self._require_object(), self.client, self.config
        pb.performCollisionDetection(physicsClientId=c)
        touch = pb.getContactPoints(obj.body, self.table, physicsClientId=c)
        floor = pb.getClosestPoints(obj.body, self.floor, 0.005, physicsClientId=c)
        top_contact = any(abs(p[6][2] - self.table_top_height_m) < 0.005 for p in touch)
        com = pb.getBasePositionAndOrientation(obj.body, physicsClientId=c)[0]
        half = np.asarray(cfg.table_size_m) / 2
        above = bool(np.all(np.abs(np.asarray(com[:2]) - cfg.table_centre_xy) < half))
        return bool(top_contact and not floor and above)

    def _settle(self, body: int) -> tuple[bool, float]:
        """Step until the body's pose stops changing (speeds measured from the pose over
        10-step windows: PyBullet's reported velocity of a body resting on several contacts
        can stay non-zero while its pose does not move)."""
        cfg, c = self.config, self.client
        steps_min = int(round(cfg.settle_min_s / cfg.timestep_s))
        steps_max = int(round(cfg.settle_max_s / cfg.timestep_s))
        window = 10
        last = get_T_world_base(body, c)
        for i in range(1, steps_max + 1):
            pb.stepSimulation(physicsClientId=c)
            if i % window:
                continue
            now = get_T_world_base(body, c)
            dt = window * cfg.timestep_s
            speed = np.linalg.norm(now[:3, 3] - last[:3, 3]) / dt
            turn = angle_between_rotations(last[:3, :3], now[:3, :3]) / dt
            last = now
            if i >= steps_min and speed < cfg.rest_speed_m_s and turn < cfg.rest_angular_rad_s:
                pb.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=c)
                return True, i * cfg.timestep_s
        return False, steps_max * cfg.timestep_s

    # ---- people and robots ---------------------------------------------------------------
    def human_model(self) -> HumanModel:
        return self.human.model()

    @property
    def T_world_robot_base(self) -> np.ndarray:
        return self.robot.T_world_base()

    def save_state(self) -> int:
        """Snapshot the physics state (bodies, joints, velocities, contacts) in memory; returns
        its id for `restore_state`. Lives as long as this world's client."""
        return int(pb.saveState(physicsClientId=self.client))

    def restore_state(self, state_id: int | WorldSnapshot) -> None:
        """Return the physics to the state `state_id` taken by `save_state` (in this client;
        motors and history as they are), or to a `WorldSnapshot` (with its motor commands and
        dynamics settings; the client's history stays: `from_snapshot` for an exact replay)."""
        if isinstance(state_id, WorldSnapshot):
            self._load_snapshot(state_id)
            return
        pb.restoreState(int(state_id), physicsClientId=self.client)

    def state_digest(self) -> str:
        """A hex digest of everything a pure-state computation or the next physics step reads
        of this world: per body (in id order) its base pose and velocity and every joint's
        position and velocity, exact to the bit, plus the recorded motor commands, dynamics
        and engine settings. Two worlds with the same digest are in the same state (their
        clients' history aside: `from_snapshot` worlds that reached it the same way step
        alike); the pipeline keys what methods share within a task by it."""
        c = self.client
        h = hashlib.sha256()
        for i in range(pb.getNumBodies(physicsClientId=c)):
            body = pb.getBodyUniqueId(i, physicsClientId=c)
            pos, orn = pb.getBasePositionAndOrientation(body, physicsClientId=c)
            lin, ang = pb.getBaseVelocity(body, physicsClientId=c)
            values = [body, *pos, *orn, *lin, *ang]
            n = pb.getNumJoints(body, physicsClientId=c)
            if n:
                for state in pb.getJointStates(body, range(n), physicsClientId=c):
                    values += [state[0], state[1]]
            h.update(np.asarray(values, np.float64).tobytes())
        for part in recorded.settings(c):
            h.update(repr(sorted(part.items())).encode())
        return h.hexdigest()

    def snapshot(self) -> WorldSnapshot:
        """The complete state (see the module doc), for `from_snapshot` or `restore_state`.
        Refused (InputError) while a constraint exists: constraints are not rebuilt."""
        c = self.client
        if pb.getNumConstraints(physicsClientId=c):
            raise InputError("cannot snapshot a world with constraints (remove them first)")
        fd, name = tempfile.mkstemp(prefix="contacthandover_", suffix=".bullet")
        os.close(fd)
        pb.saveBullet(name, physicsClientId=c)
        motors, dynamics, engine = recorded.settings(c)
        snap = WorldSnapshot(
            Path(name),
            motors,
            dynamics,
            engine,
            self.object_name,
            self.seed,
            self.config,
            self.placement,
            pb.getNumBodies(physicsClientId=c),
            self.robot_description,
        )
        object.__setattr__(snap, "_finalizer", weakref.finalize(snap, _remove_file, name))
        return snap

    @classmethod
    def from_snapshot(cls, snap: WorldSnapshot) -> HandoverWorld:
        """A fresh world (own client) built as the snapshot's was, in the snapshot's state,
        with its motor commands and dynamics settings: it steps exactly as any other world
        made from the same snapshot."""
        world = cls(snap.object_name, snap.seed, config=snap.config, place=False, robot=snap.robot)
        try:
            world.placement = snap.placement
            world.restore_state(snap)
        except BaseException:
            world.close()
            raise
        return world

    def _load_snapshot(self, snap: WorldSnapshot) -> None:
        c = self.client
        n = pb.getNumBodies(physicsClientId=c)
        if n != snap.n_bodies:
            raise InputError(f"snapshot of a world with {snap.n_bodies} bodies, this one has {n}")
        pb.restoreState(fileName=str(snap.path), physicsClientId=c)
        if snap.engine:
            recorded.setPhysicsEngineParameter(**snap.engine, physicsClientId=c)
        for (body, link), kw in sorted(snap.dynamics.items()):
            recorded.changeDynamics(body, link, **kw, physicsClientId=c)
        # every joint with a motor now gets the snapshot's command (or, where the snapshot's
        # world had none, back to what PyBullet starts with: velocity control, clamp off)
        current = recorded.motor_keys(c)
        for key in sorted(current | set(snap.motors)):
            kw = snap.motors.get(key)
            if kw is None:
                kw = {"controlMode": pb.VELOCITY_CONTROL, "targetVelocity": 0.0, "force": 0.0}
            kw = {"maxVelocity": float("inf"), **kw}  # a clamp set later must not stay
            recorded.setJointMotorControl2(key[0], key[1], **kw, physicsClientId=c)
        self.seed = snap.seed
        self.placement = snap.placement

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            pb.stepSimulation(physicsClientId=self.client)

    @contextlib.contextmanager
    def hidden(self, bodies: Sequence[int]) -> Iterator[None]:
        """Temporarily move bodies far below the floor (e.g. the robot out of the capture
        views) and make their visual shapes transparent (alpha 0: the renderer then skips
        their triangles, which it would otherwise transform and clip in every view: half of
        the 16-view capture's time); poses and colours are restored on exit. No physics is
        stepped."""
        c = self.client
        saved = [(b, get_T_world_base(b, c)) for b in bodies]
        colours = _visual_colours(bodies, c)
        try:
            for k, (b, T) in enumerate(saved):
                set_T_world_base(b, make_T(T[:3, :3], [100.0 + 10 * k, 0.0, -50.0]), c)
            for (b, link, shape), rgba in colours.items():
                pb.changeVisualShape(
                    b, link, shapeIndex=shape, rgbaColor=[*rgba[:3], 0.0], physicsClientId=c
                )
            yield
        finally:
            for (b, link, shape), rgba in colours.items():
                pb.changeVisualShape(
                    b, link, shapeIndex=shape, rgbaColor=list(rgba), physicsClientId=c
                )
            for b, T in saved:
                set_T_world_base(b, T, c)

    # ---- cameras -------------------------------------------------------------------------
    def render(self, camera: PinholeCamera, config: RenderConfig | None = None) -> RGBDView:
        return cameras.render(self.client, camera, config or RenderConfig())

    def eye_camera(
        self,
        target_world: np.ndarray | None = None,
        width: int = 320,
        height: int = 240,
        fov_y_deg: float = 60.0,
    ) -> PinholeCamera:
        """Camera at the human's eyes looking at `target_world` (default: the object)."""
        if target_world is None:
            target_world = (
                self.object_centre_world()
                if self.obj is not None
                else self.table_top_centre_world()
            )
        return cameras.camera_looking_at(
            self.human_model().eye_world, target_world, width, height, fov_y_deg
        )

    def head_camera_view(self, width: int = 320, height: int = 240) -> RGBDView:
        """The robot's camera for the partial cloud: the Fetch's head, a pedestal arm's fixed
        camera (its description's)."""
        if self.robot_description == FETCH:
            return self.render(self.fetch.head_camera(width, height))
        return self.render(self.robot.camera(width, height))

    # ---- lifetime ------------------------------------------------------------------------
    def close(self) -> None:
        if getattr(self, "client", -1) >= 0:
            with contextlib.suppress(pb.error):
                recorded.disconnect(physicsClientId=self.client)
            self.client = -1

    def __enter__(self) -> HandoverWorld:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _visual_colours(bodies: Sequence[int], client: int) -> dict[tuple[int, int, int], tuple]:
    """{(body, link, shape index within the link): rgba} of the bodies' visual shapes."""
    out: dict[tuple[int, int, int], tuple] = {}
    for b in bodies:
        count: dict[int, int] = {}
        for shape in pb.getVisualShapeData(b, physicsClientId=client):
            link = int(shape[1])
            k = count[link] = count.get(link, -1) + 1
            out[(int(b), link, k)] = tuple(shape[7])
    return out


def _remove_file(path: str) -> None:
    with contextlib.suppress(OSError):
        os.remove(path)
