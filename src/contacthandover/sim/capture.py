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
from dataclasses import dataclass, field

import numpy as np

from contacthandover.camera_model import PinholeCamera, RGBDView
from contacthandover.errors import InputError
from contacthandover.sim import cameras
from contacthandover.sim.cameras import CaptureConfig
from contacthandover.sim.world import HandoverWorld, WorldConfig

CAPTURE_JSON_VERSION = 1


def _low_ring() -> CaptureConfig:
    return CaptureConfig(
        radius_m=0.6, ring_heights_m=(0.05,), n_per_ring=8, width=320, height=240, fov_y_deg=35.0
    )


def _high_ring() -> CaptureConfig:
    return CaptureConfig(
        radius_m=0.3, ring_heights_m=(0.9,), n_per_ring=8, width=320, height=240, fov_y_deg=35.0
    )


@dataclass(frozen=True)
class CaptureSetup:
    """The capture rings (the sim's `CaptureConfig`s: radius around the table centre, height
    above the table top, image size, FoV) and where they look: `aim_height_m` above the
    table-top centre.

    Default, 8 + 8 views: a low ring (0.6 m out, 5 cm above the top: the object's outline
    against the far background, which carves its sides) and a high ring (0.3 m out, 0.9 m up,
    72 deg elevation: tops, and down into cups and bowls). Chosen by the IoU of
    benchmarks/bench_perception.py over rings at 0-1 m heights and 0.25-0.7 m radii.
    """

    low: CaptureConfig = field(default_factory=_low_ring)
    high: CaptureConfig = field(default_factory=_high_ring)
    aim_height_m: float = 0.05
    hide_robot_and_human: bool = True

    @property
    def rings(self) -> tuple[CaptureConfig, ...]:
        return (self.low, self.high)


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
    hide = [world.fetch.body, *world.human.bodies] if setup.hide_robot_and_human else []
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
    """The Fetch head camera's view (PrimeSense field of view), robot and receiver in place."""
    return world.render(world.fetch.head_camera(width, height))
