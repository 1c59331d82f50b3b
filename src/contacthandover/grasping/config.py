"""Contact-GraspNet's inference settings, apart from the network so that the config tree
loads without torch."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from contacthandover.errors import InputError

PANDA_DEPTH_M = 0.1034  # gripper base to fingertip centre along the approach axis
PANDA_MAX_WIDTH_M = 0.08


@dataclass(frozen=True)
class ContactGraspNetConfig:
    """Inference settings (the architecture constants are fixed by the checkpoint).

    num_points: points fed to the network (subsampled or padded by resampling to this).
    min_points: fewer valid points than this is an InputError.
    num_threads: torch threads during `predict`; None = torch's current setting, capped at the
        CPUs this process may use (so a worker pool that set 1 thread per process is obeyed).
    centres, radii_m, max_neighbours: the set-abstraction levels; the checkpoint's layers fix
        their shape (3 levels of 3 radii each, `contact_graspnet._MSG_MLPS`), each level
        samples its centres from the one before (num_points >= centres[0] >= ... >= 1).
    gripper_depth_m, max_width_m: the gripper's geometry (m, finite, > 0).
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

    def __post_init__(self) -> None:
        for name in ("min_points", "max_neighbours"):
            if getattr(self, name) < 1:
                raise InputError(f"grasp_net {name} must be >= 1, got {getattr(self, name)}")
        if self.num_threads is not None and self.num_threads < 1:
            raise InputError(f"grasp_net num_threads must be >= 1 or None, got {self.num_threads}")
        c = self.centres
        if len(c) != 3 or not all(isinstance(v, int) and v >= 1 for v in c):
            raise InputError(f"grasp_net centres must be 3 counts >= 1 (one per level), got {c}")
        if not self.num_points >= c[0] >= c[1] >= c[2]:
            raise InputError(
                f"grasp_net centres {c} must not grow from level to level nor exceed "
                f"num_points {self.num_points} (each level samples from the one before)"
            )
        r = self.radii_m
        if len(r) != 3 or not all(
            len(level) == 3 and all(math.isfinite(v) and v > 0 for v in level) for level in r
        ):
            raise InputError(
                f"grasp_net radii_m must be 3 levels of 3 finite radii > 0 (m; the checkpoint's "
                f"layers), got {r}"
            )
        for name in ("gripper_depth_m", "max_width_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"grasp_net {name} must be a finite number > 0 (m), got {v}")
