"""The ``contacthandover grasps`` command on a cloud file, and its bad-input errors."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from contacthandover import assets
from contacthandover.cli import main as cli_main
from contacthandover.errors import AssetError
from contacthandover.grasping.contact_graspnet import sample_scene_paths
from contacthandover.grasping.grasps import contacts_on_mask


def _scene_cloud_npz(tmp_path):
    data = np.load(sample_scene_paths()[0], allow_pickle=False)
    path = tmp_path / "cloud.npz"
    np.savez(path, points_world=data["arr_0"][0].astype(float) + data["arr_3"])
    return path


def test_grasps_command_writes_npz_and_png(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["grasps", "--cloud", str(_scene_cloud_npz(tmp_path)), "--out", str(out)]
    assert cli_main([*args, "--threads", "1"]) == 0
    with np.load(out / "grasps.npz") as g:
        assert g["T_world_grasp"].shape == (2048, 4, 4)
        assert g["scores"].shape == g["widths_m"].shape == (2048,)
        assert g["contact_points_world"].shape == (2048, 3)
        assert g["points_world"].shape == (20000, 3)
        assert (g["scores"] >= 0.23).sum() > 50
    img = np.asarray(Image.open(out / "grasps.png").convert("L"))
    assert img.shape[0] > 300 and img.std() > 10  # a drawing, not a blank page


def test_grasps_command_bad_input_is_one_line_exit_2(tmp_path, capsys):
    assert cli_main(["grasps", "--out", str(tmp_path)]) == 2
    assert "exactly one of --cloud" in capsys.readouterr().err
    bad = tmp_path / "bad.npz"
    np.savez(bad, points=np.zeros((10, 3)))
    assert cli_main(["grasps", "--cloud", str(bad), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "no 'points_world' array" in err and err.count("\n") == 1
    few = tmp_path / "few.npz"
    np.savez(few, points_world=np.random.default_rng(0).normal(size=(100, 3)))
    assert cli_main(["grasps", "--cloud", str(few), "--out", str(tmp_path)]) == 2
    assert "only 100 valid points" in capsys.readouterr().err
    assert cli_main(["grasps", "--cloud", str(tmp_path / "nope.npz"), "--out", str(tmp_path)]) == 2


def test_contacts_on_mask_uses_exact_cloud_points():
    pts = np.arange(30, dtype=float).reshape(10, 3)
    mask = np.zeros(10, bool)
    mask[[2, 5]] = True
    contacts = np.stack([pts[2], pts[3], pts[5] + 1e-3, pts[5]])
    assert contacts_on_mask(contacts, pts, mask).tolist() == [True, False, False, True]


@pytest.mark.sim
def test_grasps_command_on_simulated_head_camera_cloud(tmp_path):
    try:
        assets.assets_root()
    except AssetError as exc:
        pytest.skip(f"assets not available: {exc}")
    out = tmp_path / "mug"
    args = ["grasps", "--object", "mug", "--seed", "0", "--out", str(out), "--threads", "1"]
    assert cli_main(args) == 0
    with np.load(out / "grasps.npz") as g:
        on = g["contact_on_object"]
        assert g["object_mask"].shape == (len(g["points_world"]),) and g["object_mask"].any()
        # candidates on the mug exist, and their contacts are mug points above the table top
        good = on & (g["scores"] >= 0.23)
        assert good.sum() >= 10
        assert (g["contact_points_world"][good, 2] > 0.735).all()
    assert (out / "grasps.png").stat().st_size > 20_000
