"""The shipped contact-model checkpoints: they load, and the held-out model beats chance on
a held-out object (mug) with the mesh voxelization as input."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from contacthandover.contacts.examples import HELDOUT_OBJECTS
from contacthandover.contacts.quality import majority_labels, surface_metrics
from contacthandover.contacts.voxnet import ContactModel, checkpoint_path


@pytest.mark.parametrize("split", ["all", "heldout"])
def test_shipped_checkpoints_load_with_their_cards(split):
    model = ContactModel.from_pretrained(split)
    card = model.card
    assert card["split"] == split and card["epochs"] >= 1 and "data_version" in card
    assert card["contact_source"] in ("synthetic", "contactdb")
    assert checkpoint_path(split).with_suffix(".json").is_file()
    held = set(card["heldout_objects"])
    assert held == (set(HELDOUT_OBJECTS) if split == "heldout" else set())
    assert not held & set(card["train_objects"])
    assert checkpoint_path(split).stat().st_size < 5e6


def test_heldout_model_beats_chance_on_mug():
    from contacthandover.contacts.examples import example_from_maps
    from contacthandover.contacts.maps import load_object_maps

    ex = example_from_maps(load_object_maps("mug"))
    model = ContactModel.from_pretrained("heldout")
    assert "mug" not in model.card["train_objects"]
    prob = model.predict((ex.solid, ex.frame))
    i, j, k = ex.surface_ijk.T.astype(np.int64)
    pred = prob[i, j, k] >= model.threshold
    m = surface_metrics(pred, ex.labels)
    maj = majority_labels(ex.labels)
    rate = float(np.mean(maj[maj != 2] == 1))
    # chance: a random prediction marking any share q of the voxels has expected F1
    # 2 q r / (q + r) <= 2 r / (1 + r) (q = 1); the model must beat the best such guess
    chance = 2 * rate / (1 + rate)
    assert m["f1_majority"] > chance, (m, rate)


@pytest.mark.slow
@pytest.mark.sim
def test_predict_contacts_command_end_to_end(tmp_path):
    out = tmp_path / "mug"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "contacthandover.cli",
            "predict-contacts",
            "--object",
            "mug",
            "--model",
            "heldout",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    z = np.load(out / "contacts.npz")
    assert z["prob"].shape == (64, 64, 64)
    n = len(z["points_world"])
    assert z["normals_world"].shape == (n, 3) and z["prob_points"].shape == (n,)
    scene = json.loads((out / "scene.json").read_text())
    assert scene["contacts"]["ground_truth"]["participants"] > 40
    # the surface points lie at the object's true position in the world
    T_world_obj = np.asarray(scene["T_world_obj"])
    assert np.linalg.norm(z["points_world"].mean(0)[:2] - T_world_obj[:2, 3]) < 0.05
    assert (out / "contacts.png").stat().st_size > 10_000
