"""The Fetch's COLLADA visuals as cached OBJ files: the same pictures, bit for bit."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest

from contacthandover import assets
from contacthandover.sim.visual_cache import collada_to_obj, urdf_with_obj_visuals

FETCH = "fetch/robots/fetch_pybullet.urdf"

_DAE = """<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset><unit name="meter" meter="1"/><up_axis>Z_UP</up_axis></asset>
  <library_geometries><geometry id="g"><mesh>
    <source id="p"><float_array id="pa" count="9">0 0 0 1 0 0 0 1.5 0</float_array></source>
    <source id="n"><float_array id="na" count="3">0 0 1</float_array></source>
    <vertices id="v"><input semantic="POSITION" source="#p"/></vertices>
    <polylist count="1"><input semantic="VERTEX" source="#v" offset="0"/>
      <input semantic="NORMAL" source="#n" offset="1"/><vcount>3</vcount><p>0 0 1 0 2 0</p>
    </polylist>
  </mesh></geometry></library_geometries>
  <library_visual_scenes><visual_scene id="s"><node id="a">
    <matrix sid="transform">MATRIX</matrix><instance_geometry url="#g"/>
  </node></visual_scene></library_visual_scenes>
</COLLADA>
"""
_IDENTITY = "1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"


def test_collada_to_obj_keeps_the_tokens_and_refuses_what_it_cannot_copy():
    obj = collada_to_obj(_DAE.replace("MATRIX", _IDENTITY))
    assert obj.splitlines() == ["v 0 0 0", "v 1 0 0", "v 0 1.5 0", "vn 0 0 1", "f 1//1 2//1 3//1"]
    assert collada_to_obj(_DAE.replace("MATRIX", "1 0 0 0.1 0 1 0 0 0 0 1 0 0 0 0 1")) is None
    assert (
        collada_to_obj(_DAE.replace("MATRIX", _IDENTITY).replace("<vcount>3", "<vcount>4")) is None
    )
    assert collada_to_obj(_DAE.replace('meter="1"', 'meter="0.01"')) is None
    assert collada_to_obj("<not xml") is None


def _renders(urdf: str) -> list[tuple[np.ndarray, ...]]:
    """Colour, depth and segmentation of the Fetch at random joint positions, four views."""
    c = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(urdf, useFixedBase=True, physicsClientId=c)
        rng = np.random.default_rng(3)
        out = []
        for view in range(4):
            for j in range(pb.getNumJoints(body, physicsClientId=c)):
                pb.resetJointState(body, j, float(rng.uniform(-1, 1)), physicsClientId=c)
            eye = [1.4 * np.cos(1.6 * view), 1.4 * np.sin(1.6 * view), 1.3]
            V = pb.computeViewMatrix(eye, [0, 0, 0.7], [0, 0, 1])
            P = pb.computeProjectionMatrixFOV(60, 4 / 3, 0.05, 5)
            _, _, rgb, depth, seg = pb.getCameraImage(
                160, 120, V, P, renderer=pb.ER_TINY_RENDERER, physicsClientId=c
            )
            out.append(tuple(np.asarray(a) for a in (rgb, depth, seg)))
        return out
    finally:
        pb.disconnect(c)


def test_fetch_with_obj_visuals_renders_the_same(tmp_path):
    original = assets.asset_path(FETCH)
    fast = urdf_with_obj_visuals(original, tmp_path)
    assert fast != original and fast.parent.parent == tmp_path / "urdf_obj_visuals"
    assert ".dae" not in fast.read_text() and "../meshes" not in fast.read_text()
    assert urdf_with_obj_visuals(original, tmp_path) == fast  # the second call reads the cache
    for a, b in zip(_renders(str(original)), _renders(str(fast)), strict=True):
        assert (a[2] >= 0).sum() > 1000  # the robot is in the picture
        for x, y in zip(a, b, strict=True):
            np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("missing", [True, False])
def test_a_urdf_without_collada_is_its_own_copy(tmp_path, missing):
    urdf = tmp_path / "box.urdf"
    urdf.write_text(
        '<robot name="b"><link name="l"><visual><geometry><mesh filename="'
        + ("gone.dae" if missing else "m.stl")
        + '"/></geometry></visual></link></robot>'
    )
    assert urdf_with_obj_visuals(urdf, tmp_path / "cache") == urdf.resolve()
