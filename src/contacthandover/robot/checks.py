"""Does a robot description agree with its URDF? `description_problems` lists every
disagreement (empty: none), `check_robot` raises them as one line. What a new robot record
must pass before the simulator or the grasp frames use it; no physics.

Checked: the arm joints are the moving joints from the URDF's root to the end-effector link,
in order, each of the declared kind, with limits inside the URDF's (a continuous joint takes
any); the finger joints are prismatic, on the palm link, move the named finger links, and
their travel lies inside the URDF's; the gripper boxes build from the collision geometry and
open to the declared width (within 1 mm); a Contact-GraspNet grasp of half the maximum
width puts both its contacts inside the closing volume (1 mm slack); a head camera's link and
joints exist.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from contacthandover.errors import AssetError, ContactHandoverError, InputError
from contacthandover.robot.description import RobotDescription

WIDTH_TOLERANCE_M = 1e-3


def _limits(joint: ET.Element) -> tuple[float, float]:
    if joint.get("type") == "continuous":
        return -np.inf, np.inf
    lim = joint.find("limit")
    if lim is None:
        return -np.inf, np.inf
    return float(lim.get("lower", "-inf")), float(lim.get("upper", "inf"))


def description_problems(robot: RobotDescription, urdf_path: Path | None = None) -> list[str]:
    """Each way `robot` disagrees with its URDF (default: the description's), one short line
    each; an empty list when it agrees."""
    from contacthandover.robot.gripper import T_grasp_ee, gripper_geometry
    from contacthandover.robot.kinematics import KinematicChain

    path = Path(urdf_path) if urdf_path is not None else robot.urdf_path()
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        return [f"unreadable URDF {path}: {exc}"]
    joints = {j.get("name"): j for j in root.findall("joint")}
    links = {ln.get("name") for ln in root.findall("link")}
    problems: list[str] = []
    try:
        KinematicChain.from_urdf(path, robot.arm.joints, robot.ee_link)
    except ContactHandoverError as exc:
        problems.append(str(exc))
    arm = robot.arm
    for name, lo, hi, pri in zip(arm.joints, arm.lower, arm.upper, arm.prismatic, strict=True):
        j = joints.get(name)
        if j is None:
            problems.append(f"arm joint {name} is not in the URDF")
            continue
        if (j.get("type") == "prismatic") != pri:
            problems.append(f"arm joint {name} is {j.get('type')}, described prismatic={pri}")
        ulo, uhi = _limits(j)
        if not ulo <= lo <= hi <= uhi:
            problems.append(
                f"arm joint {name}: limits [{lo}, {hi}] leave the URDF's [{ulo}, {uhi}]"
            )
    g = robot.gripper
    if g.palm_link not in links:
        problems.append(f"palm link {g.palm_link} is not in the URDF")
    for name, link in zip(g.finger_joints, g.finger_links, strict=True):
        j = joints.get(name)
        if j is None:
            problems.append(f"finger joint {name} is not in the URDF")
            continue
        if j.get("type") != "prismatic":
            problems.append(f"finger joint {name} is {j.get('type')}, not prismatic")
        if j.find("parent").get("link") != g.palm_link:
            problems.append(f"finger joint {name} is not on the palm link {g.palm_link}")
        if j.find("child").get("link") != link:
            problems.append(f"finger joint {name} moves {j.find('child').get('link')}, not {link}")
        ulo, uhi = _limits(j)
        if not ulo <= g.finger_travel_m[0] < g.finger_travel_m[1] <= uhi:
            problems.append(
                f"finger joint {name}: travel {g.finger_travel_m} leaves [{ulo}, {uhi}]"
            )
    if problems:  # the geometry below needs the joints above
        return problems
    try:
        geometry = gripper_geometry(robot, str(path))
    except ContactHandoverError as exc:
        return [*problems, f"gripper boxes: {exc}"]
    if abs(geometry.max_width_m - g.max_width_m) > WIDTH_TOLERANCE_M:
        problems.append(
            f"gripper opens to {geometry.max_width_m:.4f} m between the finger boxes, described "
            f"{g.max_width_m} m"
        )
    w = 0.5 * geometry.max_width_m
    T_ee_grasp = np.linalg.inv(T_grasp_ee(robot, geometry=geometry))
    d = robot.grasp_frame.contact_depth_m
    contacts = np.array([(T_ee_grasp @ [s * w / 2, 0.0, d, 1.0])[:3] for s in (-0.98, 0.98)])
    volume = geometry.closing_box_in_gripper(w + WIDTH_TOLERANCE_M)
    if not volume.contains(contacts).all():
        problems.append(
            f"a grasp {w:.3f} m wide puts its contacts at {np.round(contacts, 4).tolist()} "
            f"(end-effector frame), outside the closing volume"
        )
    cam = robot.camera
    if cam.kind == "head":
        if cam.link not in links:
            problems.append(f"camera link {cam.link} is not in the URDF")
        for name in (cam.pan_joint, cam.tilt_joint):
            if name not in joints:
                problems.append(f"camera joint {name} is not in the URDF")
    return problems


def check_robot(robot: RobotDescription, urdf_path: Path | None = None) -> None:
    """`InputError` (`AssetError` for an unreadable URDF) listing every problem on one line."""
    problems = description_problems(robot, urdf_path)
    if not problems:
        return
    kind = AssetError if problems[0].startswith("unreadable URDF") else InputError
    raise kind(f"robot {robot.name} disagrees with its URDF: {'; '.join(problems)}")
