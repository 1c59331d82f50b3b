"""VoxNet contact model: shapes, loss, augmentation alignment, training, checkpoints."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from contacthandover.contacts import augment as A
from contacthandover.contacts import examples as E
from contacthandover.contacts import quality as Q
from contacthandover.contacts import train as T
from contacthandover.contacts.voxnet import (
    ContactModel,
    VoxNet,
    check_occupancy,
    input_channels,
    load_checkpoint,
    occupancy_normals,
    save_checkpoint,
)
from contacthandover.errors import CheckpointError, InputError
from contacthandover.voxelgrid import GridFrame, frame_cube, surface_of

R = 64
SMALL = (4, 4, 8, 8)
BAND = 3  # voxels
# the paper's recipe (mesh voxelizations, one participant map per draw, weights 1:10)
MESH = {"inputs": "mesh", "target": "participant", "class_weights": (1.0, 10.0)}


def box_example(half=(0.05, 0.03, 0.02), name="box", participants=3) -> E.ObjectExample:
    """A box in its own frame: contact on a band 3 voxels deep below the top face (z = +hz);
    participant p also touches a 3-voxel band at the +x face when p is odd."""
    hx, hy, hz = half
    corners = np.array(
        [[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    )
    frame = frame_cube(corners)
    c = frame.centres()
    solid = (np.abs(c[..., 0]) < hx) & (np.abs(c[..., 1]) < hy) & (np.abs(c[..., 2]) < hz)
    surf = surface_of(solid)
    ijk = np.argwhere(surf)
    p_obj = frame.indices_to_points(ijk)
    top = p_obj[:, 2] > hz - BAND * frame.voxel_size_m
    plus_x = p_obj[:, 0] > hx - BAND * frame.voxel_size_m
    labels = np.zeros((participants, len(ijk)), np.uint8)
    for p in range(participants):
        labels[p] = top | (plus_x & (p % 2 == 1))
    return E.ObjectExample(
        name, solid, frame, ijk.astype(np.int16), labels, np.arange(participants)
    )


# ---------------------------------------------------------------------------------------
# Network


def test_forward_shapes_and_input_channels():
    torch.manual_seed(0)
    net = VoxNet(SMALL)
    ex = box_example()
    x = input_channels(ex.solid, ex.frame.voxel_size_m)
    assert x.shape == (5, R, R, R) and x.dtype == np.float32
    assert np.array_equal(x[0], ex.solid.astype(np.float32))
    # coordinates: channel 1 is x, increasing along axis 0, centred in [-1, 1]
    assert x[1, 0, 5, 7] == pytest.approx(-1 + 1 / R) and x[1, -1, 0, 0] == pytest.approx(1 - 1 / R)
    assert np.all(x[2, :, 3, :] == x[2, 0, 3, 0]) and np.all(x[3, 2, 2] == x[3, 0, 0])
    assert np.allclose(x[4], R * ex.frame.voxel_size_m / 0.3)
    out = net(torch.from_numpy(np.stack([x, x])))
    assert out.shape == (2, 2, R, R, R)
    with pytest.raises(InputError):
        net(torch.zeros(1, 4, R, R, R))


def test_parameter_count_of_default_widths():
    net = VoxNet()
    n = sum(p.numel() for p in net.parameters())
    # independent count of the layers listed in the module docstring (conv weights, GN affine)
    c1, c2, c3, c4 = net.widths

    def conv(a, b):  # 3x3x3 conv, no bias, then GroupNorm (weight + bias)
        return 27 * a * b + 2 * b

    expect = (
        conv(5, c1)
        + conv(c1, c2)
        + conv(c2, c3)
        + conv(c3, c4)
        + conv(c4, c4)
        + conv(2 * c4, c3)
        + conv(2 * c3, c2)
        + conv(2 * c2, c1)
        + (c1 + 5) * c1
        + c1
        + c1 * 2
        + 2
    )
    assert n == expect


# ---------------------------------------------------------------------------------------
# Loss


def test_loss_ignores_non_surface_voxels_and_matches_hand_computation():
    torch.manual_seed(0)
    g = torch.Generator().manual_seed(1)
    logits = torch.randn(1, 2, 8, 8, 8, generator=g)
    labels = torch.randint(0, 2, (1, 8, 8, 8), generator=g)
    surface = torch.zeros(1, 8, 8, 8, dtype=torch.bool)
    surface[0, 2:6, 2:6, 3] = True
    base = T.contact_loss(logits, labels, surface)
    # changing labels (and logits) off the surface changes nothing
    labels2 = labels.clone()
    labels2[~surface] = 1 - labels2[~surface]
    logits2 = logits.clone()
    logits2[:, :, ~surface[0]] += 5.0
    assert torch.equal(T.contact_loss(logits2, labels2, surface), base)
    # same with labels 2 instead of a mask
    lab3 = torch.where(surface, labels, torch.full_like(labels, 2))
    assert torch.allclose(T.contact_loss(logits, lab3), base)
    # hand computation: sum_i w_yi * -log softmax_i[yi] / sum_i w_yi over surface voxels
    lp = np.log(np.exp(logits.numpy()) / np.exp(logits.numpy()).sum(1, keepdims=True))
    m = surface.numpy()[0]
    y = labels.numpy()[0][m]
    w = np.where(y == 1, 10.0, 1.0)
    nll = -np.where(y == 1, lp[0, 1][m], lp[0, 0][m])
    assert float(base) == pytest.approx(float((w * nll).sum() / w.sum()), rel=1e-5)
    # no surface at all: zero, differentiable
    z = T.contact_loss(logits.requires_grad_(), labels, torch.zeros_like(surface))
    assert float(z.detach()) == 0.0
    z.backward()


# ---------------------------------------------------------------------------------------
# Augmentation


@pytest.mark.parametrize("yaw_deg", [0.0, 90.0, -37.0, 150.0])
def test_rotation_keeps_grid_and_labels_aligned(yaw_deg):
    """Against the analytic rotated box: occupancy IoU, every label on the new surface, and
    contact labels exactly where the rotated box's top face / +x face are."""
    ex = box_example()
    hx, hy, hz = 0.05, 0.03, 0.02
    yaw = math.radians(yaw_deg)
    p = 1  # top and +x face
    solid, labels, frame = A.rotate_example(ex, ex.labels[p], yaw)
    c = frame.centres()
    Rz = A._rot_z(yaw)
    back = c.reshape(-1, 3) @ Rz  # rotated frame -> box frame
    inside = (
        (np.abs(back[:, 0]) < hx) & (np.abs(back[:, 1]) < hy) & (np.abs(back[:, 2]) < hz)
    ).reshape(solid.shape)
    iou = (solid & inside).sum() / (solid | inside).sum()
    assert iou > 0.85
    surf = surface_of(solid)
    assert np.all(labels[~surf] == 2)
    lab_ijk = np.argwhere(labels != 2)
    assert len(lab_ijk) > 0.95 * surf.sum()
    pts = frame.indices_to_points(lab_ijk) @ Rz
    vs = frame.voxel_size_m
    lab = labels[tuple(lab_ijk.T)]
    # source rule: contact where z > hz - 3 vs_src (top) or x > hx - 3 vs_src (+x); voxels
    # within one new voxel of those boundaries are ambiguous after resampling: not checked
    b = BAND * ex.frame.voxel_size_m
    top = pts[:, 2] > hz - b + vs
    plus_x = pts[:, 0] > hx - b + vs
    far = (pts[:, 2] < hz - b - vs) & (pts[:, 0] < hx - b - vs)
    assert top.sum() > 100 and plus_x.sum() > 50 and far.sum() > 1000
    assert np.mean(lab[top] == 1) > 0.99
    assert np.mean(lab[plus_x] == 1) > 0.99
    assert np.mean(lab[far] == 0) > 0.99
    # the new grid is framed like perception's: object centred, longest axis spans R - 6
    occ_pts = frame.indices_to_points(np.argwhere(solid))
    extent = occ_pts.max(0) - occ_pts.min(0) + vs
    assert np.max(extent) / vs == pytest.approx(R - 6, abs=1.5)


