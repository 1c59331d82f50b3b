"""Contact-GraspNet's inference settings, apart from the network so that the config tree
loads without torch."""

from __future__ import annotations

from dataclasses import dataclass, field

PANDA_DEPTH_M = 0.1034  # gripper base to fingertip centre along the approach axis
PANDA_MAX_WIDTH_M = 0.08


@dataclass(frozen=True)
class ContactGraspNetConfig:
    """Inference settings (the architecture constants are fixed by the checkpoint).

    num_points: points fed to the network (subsampled or padded by resampling to this).
    min_points: fewer valid points than this is an InputError.
    num_threads: torch threads during `predict`; None = torch's current setting, capped at the
        CPUs this process may use (so a worker pool that set 1 thread per process is obeyed).
    """

    num_points: int = 20000
    min_points: int = 512
    num_threads: int | None = None
    centres: tuple[int, int, int] = (2048, 512, 128)
    radii_m: tuple[tuple[float, ...], ...] = field(
        default=((0.02, 0.04, 0.08), (0.04, 0.08, 0.16), (0.08, 0.16, 0.32))
    )
    max_neighbours: int = 64
    gripper_depth_m: float = PANDA_DEPTH_M
    max_width_m: float = PANDA_MAX_WIDTH_M
