"""The shipped contact-model checkpoints: they load, and the held-out model beats chance on
a held-out object (mug) with the mesh voxelization as input."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from contacthandover.contacts.examples import HELDOUT_OBJECTS
from contacthandover.contacts.quality import f1_score
from contacthandover.contacts.rules import mark_contacts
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
    """On the held-out mug (mesh voxelization) the model's marking under its own contact rule
    for one person (`expected_f1`) beats, against each participant, a random marking of the
    same share: expected F1 2 s r / (s + r) for marked share s and participant share r. (The
    majority map of the mug covers 0.2 % of its surface, too little to score against.)"""
    from contacthandover.contacts.examples import example_from_maps
    from contacthandover.contacts.maps import load_object_maps

    ex = example_from_maps(load_object_maps("mug"))
    model = ContactModel.from_pretrained("heldout")
    assert "mug" not in model.card["train_objects"]
    prob = model.predict((ex.solid, ex.frame))
    i, j, k = ex.surface_ijk.T.astype(np.int64)
    pred = mark_contacts(prob[i, j, k], "expected_f1").is_contact
    f1, chance = [], []
    for lab in ex.labels:
        seen = lab != 2
        s, r = float(pred[seen].mean()), float((lab[seen] == 1).mean())
        f1.append(f1_score(pred, lab))
        chance.append(2 * s * r / (s + r) if s + r > 0 else 0.0)
    assert 0.0 < np.mean(pred) < 0.9
    assert np.mean(f1) > np.mean(chance) + 0.05, (np.mean(f1), np.mean(chance))


def test_cards_state_their_quality():
    """Each shipped card records its calibrated quality (the held-out objects' too for the
    heldout split), and a `measured` record, where present, names its held-out objects and
    renders in the card's Markdown."""
    for split in ("all", "heldout"):
        card = ContactModel.from_pretrained(split).card
        cal = card["metrics"]["calibrated"]
        assert 0.0 <= cal["train_mean_f1_majority"] <= 1.0
        assert cal["threshold"] == pytest.approx(card["threshold"])
        if split == "heldout":
            assert 0.0 <= cal["heldout_mean_f1_majority"] <= 1.0
        measured = card.get("measured")
        text = checkpoint_path(split).with_suffix(".md").read_text(encoding="utf-8")
        if measured:
            assert measured["rows"] and "## Measured after training" in text
            for row in measured["rows"]:
                assert 0.0 <= row["f1_mean"] <= 1.0
            if split == "heldout":
                assert any(set(HELDOUT_OBJECTS) <= set(r["object_list"]) for r in measured["rows"])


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