def test_rotation_by_90_degrees_is_a_permutation_of_axes():
    ex = box_example(half=(0.04, 0.04, 0.02))  # square footprint: the framing is unchanged
    solid, labels, frame = A.rotate_example(ex, ex.labels[1], math.pi / 2)
    # +90 deg about z maps +x to +y: rotated grid [i, j] == source [j, R-1-i]
    expect_solid = np.rot90(ex.solid, k=1, axes=(0, 1))
    expect_lab = np.rot90(ex.label_grid(1), k=1, axes=(0, 1))
    assert np.mean(solid == expect_solid) > 0.999
    both = (labels != 2) & (expect_lab != 2)
    assert both.sum() > 0.98 * (expect_lab != 2).sum()
    assert np.mean(labels[both] == expect_lab[both]) > 0.99


def test_augment_is_deterministic_and_tsdf_defects_stay_close():
    ex = box_example()
    cfg = A.AugmentConfig(p_tsdf=1.0)
    a = A.augment(ex, 1, np.random.default_rng(3), cfg)
    b = A.augment(ex, 1, np.random.default_rng(3), cfg)
    assert all(np.array_equal(x, y) for x, y in zip(a[:2], b[:2], strict=True)) and a[2] == b[2]
    solid = ex.solid
    noisy = A.tsdf_defects(solid, np.random.default_rng(0), cfg)
    iou = (solid & noisy).sum() / (solid | noisy).sum()
    assert 0.6 < iou < 1.0
    x, y = A.make_batch([ex, ex], np.random.default_rng(0), cfg)
    assert x.shape == (2, 5, R, R, R) and y.shape == (2, R, R, R) and y.dtype == torch.int64
    surf = surface_of(x[0, 0].numpy() > 0.5)
    assert np.all(y[0].numpy()[~surf] == 2)


