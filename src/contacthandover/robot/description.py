"""The typed description of one robot: what the simulator, the grasp frames and the gripper
geometry need to know about it, as one frozen record (`RobotDescription`).

Everything here is plain data (names, metres, radians, newtons) plus the rule that finds the
robot's URDF; no physics, no mesh parsing. The gripper's boxes are derived from the URDF's
collision meshes by `robot.gripper.gripper_geometry`, the grasp-to-end-effector transform by
`robot.gripper.T_grasp_ee`. The robots themselves are in `robot.robots`.

Frames: ``ee`` is the end-effector link (`RobotDescription.ee_link`, the link the IK places);
``grasp`` is Contact-GraspNet's grasp frame (z = approach, x = closing, origin at the gripper
base, fingertip contacts ``contact_depth_m`` along z); ``base`` is the robot's footprint frame
on the floor (z = 0, x forward).
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from contacthandover.errors import AssetError, InputError

URDF_SOURCES = ("asset", "pybullet_data", "file")
BASE_KINDS = ("wheeled", "pedestal")
CAMERA_KINDS = ("head", "fixed")


def pybullet_data_root() -> Path:
    """The folder of the ``pybullet_data`` package (found without importing pybullet)."""
    spec = importlib.util.find_spec("pybullet_data")
    locations = list(spec.submodule_search_locations or []) if spec is not None else []
    if not locations:
        raise AssetError("pybullet_data is not installed; run `pip install pybullet==3.2.7`")
    return Path(locations[0])


@dataclass(frozen=True)
class UrdfSource:
    """Where a robot's URDF comes from: ``source`` 'asset' (the project's asset locator,
    `contacthandover.assets.asset_path`), 'pybullet_data' (the pybullet wheel's data folder)
    or 'file' (a URDF of the user's own), and the path relative to that root (for 'file',
    the path itself)."""

    source: str
    relative_path: str

    def __post_init__(self) -> None:
        if self.source not in URDF_SOURCES:
            raise InputError(
                f"unknown URDF source {self.source!r}; use one of {', '.join(URDF_SOURCES)}"
            )

    def path(self) -> Path:
        """Absolute path of the URDF; `AssetError` naming it when it is missing."""
        if self.source == "asset":
            from contacthandover.assets import asset_path

            return asset_path(self.relative_path)
        if self.source == "file":
            path = Path(self.relative_path)
            if not path.is_file():
                raise AssetError(f"robot URDF missing: {path}")
            return path
        path = pybullet_data_root() / self.relative_path
        if not path.is_file():
            raise AssetError(f"pybullet_data has no {self.relative_path} (looked in {path})")
        return path


@dataclass(frozen=True)
class ArmDescription:
    """The joints the IK moves, in chain order, with their limits (m for prismatic joints,
    rad otherwise; a continuous joint is limited to [-pi, pi]) and which are prismatic."""

    joints: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    prismatic: tuple[bool, ...]

    def __post_init__(self) -> None:
        n = len(self.joints)
        if n == 0 or not (len(self.lower) == len(self.upper) == len(self.prismatic) == n):
            raise InputError(
                f"an arm needs one lower and upper limit and prismatic flag per joint; got "
                f"{n} joints, {len(self.lower)} lower, {len(self.upper)} upper, "
                f"{len(self.prismatic)} flags"
            )
        limits = zip(self.joints, self.lower, self.upper, strict=True)
        bad = [j for j, lo, hi in limits if not lo <= hi]
        if bad:
            raise InputError(f"arm joints with lower > upper limit: {', '.join(bad)}")

    @property
    def lower_array(self) -> np.ndarray:
        return np.array(self.lower, float)

    @property
    def upper_array(self) -> np.ndarray:
        return np.array(self.upper, float)

    def clip(self, q: np.ndarray) -> np.ndarray:
        """(..., J) configurations clamped into the limits."""
        return np.clip(np.asarray(q, float), self.lower_array, self.upper_array)

    def limit_margin(self, q: np.ndarray) -> np.ndarray:
        """(..., J) distance of each joint to its nearer limit (negative: outside)."""
        q = np.asarray(q, float)
        return np.minimum(q - self.lower_array, self.upper_array - q)


@dataclass(frozen=True)
class GripperDescription:
    """A parallel gripper: the palm link (the end-effector link itself: the boxes and the
    grasp transform are in its frame), the two prismatic finger joints (the first opens
    along the closing axis, the second against it), each finger's travel (m, from closed
    to open), the nominal maximum opening between the inner finger faces (m, from the
    meshes; `robot.gripper.gripper_geometry` derives the exact one) and the default force
    per finger (N, the URDF's joint effort)."""

    palm_link: str
    finger_joints: tuple[str, str]
    finger_links: tuple[str, str]
    finger_travel_m: tuple[float, float]
    max_width_m: float
    finger_force_n: float

    def __post_init__(self) -> None:
        lo, hi = self.finger_travel_m
        if not (0.0 <= lo < hi and self.max_width_m > 0 and self.finger_force_n > 0):
            raise InputError(
                f"gripper {self.palm_link}: finger travel must be 0 <= lower < upper, width and "
                f"force > 0; got travel {self.finger_travel_m}, width {self.max_width_m}, "
                f"force {self.finger_force_n}"
            )


@dataclass(frozen=True)
class GraspFrameDescription:
    """How a Contact-GraspNet grasp becomes an end-effector pose: ``R_grasp_ee`` (3x3, rows
    of the rotation whose columns are the ee axes in the grasp frame), where the predicted
    contact lies along the grasp's approach (``contact_depth_m``), and where it should land
    on this gripper: at ``pad_fraction`` of the finger pads along the approach (0 = their
    back edge, 1 = the tips), or, with None, the ee origin is the grasp origin (the gripper
    Contact-GraspNet was trained on)."""

    R_grasp_ee: tuple[tuple[float, float, float], ...]
    contact_depth_m: float = 0.1034
    pad_fraction: float | None = None

    def __post_init__(self) -> None:
        R = np.array(self.R_grasp_ee, float)
        if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-9):
            raise InputError(f"R_grasp_ee must be a 3x3 rotation, got {self.R_grasp_ee}")
        if not np.isclose(np.linalg.det(R), 1.0):
            raise InputError("R_grasp_ee must be a proper rotation (det +1)")
        if self.pad_fraction is not None and not 0.0 <= self.pad_fraction <= 1.0:
            raise InputError(f"pad_fraction must lie in [0, 1], got {self.pad_fraction}")

    @property
    def R_grasp_ee_array(self) -> np.ndarray:
        return np.array(self.R_grasp_ee, float)


