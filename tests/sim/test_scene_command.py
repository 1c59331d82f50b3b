"""``contacthandover scene``: the files it writes, scene.json's keys, and bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from contacthandover.cli import main as cli_main

HUMAN_KEYS = {
    "T_world_base",
    "height_m",
    "mass_kg",
    "shoulder_world",
    "elbow_world",
    "hand_world",
    "eye_world",
    "waist_height_m",
    "shoulder_height_m",
    "upper_arm_m",
    "forearm_m",
    "hand_m",
}


def _check_camera(cam: dict) -> None:
    assert cam["axes"] == "opencv"
    assert np.asarray(cam["K"]).shape == (3, 3)
    T = np.asarray(cam["T_world_camera"])
    assert T.shape == (4, 4)
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-9)
    assert cam["width"] > 0 and cam["height"] > 0


def test_scene_writes_pngs_and_json(tmp_path, world):
    out = tmp_path / "scene"
    assert cli_main(["scene", "--object", "hammer", "--seed", "2", "--out", str(out)]) == 0
    for name in ("third_person.png", "eye_view.png", "capture_views.png", "scene.json"):
        assert (out / name).is_file()
    rec = json.loads((out / "scene.json").read_text())
    assert rec["object"] == "hammer" and rec["seed"] == 2
    assert np.asarray(rec["T_world_obj"]).shape == (4, 4)
    assert np.asarray(rec["robot"]["T_world_base"]).shape == (4, 4)
    assert rec["table"]["top_height_m"] == pytest.approx(0.73)
    assert np.asarray(rec["table"]["T_world_table"]).shape == (4, 4)
    assert HUMAN_KEYS <= set(rec["human"])
    assert rec["human"]["height_m"] == pytest.approx(1.70, abs=0.01)
    assert len(rec["cameras"]["capture"]) == 16
    for cam in [*rec["cameras"]["capture"], rec["cameras"]["eye"]]:
        _check_camera(cam)
    # the record agrees with a world built the same way (same seed -> same pose)
    world.place_object(2)
    np.testing.assert_allclose(rec["T_world_obj"], world.T_world_obj(), atol=1e-6)
    world.place_object(0)


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--object", "hand"], "unavailable"),
        (["--object", "no_such_object"], "unknown object"),
        (["--object", "mug", "--seed", "1.5"], "--seed must be an integer"),
    ],
)
def test_scene_bad_input_is_one_line_exit_2(tmp_path, capsys, args, needle):
    assert cli_main(["scene", *args, "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1 and err.startswith("error:")


def test_scene_missing_assets(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("CONTACTHANDOVER_ASSETS", str(tmp_path / "nowhere"))
    assert cli_main(["scene", "--object", "mug", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert "CONTACTHANDOVER_ASSETS" in err and len(err.splitlines()) == 1


def _broken_root(tmp_path, real_robots: bool):
    """An assets folder whose files exist but are junk (optionally with the real robot and
    figure folders linked in, so that only the object mesh is broken)."""
    from contacthandover import assets

    real = assets.assets_root()
    root = tmp_path / "assets"
    linked = ("fetch", "human") if real_robots else ()
    for folder in linked:
        root.mkdir(parents=True, exist_ok=True)
        (root / folder).symlink_to(real / folder)
    junk = (*assets.REQUIRED_FILES, "contactdb/meshes/mug/mug.stl", "contactdb/meshes/mug/mug.urdf")
    for rel in junk:
        if rel.split("/")[0] in linked:
            continue
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text("not a real file\n")
    (root / "contactdb/use_object_names.txt").write_text("mug\n")
    return root


@pytest.mark.parametrize("real_robots, needle", [(False, "fetch_pybullet.urdf"), (True, "mug.stl")])
def test_scene_unreadable_assets(tmp_path, capsys, monkeypatch, real_robots, needle):
    root = _broken_root(tmp_path, real_robots)
    monkeypatch.setenv("CONTACTHANDOVER_ASSETS", str(root))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    assert cli_main(["scene", "--object", "mug", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and needle in err and len(err.splitlines()) == 1