# ---------------------------------------------------------------------------------------
# Metrics


def test_metrics_against_hand_counts():
    labels = np.array([[1, 1, 0, 0, 2], [1, 0, 0, 0, 0], [0, 1, 1, 2, 2]], np.uint8)
    pred = np.array([1, 1, 0, 0, 0], bool)
    err, i = Q.best_participant_error(pred, labels)
    assert (err, i) == (0.0, 0)
    maj = Q.majority_labels(labels)
    assert maj.tolist() == [1, 1, 0, 0, 0]
    assert Q.f1_score(np.array([1, 0, 1, 0, 0], bool), maj) == pytest.approx(2 * 1 / (2 + 2))
    err2, _ = Q.best_participant_error(np.zeros(5, bool), labels)
    assert err2 == pytest.approx(1 / 5)  # participant 1 has one contact among 5 observed


# ---------------------------------------------------------------------------------------
# Training


def test_few_steps_reduce_loss_and_are_deterministic(tmp_path):
    ex = [
        box_example(participants=1),
        box_example(half=(0.03, 0.05, 0.025), name="box2", participants=1),
    ]
    cfg = T.TrainConfig(
        **MESH,
        epochs=10,
        batch_size=2,
        widths=SMALL,
        lr=1e-2,
        warmup_steps=1,
        augment=A.NO_AUGMENT,
        seed=5,
    )
    r1 = T.train(ex, cfg, progress=False)
    losses = [h["loss"] for h in r1.history]
    assert losses[-1] < 0.75 * losses[0]
    # and on the data itself (not only the running loss): better than the untrained net
    x, y = A.make_batch(ex, np.random.default_rng(0), A.NO_AUGMENT)
    torch.manual_seed(5)
    untrained = VoxNet(SMALL)
    with torch.no_grad():
        assert T.contact_loss(r1.net(x), y) < 0.75 * T.contact_loss(untrained(x), y)
    # same seed, same weights (two short runs)
    short = T.TrainConfig(**{**cfg.__dict__, "epochs": 2})
    a, b = T.train(ex, short, progress=False), T.train(ex, short, progress=False)
    for wa, wb in zip(a.net.state_dict().values(), b.net.state_dict().values(), strict=True):
        assert torch.equal(wa, wb)


