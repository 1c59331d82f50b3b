"""Capture the 16 RGB-D views of the table (and the Fetch head camera view) from the world.

The one capture definition: `capture_cameras` gives the cameras that perception fuses, and
`scene.json` / `capture.json` record exactly those. The views are aimed at a point above the
table-top centre (`CaptureSetup.aim_height_m`), not at the object: perception learns where
the object is from the images only. The robot and the receiver are hidden while the ring is
rendered (they stand inside the lower ring), as in the paper's set-up of cameras around the
table.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from contacthandover.camera_model import PinholeCamera, RGBDView
from contacthandover.errors import InputError
from contacthandover.sim import cameras
from contacthandover.sim.config import CaptureSetup
from contacthandover.sim.world import HandoverWorld, WorldConfig

CAPTURE_JSON_VERSION = 1


@dataclass(frozen=True)
class Capture:
    """The rendered views (each carries its camera) and the body id of the object in their
    segmentation images."""

    views: tuple[RGBDView, ...]
    object_id: int
    seconds: float  # wall time of the renders

    @property
    def cameras(self) -> tuple[PinholeCamera, ...]:
        """The cameras of the views, in view order: what the fusion is handed."""
        return tuple(v.camera for v in self.views)

    def object_masks(self) -> list[np.ndarray]:
        """(H, W) bool object mask of each view."""
        return [np.asarray(v.segmentation) == self.object_id for v in self.views]

    def to_json(self) -> dict:
        """capture.json (`capture_record` of the views' cameras)."""
        return capture_record(self.cameras)


def capture_record(cameras) -> dict:
    """capture.json: the camera list handed to the fusion, in view order (``T_world_camera``,
    ``K``, ``width``, ``height``, ``axes`` per camera, as in scene.json)."""
    return {"version": CAPTURE_JSON_VERSION, "cameras": [cam.to_json() for cam in cameras]}


def capture_cameras(world: HandoverWorld, setup: CaptureSetup | None = None) -> list[PinholeCamera]:
    """The capture cameras of `world` under `setup` (default `CaptureSetup()`), ring by ring."""
    setup = CaptureSetup() if setup is None else setup
    target = world.table_top_centre_world() + np.array([0.0, 0.0, setup.aim_height_m])
    return [
        cam
        for ring in setup.rings
        for cam in cameras.capture_cameras(
            world.table_top_centre_world(), world.table_top_height_m, target, ring
        )
    ]


def capture_views(world: HandoverWorld, setup: CaptureSetup | None = None) -> Capture:
    """Render the capture rings of `world` (default `CaptureSetup()`; robot and receiver
    hidden unless told otherwise)."""
    setup = CaptureSetup() if setup is None else setup
    if world.obj is None:
        raise InputError("the world has no object to capture; build it with an object name")
    cams = capture_cameras(world, setup)
    hide = [*world.robot.bodies, *world.human.bodies] if setup.hide_robot_and_human else []
    t0 = time.perf_counter()
    with world.hidden(hide):
        views = tuple(world.render(cam) for cam in cams)
    return Capture(views, int(world.obj.body), time.perf_counter() - t0)


def capture_object(
    object_name: str,
    seed: int,
    setup: CaptureSetup | None = None,
    world_config: WorldConfig | None = None,
) -> tuple[Capture, np.ndarray]:
    """Build the world of (object, seed), render its capture views and close it: the capture
    and the object's true pose ``T_world_obj`` (4x4, mesh frame to world), e.g. to score
    perception against the posed mesh without a live simulator."""
    with HandoverWorld(object_name, seed=seed, config=world_config or WorldConfig()) as world:
        capture = capture_views(world, setup)
        return capture, world.T_world_obj()


def head_camera_view(world: HandoverWorld, width: int = 640, height: int = 480) -> RGBDView:
    """The robot's camera view (the Fetch's head camera, a pedestal arm's fixed one; the
    PrimeSense's field of view), robot and receiver in place."""
    return world.head_camera_view(width, height)
