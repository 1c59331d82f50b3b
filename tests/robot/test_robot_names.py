"""The naming rule of issue 26: no module outside ``robot/`` and the simulator's robot loaders
(``sim/fetch.py``, ``sim/panda.py``, ``sim/arm_robot.py``) writes a joint or link name of the
Fetch or the Panda; the others read them from the description or the loader's constants."""

from __future__ import annotations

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
