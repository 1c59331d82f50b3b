"""The naming rule of issue 26: no module outside ``robot/`` and the simulator's robot loaders
(``sim/fetch.py``, ``sim/panda.py``, ``sim/arm_robot.py``) writes a joint or link name of the
Fetch or the Panda; the others read them from the description or the loader's constants."""

from __future__ import annotations

import ast
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from contacthandover.errors import AssetError
from contacthandover.robot.robots import FETCH, PANDA

SRC = Path(__file__).resolve().parents[2] / "src" / "contacthandover"
LOADERS = {SRC / "sim" / n for n in ("fetch.py", "panda.py", "arm_robot.py")}


def _urdf_names() -> set[str]:
    names = set()
    for robot in (FETCH, PANDA):
        try:
            root = ET.parse(robot.urdf_path()).getroot()
        except AssetError as exc:
            pytest.skip(f"robot URDF not available: {exc}")
        names |= {e.get("name") for e in (*root.findall("joint"), *root.findall("link"))}
    return names


def named_in(text: str, names: set[str]) -> list[str]:
    """The names that stand in `text` as whole string literals ('name' or "name")."""
    found = {m.group(2) for m in re.finditer(r"(['\"])([A-Za-z0-9_]+)\1", text)}
    return sorted(found & names)


def test_named_in_finds_whole_literals_only():
    names = {"gripper_link", "panda_hand"}
    text = "a = 'gripper_link'\nb = \"panda_hand\"\nc = 'gripper_link_2'\n# gripper_link\n"
    assert named_in(text, names) == ["gripper_link", "panda_hand"]


def test_no_module_outside_robot_and_the_loaders_names_a_joint_or_link():
    names = _urdf_names()
    assert {"torso_lift_joint", "gripper_link", "panda_hand", "panda_joint4"} <= names
    bad = {}
    for path in sorted(SRC.rglob("*.py")):
        if path in LOADERS or (SRC / "robot") in path.parents:
            continue
        found = named_in(path.read_text(), names)
        if found:
            bad[str(path.relative_to(SRC))] = found
    assert bad == {}, bad
    # the loaders do name them (the rule is not vacuous)
    assert named_in((SRC / "sim" / "fetch.py").read_text(), names)


# the robot loader: the two robot modules, their base and the world that picks one
LOADER_MODULES = {*LOADERS, SRC / "sim" / "world.py"}
NAME_CONSTANT = re.compile(r"\b[A-Z][A-Z0-9_]*(?:JOINTS?|LINKS?|CHAIN|_ARM|_MAX_M)\b")


def imported_loader_constants(text: str) -> list[str]:
    """The upper-case names of joints, links or poses `text` imports from ``sim.fetch`` or
    ``sim.panda`` (e.g. ``IK_JOINTS``, ``FINGER_LINKS``, ``TUCKED_ARM``), at any depth."""
    found = set()
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.ImportFrom) and node.module in (
            "contacthandover.sim.fetch",
            "contacthandover.sim.panda",
        ):
            found |= {a.name for a in node.names if NAME_CONSTANT.fullmatch(a.name)}
    return sorted(found)


def robot_fields_read(text: str) -> list[str]:
    """Where `text` reads a joint or link field of one named robot's description
    (``FETCH.gripper``, ``PANDA.arm``, ``FETCH.ee_link``, ``FETCH.camera``)."""
    pattern = r"\b(?:FETCH|PANDA)\.(?:arm|gripper|ee_link|camera)\b"
    return sorted(set(re.findall(pattern, text)))


def test_the_helpers_find_imports_and_fields():
    text = (
        "from contacthandover.sim.fetch import IK_JOINTS, Fetch\n"
        "def f():\n"
        "    from contacthandover.sim.fetch import (\n"
        "        FINGER_LINKS,\n        TUCKED_ARM,\n    )\n"
        "x = FETCH.gripper.finger_links\ny = FETCH.grasp_frame\n"
    )
    assert imported_loader_constants(text) == ["FINGER_LINKS", "IK_JOINTS", "TUCKED_ARM"]
    assert robot_fields_read(text) == ["FETCH.gripper"]


def test_no_module_outside_robot_and_the_loader_takes_joint_or_link_names_of_one_robot():
    """Stages read joints and links from the world's robot (`ArmRobot`: arm_joints,
    finger_joints, finger_links, planning_links, gripper_geometry), never the Fetch's or the
    Panda's own constants or description fields."""
    bad = {}
    for path in sorted(SRC.rglob("*.py")):
        if path in LOADER_MODULES or (SRC / "robot") in path.parents:
            continue
        text = path.read_text()
        found = imported_loader_constants(text) + robot_fields_read(text)
        if found:
            bad[str(path.relative_to(SRC))] = found
    assert bad == {}, bad
    # the loaders do take them (the rule is not vacuous)
    assert robot_fields_read((SRC / "sim" / "fetch.py").read_text()) == []  # it aliases _ROBOT
    assert imported_loader_constants((SRC / "sim" / "fetch.py").read_text()) == []
    assert NAME_CONSTANT.findall((SRC / "sim" / "fetch.py").read_text())
