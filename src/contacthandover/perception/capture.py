"""Capture the 16 RGB-D views of the table (and the Fetch head camera view) from the world.

The views are aimed at a point above the table-top centre (`CaptureSetup.aim_height_m`), not
at the object: perception learns where the object is from the images only. The robot and the
receiver are hidden while the ring is rendered (they stand inside the lower ring), as in the
paper's set-up of cameras around the table.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from contacthandover.camera_model import RGBDView

if TYPE_CHECKING:  # the simulator is only needed by the capture functions themselves
    from contacthandover.sim.cameras import CaptureConfig
    from contacthandover.sim.world import HandoverWorld


def _default_rings() -> tuple[CaptureConfig, ...]:
    from contacthandover.sim.cameras import CaptureConfig

    return (
        CaptureConfig(
            radius_m=0.6,
            ring_heights_m=(0.05,),
            n_per_ring=8,
            width=320,
            height=240,
            fov_y_deg=35.0,
        ),
        CaptureConfig(
            radius_m=0.3, ring_heights_m=(0.9,), n_per_ring=8, width=320, height=240, fov_y_deg=35.0
        ),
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

    rings: tuple[CaptureConfig, ...] = field(default_factory=_default_rings)
    aim_height_m: float = 0.05
    hide_robot_and_human: bool = True


@dataclass(frozen=True)
class Capture:
    """The rendered views and the body id of the object in their segmentation images."""

    views: tuple[RGBDView, ...]
    object_id: int
    seconds: float  # wall time of the renders

    def object_masks(self) -> list[np.ndarray]:
        """(H, W) bool object mask of each view."""
        return [np.asarray(v.segmentation) == self.object_id for v in self.views]


def capture_views(world: HandoverWorld, setup: CaptureSetup | None = None) -> Capture:
    """Render the capture rings of `world` (default `CaptureSetup()`; robot and receiver
    hidden unless told otherwise)."""
    from contacthandover.errors import InputError
    from contacthandover.sim import cameras

    setup = CaptureSetup() if setup is None else setup
    if world.obj is None:
        raise InputError("the world has no object to capture; build it with an object name")
    target = world.table_top_centre_world() + np.array([0.0, 0.0, setup.aim_height_m])
    cams = [
        cam
        for ring in setup.rings
        for cam in cameras.capture_cameras(
            world.table_top_centre_world(), world.table_top_height_m, target, ring
        )
    ]
    hide = [world.fetch.body, world.human.body] if setup.hide_robot_and_human else []
    t0 = time.perf_counter()
    with world.hidden(hide):
        views = tuple(world.render(cam) for cam in cams)
    return Capture(views, int(world.obj.body), time.perf_counter() - t0)


def head_camera_view(world: HandoverWorld, width: int = 640, height: int = 480) -> RGBDView:
    """The Fetch head camera's view (PrimeSense field of view), robot and receiver in place."""
    return world.render(world.fetch.head_camera(width, height))