@dataclass(frozen=True)
class BaseDescription:
    """How the robot stands: 'wheeled' (the URDF's own mobile base, on the floor) or
    'pedestal' (the arm's root link bolted on top of a box the simulator builds, of
    ``pedestal_size_m`` (x, y) footprint and ``pedestal_height_m`` height, centred on the
    base frame). Both are moved by the simulator as one planar pose (x, y, yaw)."""

    kind: str
    pedestal_height_m: float = 0.0
    pedestal_size_m: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        if self.kind not in BASE_KINDS:
            raise InputError(f"unknown base kind {self.kind!r}; use one of {', '.join(BASE_KINDS)}")
        if self.kind == "pedestal" and not (
            self.pedestal_height_m > 0 and min(self.pedestal_size_m) > 0
        ):
            raise InputError(
                f"a pedestal base needs a height and footprint > 0, got "
                f"{self.pedestal_height_m} m and {self.pedestal_size_m} m"
            )

    def T_base_root(self) -> np.ndarray:
        """4x4 pose of the URDF's root link in the base frame (the pedestal's top centre)."""
        T = np.eye(4)
        T[2, 3] = self.pedestal_height_m if self.kind == "pedestal" else 0.0
        return T


@dataclass(frozen=True)
class CameraDescription:
    """The camera that sees the object for the partial cloud: 'head' (a link of the robot,
    aimed by its pan and tilt joints) or 'fixed' (a camera on the robot's base at
    ``position_base_m`` looking at ``target_base_m``, both in the base frame); vertical field
    of view in degrees."""

    kind: str
    fov_y_deg: float
    link: str | None = None
    pan_joint: str | None = None
    tilt_joint: str | None = None
    position_base_m: tuple[float, float, float] | None = None
    target_base_m: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if self.kind not in CAMERA_KINDS:
            raise InputError(
                f"unknown camera kind {self.kind!r}; use one of {', '.join(CAMERA_KINDS)}"
            )
        if not 0 < self.fov_y_deg < 180:
            raise InputError(f"camera fov_y_deg must be in (0, 180), got {self.fov_y_deg}")
        if self.kind == "head" and None in (self.link, self.pan_joint, self.tilt_joint):
            raise InputError("a head camera needs its link, pan joint and tilt joint")
        if self.kind == "fixed" and None in (self.position_base_m, self.target_base_m):
            raise InputError("a fixed camera needs position_base_m and target_base_m")


@dataclass(frozen=True)
class RobotDescription:
    """One robot (see the module docstring for the frames). ``home``: the configuration of
    `arm.joints` the robot is loaded in (clear of the table); ``carry``: the configuration it
    drives with an object, or None to keep the one the grasp's lift ended in."""

    name: str
    urdf: UrdfSource
    arm: ArmDescription
    ee_link: str
    gripper: GripperDescription
    grasp_frame: GraspFrameDescription
    home: tuple[float, ...]
    carry: tuple[float, ...] | None
    base: BaseDescription
    camera: CameraDescription

    def __post_init__(self) -> None:
        if self.gripper.palm_link != self.ee_link:
            raise InputError(
                f"robot {self.name}: the gripper's palm link {self.gripper.palm_link!r} must be "
                f"the end-effector link {self.ee_link!r} (boxes and grasp frame live there)"
            )
        n = len(self.arm.joints)
        for label, q in (("home", self.home), ("carry", self.carry)):
            if q is None:
                continue
            if len(q) != n:
                raise InputError(
                    f"robot {self.name}: {label} has {len(q)} values for {n} arm joints"
                )
            if (self.arm.limit_margin(np.array(q)) < 0).any():
                raise InputError(f"robot {self.name}: {label} {q} lies outside the joint limits")

    def urdf_path(self) -> Path:
        return self.urdf.path()
