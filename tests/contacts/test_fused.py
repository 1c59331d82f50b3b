"""Fused-grid training data: label transfer, grid symmetries, the soft loss, test-time
averaging and a short training run on a cache of fused grids."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from tests.contacts.test_voxnet import SMALL, box_example

from contacthandover import voxelgrid as VG
from contacthandover.contacts import fused as FU
from contacthandover.contacts import train as T
from contacthandover.contacts.voxnet import ContactModel, VoxNet
from contacthandover.errors import InputError
from contacthandover.voxelgrid import surface_of


def _rz(yaw: float, t=(0.6, -0.05, 0.78)) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    T_ = np.eye(4)
    T_[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T_[:3, 3] = t
    return T_


def fused_of(ex, seed: int, yaw_quarter: int = 0) -> FU.FusedGrid:
    """A 'fused' grid that is the example's own solid turned by quarter turns about z: the
    world pose of the object is known exactly, so label transfer must be exact."""
    k = yaw_quarter % 4
    occ = np.rot90(ex.solid, k, axes=(0, 1)).copy()
    res = occ.shape[0]
    vs = ex.frame.voxel_size_m
    # grid frame: the source grid turned by k quarter turns about its centre, then placed
    yaw = k * math.pi / 2
    centre = ex.frame.T_frame_grid[:3, 3] + 0.5 * res * vs
    T_world_obj = _rz(yaw)
    R = T_world_obj[:3, :3]
    T_world_grid = np.eye(4)
    T_world_grid[:3, :3] = np.eye(3)
    T_world_grid[:3, 3] = R @ centre + T_world_obj[:3, 3] - 0.5 * res * vs
    from contacthandover.voxelgrid import GridFrame

    frame = GridFrame(T_world_grid, vs, res)
    ijk = np.argwhere(surface_of(occ)).astype(np.int16)
    return FU.FusedGrid(ex.name, seed, occ, ijk, frame, T_world_obj, yaw)


@pytest.mark.parametrize("k", [0, 1, 3])
def test_labels_transfer_exactly_to_a_turned_copy(k):
    ex = box_example(participants=3)
    fg = fused_of(ex, 1000, k)
    idx, dist = FU.nearest_truth(ex, fg)
    assert np.max(dist) < 1e-6  # every fused surface voxel sits on a true one
    lab = FU.fused_labels(ex, fg)
    # the transferred labels of participant 0 (top band) sit on the top of the turned box
    pts = fg.frame.indices_to_points(fg.surface_ijk.astype(np.int64))
    top = pts[:, 2] > pts[:, 2].max() - 3 * fg.frame.voxel_size_m + 1e-9
    assert np.array_equal(lab[0] == 1, top)
    fx = FU.fused_example(ex, fg)
    # participants 1 of 3 touch +x too: soft share 1/3 there, 1 on top, 0 elsewhere
    u = np.unique(fx.soft)
    assert np.all(np.min(np.abs(u[:, None] - np.array([0.0, 1 / 3, 1.0])), axis=1) < 1e-6)
    assert np.all(fx.soft[top] == 1.0) and fx.observed.all()
    assert np.array_equal(fx.majority, (fx.soft > 0.5).astype(np.uint8))


def test_cache_round_trip_and_missing_grid(tmp_path):
    ex = box_example()
    fg = fused_of(ex, 1003, 1)
    path = fg.save(FU.fused_path(tmp_path, "ycb:box", 1003))
    assert path.name == "seed1003.npz" and path.parent.name == "ycb_box"
    back = FU.FusedGrid.load(path)
    assert np.array_equal(back.occupancy, fg.occupancy)
    assert np.array_equal(back.surface_ijk, fg.surface_ijk)
    assert np.allclose(back.frame.T_frame_grid, fg.frame.T_frame_grid)
    assert np.allclose(back.T_world_obj, fg.T_world_obj) and back.seed == 1003
    with pytest.raises(InputError, match="cache_fused_grids"):
        FU.load_fused(tmp_path, "box", [7])
    path.write_bytes(b"not an npz")
    with pytest.raises(InputError, match="unreadable"):
        FU.FusedGrid.load(path)


def test_rot_flip_is_inverted_and_is_a_rotation_about_z():
    a = np.random.default_rng(0).random((6, 6, 6))
    for k in range(4):
        for fl in (False, True):
            assert np.array_equal(VG.unrot_flip(VG.rot_flip(a, k, fl), k, fl), a)
    # one quarter turn (counter-clockwise seen from +z) takes voxel (i, j) to (R-1-j, i)
    b = VG.rot_flip(a, 1, False)
    assert b[5 - 2, 1, 3] == a[1, 2, 3]


def test_soft_loss_is_minimal_at_the_soft_target():
    q = torch.tensor([0.0, 0.2, 0.5, 0.9])
    mask = torch.ones(4, dtype=bool)
    z = torch.zeros(4, requires_grad=True)

    def loss_at(z):
        logits = torch.stack([torch.zeros(4), z])[None, :, :, None, None]
        return T.soft_contact_loss(logits, q[None, :, None, None], mask[None, :, None, None])

    # hand-computed binary cross-entropy at z = 0: log 2 per voxel
    assert float(loss_at(z).detach()) == pytest.approx(math.log(2.0), rel=1e-6)
    # gradient vanishes at z = logit(q) (q in (0, 1))
    zq = torch.logit(q.clamp(1e-4, 1 - 1e-4)).requires_grad_(True)
    loss_at(zq).backward()
    assert torch.allclose(zq.grad[1:], torch.zeros(3), atol=1e-5)
    # an empty mask gives a zero loss, not NaN
    empty = T.soft_contact_loss(
        torch.zeros(1, 2, 4, 1, 1), torch.zeros(1, 4, 1, 1), torch.zeros(1, 4, 1, 1, dtype=bool)
    )
    assert float(empty) == 0.0


def test_object_norm_weighs_every_object_the_same():
    # item 0: 8 masked voxels all with loss log 2 (z = 0); item 1: 2 masked voxels, confident
    # and right (q = 1, z = 20: loss ~0). Voxel norm: (8 log 2 + ~0) / 10; object norm:
    # (log 2 + ~0) / 2.
    logits = torch.zeros(2, 2, 8, 1, 1)
    logits[1, 1] = 20.0
    q = torch.zeros(2, 8, 1, 1)
    q[0] = 0.5
    q[1] = 1.0
    mask = torch.zeros(2, 8, 1, 1, dtype=bool)
    mask[0] = True
    mask[1, :2] = True
    voxel = T.soft_contact_loss(logits, q, mask, norm="voxel")
    obj = T.soft_contact_loss(logits, q, mask, norm="object")
    assert float(voxel) == pytest.approx(8 * math.log(2.0) / 10, rel=1e-4)
    assert float(obj) == pytest.approx(math.log(2.0) / 2, rel=1e-4)
    # an item without masked voxels does not dilute the mean
    mask[1] = False
    assert float(T.soft_contact_loss(logits, q, mask, norm="object")) == pytest.approx(
        math.log(2.0), rel=1e-5
    )
    with pytest.raises(InputError, match="loss norm"):
        T.soft_contact_loss(logits, q, mask, norm="pixel")
    with pytest.raises(InputError, match="loss norm"):
        T.TrainConfig(loss_norm="pixel")


def test_test_time_views_make_the_prediction_equivariant():
    torch.manual_seed(0)
    net = VoxNet(SMALL)
    ex = box_example(half=(0.05, 0.02, 0.02))
    occ = ex.solid
    size = np.array([ex.frame.voxel_size_m])
    m1 = ContactModel(net, {"tta_views": 1})
    m4 = ContactModel(net, {"tta_views": 4})
    p = m4.predict_batch(occ[None], size)[0]
    p_turned = m4.predict_batch(VG.rot_flip(occ, 1, False)[None], size)[0]
    assert np.allclose(VG.rot_flip(p, 1, False), p_turned, atol=1e-5)
    # a single view is not equivariant (the coordinate channels are fixed to the grid)
    q = m1.predict_batch(occ[None], size)[0]
    q_turned = m1.predict_batch(VG.rot_flip(occ, 1, False)[None], size)[0]
    assert not np.allclose(VG.rot_flip(q, 1, False), q_turned, atol=1e-5)


def test_fused_training_learns_and_writes_a_fused_card(tmp_path):
    exs = [box_example(name="box"), box_example(half=(0.03, 0.05, 0.025), name="box2")]
    for ex in exs:
        for i, s in enumerate((1000, 1001, 1002)):
            fused_of(ex, s, i).save(FU.fused_path(tmp_path / "cache", ex.name, s))
    cfg = T.TrainConfig(
        epochs=8,
        batch_size=2,
        widths=SMALL,
        lr=1e-2,
        warmup_steps=1,
        seed=3,
        train_seeds=(1000, 1001),
        val_seeds=(1002,),
        tta_views=2,
    )
    r = T.train(exs, cfg, out=tmp_path / "f.pt", progress=False, fused_root=tmp_path / "cache")
    losses = [h["loss"] for h in r.history]
    assert losses[-1] < 0.8 * losses[0]
    card = r.card
    assert card["inputs"] == "fused" and card["tta_views"] == 2
    assert 0.2 <= card["threshold"] <= 0.8
    assert "box@1002" in card["metrics"]["calibrated"]["per_object"]
    model = ContactModel.from_checkpoint(tmp_path / "f.pt")
    assert model.tta_views == 2
    # recalibrating with this code reproduces the card's threshold and keeps the record
    again = T.recalibrate(tmp_path / "f.pt", exs, (), tmp_path / "cache")
    assert again["threshold"] == card["threshold"]
    assert again["recalibrated_from_threshold"] == card["threshold"]
    assert again["loss_curve"] == card["loss_curve"]
    assert ContactModel.from_checkpoint(tmp_path / "f.pt").card["threshold"] == card["threshold"]
    with pytest.raises(InputError, match="no fused grid"):
        T.train(
            exs,
            T.TrainConfig(**{**cfg.__dict__, "train_seeds": (1005,)}),
            progress=False,
            fused_root=tmp_path / "cache",
        )
    with pytest.raises(InputError, match="overlap"):
        T.TrainConfig(train_seeds=(1, 2), val_seeds=(2,))
    with pytest.raises(InputError, match="soft"):
        T.TrainConfig(inputs="mesh", target="soft")


def test_cards_written_before_the_loss_norm_option_read_as_voxel_norm():
    import json
    from pathlib import Path

    card = json.loads(
        (Path(T.__file__).parent / "checkpoints" / "heldout.json").read_text(encoding="utf-8")
    )
    card["config"].pop("loss_norm", None)
    assert T.config_from_card(card).loss_norm == "voxel"