def test_resume_gives_the_same_weights_and_writes_card(tmp_path):
    ex = [box_example()]
    cfg = T.TrainConfig(
        **MESH,
        epochs=3,
        batch_size=1,
        widths=SMALL,
        warmup_steps=1,
        seed=1,
        augment=A.AugmentConfig(p_tsdf=0.5),
    )
    full = T.train(ex, cfg, out=tmp_path / "a.pt", progress=False)
    short = T.TrainConfig(**{**cfg.__dict__, "epochs": 2})
    T.train(ex, short, out=tmp_path / "b.pt", progress=False)
    # continue b to 3 epochs: the cosine schedule depends on the total, so only the epoch
    # count may differ; the result must equal the uninterrupted run
    interrupted = tmp_path / "c.pt"
    calls = []

    class Stop(Exception):
        pass

    def stop_after_two(epoch, row):
        calls.append(epoch)
        if epoch == 2:
            raise Stop

    with pytest.raises(Stop):
        T.train(ex, cfg, out=interrupted, progress=False, on_epoch=stop_after_two)
    resumed = T.train(ex, cfg, out=interrupted, resume=True, progress=False)
    assert [h["epoch"] for h in resumed.history] == [1, 2, 3]
    for a, b in zip(full.net.state_dict().values(), resumed.net.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    card = (tmp_path / "a.json").read_text()
    for key in ("data_version", "contact_source", "wall_time_s", "seed", "metrics"):
        assert key in card
    assert (tmp_path / "a_loss.png").stat().st_size > 1000
    model = ContactModel.from_checkpoint(tmp_path / "a.pt")  # weights_only load of the card
    assert model.card["seed"] == 1 and 0.3 <= model.threshold <= 0.95
    assert (tmp_path / "a.md").is_file()
    # a state made with other settings is refused
    other = T.TrainConfig(**{**cfg.__dict__, "lr": 0.5})
    with pytest.raises(CheckpointError):
        T.train(ex, other, out=interrupted, resume=True, progress=False)


# ---------------------------------------------------------------------------------------
# Checkpoints and bad input


def test_checkpoint_round_trip_and_bad_checkpoints(tmp_path):
    torch.manual_seed(0)
    net = VoxNet(SMALL)
    path = tmp_path / "m.pt"
    save_checkpoint(path, net, {"split": "test"})
    loaded, card = load_checkpoint(path)
    assert card == {"split": "test"}
    for a, b in zip(net.state_dict().values(), loaded.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    with pytest.raises(CheckpointError, match="missing"):
        load_checkpoint(tmp_path / "nope.pt")
    bad = tmp_path / "corrupt.pt"
    bad.write_bytes(path.read_bytes()[:500])
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(bad)
    payload = torch.load(path, weights_only=True)
    wrong_arch = dict(payload, arch={"name": "other", "version": 1, "widths": list(SMALL)})
    torch.save(wrong_arch, tmp_path / "arch.pt")
    with pytest.raises(CheckpointError, match="another architecture"):
        load_checkpoint(tmp_path / "arch.pt")
    wrong_widths = dict(payload, arch=dict(payload["arch"], widths=[8, 8, 8, 8]))
    torch.save(wrong_widths, tmp_path / "widths.pt")
    with pytest.raises(CheckpointError, match="does not match"):
        load_checkpoint(tmp_path / "widths.pt")
    sd = dict(payload["state_dict"])
    sd.pop(next(iter(sd)))
    sd["extra.weight"] = torch.zeros(1)
    torch.save(dict(payload, state_dict=sd), tmp_path / "keys.pt")
    with pytest.raises(CheckpointError, match="does not match"):
        load_checkpoint(tmp_path / "keys.pt")
    torch.save(dict(payload, card={"x": np.float64(1.0)}), tmp_path / "numpy.pt")
    with pytest.raises(CheckpointError, match="weights_only"):
        load_checkpoint(tmp_path / "numpy.pt")
    torch.save({"weights": 1}, tmp_path / "notours.pt")
    with pytest.raises(CheckpointError, match="not a contact-model"):
        load_checkpoint(tmp_path / "notours.pt")


def test_bad_grids_are_refused_and_predict_gives_surface_contacts(tmp_path):
    torch.manual_seed(0)
    model = ContactModel(VoxNet(SMALL))
    ex = box_example()
    with pytest.raises(InputError, match="shape"):
        check_occupancy(np.zeros((32, 32, 32), bool))
    with pytest.raises(InputError, match="dtype"):
        check_occupancy(np.full((R, R, R), 0.5, np.float32))
    with pytest.raises(InputError, match="empty"):
        check_occupancy(np.zeros((R, R, R), bool))
    with pytest.raises(InputError):
        model.predict("not a grid")
    # an ObjectGrid-like object placed in the world with a yaw and a translation
    T_world_grid = np.eye(4)
    T_world_grid[:3, :3] = A._rot_z(0.3)
    T_world_grid[:3, 3] = (0.5, -0.2, 0.8)
    frame = GridFrame(T_world_grid, ex.frame.voxel_size_m)

    class Grid:
        occupancy = ex.solid
        surface = surface_of(ex.solid)

    Grid.frame = frame
    prob = model.predict(Grid())
    assert prob.shape == (R, R, R) and prob.dtype == np.float32
    assert np.all((prob >= 0) & (prob <= 1))
    sc = model.surface_contacts(Grid(), prob)
    n = int(Grid.surface.sum())
    assert sc.points_world.shape == (n, 3) and sc.normals_world.shape == (n, 3)
    assert sc.prob_points.shape == (n,)
    # normals point outward: away from the box centre, in the world frame
    centre = frame.indices_to_points(np.argwhere(ex.solid)).mean(0)
    assert np.mean(np.sum((sc.points_world - centre) * sc.normals_world, 1) > 0) > 0.99
    assert np.allclose(np.linalg.norm(sc.normals_world, axis=1), 1, atol=1e-5)
    # integer 0/1 grids are accepted
    assert np.allclose(model.predict((ex.solid.astype(np.uint8), frame)), prob)


def test_occupancy_normals_of_a_sphere_are_radial():
    c = (np.indices((R, R, R)).transpose(1, 2, 3, 0) + 0.5) - R / 2
    solid = np.linalg.norm(c, axis=-1) < 20
    n = occupancy_normals(solid)
    surf = surface_of(solid)
    radial = c[surf] / np.linalg.norm(c[surf], axis=1, keepdims=True)
    cos = np.sum(n[surf] * radial, axis=1)
    assert np.median(cos) > 0.99 and cos.min() > 0.9


def test_commands_refuse_bad_options(tmp_path, capsys):
    from contacthandover import cli

    assert cli.main(["train-contacts", "--out", str(tmp_path / "w.txt")]) == 2
    assert "must name a .pt" in capsys.readouterr().err
    assert cli.main(["train-contacts", "--epochs", "0", "--out", str(tmp_path / "w.pt")]) == 2
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    code = cli.main(
        [
            "predict-contacts",
            "--object",
            "mug",
            "--out",
            str(tmp_path / "o"),
            "--checkpoint",
            str(bad),
        ]
    )
    assert code == 2 and "corrupt" in capsys.readouterr().err
