"""Training the contact `VoxNet` on the per-participant `use` maps.

* **Data** (`ObjectExample`): per object its solid grid (mesh frame), surface voxel indices
  and every participant's labels on them (0 no contact, 1 contact, 2 ignore). Each time an
  object is drawn, one participant map is chosen at random (as ContactDB did).
* **Augmentation** (`augment`): a random rotation about the vertical axis (+-180 deg; the
  object only yaws on the table), after which the grid is re-framed around the rotated
  object with `voxelgrid.frame_cube`'s rule, exactly as perception frames its world-aligned
  grids; the solid is resampled by nearest neighbour and every surface voxel of the new grid
  takes the label of the nearest surface voxel of the source. Optionally TSDF-like defects
  (a one-voxel dilation or erosion, surface speckle, a jittered framing margin) so the model
  also sees grids that look like perception's fused ones.
* **Loss** (`contact_loss`): cross-entropy with class weights (1, 10), surface voxels only.
* **Loop** (`train`): AdamW with a cosine learning rate, deterministic per seed (per-epoch
  generators, deterministic torch kernels, fixed thread count), a state file after every
  epoch to resume from, and at the end the weights, a model card (JSON + Markdown) and the
  loss curve beside them.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import platform
import time
from collections.abc import Callable, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from scipy.ndimage import binary_dilation, binary_erosion
from scipy.spatial import cKDTree
from torch.nn import functional as F

from contacthandover.contacts.voxnet import (
    ARCH_NAME,
    ARCH_VERSION,
    DEFAULT_WIDTHS,
    VoxNet,
    input_channels,
    parameter_count,
    save_checkpoint,
)
from contacthandover.errors import CheckpointError, InputError
from contacthandover.voxelgrid import PAD_VOXELS, GridFrame, surface_of

log = logging.getLogger(__name__)

HELDOUT_OBJECTS = ("mug", "pan", "wine_glass")  # ContactDB's test objects
IGNORE = 2


# ---------------------------------------------------------------------------------------
# Data


@dataclass(frozen=True)
class ObjectExample:
    """One object's training data, mesh frame.

    ``solid`` (R, R, R) bool; ``frame`` `GridFrame` (mesh frame <- grid, metres);
    ``surface_ijk`` (S, 3) int surface voxel indices; ``labels`` (P, S) uint8 per participant
    (0/1/2); ``participants`` (P,) ids.
    """

    name: str
    solid: np.ndarray
    frame: GridFrame
    surface_ijk: np.ndarray
    labels: np.ndarray
    participants: np.ndarray
    contact_source: str = "synthetic"

    def label_grid(self, p: int) -> np.ndarray:
        """(R, R, R) uint8 labels of participant index ``p`` (2 off the surface)."""
        grid = np.full(self.solid.shape, IGNORE, np.uint8)
        i, j, k = self.surface_ijk.T
        grid[i, j, k] = self.labels[p]
        return grid


def example_from_maps(maps) -> ObjectExample:
    """`ObjectExample` from a `contacts.maps.ContactMaps` (labels kept on surface voxels)."""
    solid = np.asarray(maps.solid, bool)
    surface = surface_of(solid)
    ijk = np.argwhere(surface)
    labels = np.asarray(maps.labels)[:, ijk[:, 0], ijk[:, 1], ijk[:, 2]].astype(np.uint8)
    off = int(((np.asarray(maps.labels) != IGNORE) & ~surface).sum())
    if off:
        log.info("%s: %d labelled voxels off the surface ignored", maps.object_name, off)
    return ObjectExample(
        maps.object_name,
        solid,
        maps.frame,
        ijk.astype(np.int16),
        labels,
        np.asarray(maps.participants),
        str(maps.contact_source),
    )


def split_objects(split: str, available: Sequence[str]) -> tuple[list[str], list[str]]:
    """(training objects, held-out objects) of a split ("all" or "heldout")."""
    if split == "all":
        return list(available), []
    if split == "heldout":
        return [o for o in available if o not in HELDOUT_OBJECTS], [
            o for o in HELDOUT_OBJECTS if o in available
        ]
    raise InputError(f"unknown split {split!r}; choose 'all' or 'heldout'")


def contact_objects() -> list[str]:
    """Every object with `use` maps here: the benchmark objects (26; banana from YCB)."""
    from contacthandover import assets

    return list(assets.benchmark_objects())


def load_examples(
    objects: Sequence[str], contact_data: Path | None = None, progress: bool = True
) -> list[ObjectExample]:
    """`ObjectExample` of each object via `contacts.maps.load_object_maps` (cached there)."""
    from tqdm import tqdm

    from contacthandover.contacts.maps import load_object_maps

    out = []
    for name in tqdm(objects, desc="contact maps", disable=not progress, leave=False):
        out.append(example_from_maps(load_object_maps(name, contact_data=contact_data)))
    return out


def data_version(examples: Sequence[ObjectExample]) -> str:
    """sha256 (16 hex) over the objects' solids and labels: names the exact training data."""
    h = hashlib.sha256()
    for ex in sorted(examples, key=lambda e: e.name):
        h.update(ex.name.encode())
        h.update(np.packbits(ex.solid).tobytes())
        h.update(ex.labels.tobytes())
    return h.hexdigest()[:16]


# ---------------------------------------------------------------------------------------
# Augmentation


@dataclass(frozen=True)
class AugmentConfig:
    """Random yaw (+-``max_yaw_deg``) and, with probability ``p_tsdf``, TSDF-like defects:
    a one-voxel dilation (``p_dilate``) or erosion (``p_erode``) of the solid, speckle that
    flips ``speckle`` of the surface voxels, and a framing margin jittered by
    +-``margin_jitter_vox`` voxels."""

    rotate: bool = True
    max_yaw_deg: float = 180.0
    p_tsdf: float = 0.5
    p_dilate: float = 0.35
    p_erode: float = 0.2
    speckle: float = 0.05
    margin_jitter_vox: float = 1.0
    label_max_dist_vox: float = 2.0


NO_AUGMENT = AugmentConfig(rotate=False, p_tsdf=0.0)


def _rot_z(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotate_example(
    ex: ObjectExample,
    labels_surface: np.ndarray,
    yaw_rad: float,
    margin_vox: float = 0.0,
    with_labels: bool = True,
) -> tuple[np.ndarray, np.ndarray | None, GridFrame]:
    """Yaw the object by ``yaw_rad`` about the mesh frame's z axis and re-frame.

    Returns (solid (R, R, R) bool, labels (R, R, R) uint8 with 2 off the new surface, frame
    of the new grid in the *rotated* object frame (axes of the rotated frame, like
    perception's world-aligned grids)). The new cube is framed by the `frame_cube` rule
    around the rotated solid voxels (their centres +- half a voxel), the edge enlarged by
    ``margin_vox`` source voxels on each side; solid voxels are resampled by nearest
    neighbour; each new surface voxel takes the label of the nearest source surface voxel,
    2 when that lies more than ``label_max_dist_vox`` new voxels away.
    """
    R = _rot_z(yaw_rad)
    res = ex.solid.shape[0]
    src = ex.frame
    if not np.allclose(src.T_frame_grid[:3, :3], np.eye(3)):
        raise InputError("rotate_example needs a grid axis-aligned with the object frame")
    vs = src.voxel_size_m
    # The rotation is about z, so the footprint (xy) and the z range frame the new cube.
    foot = np.argwhere(ex.solid.any(axis=2))
    ks = np.flatnonzero(ex.solid.any(axis=(0, 1)))
    foot_xy = ((foot + 0.5) * vs + src.T_frame_grid[:2, 3]) @ R[:2, :2].T
    z = (ks[[0, -1]] + 0.5) * vs + src.T_frame_grid[2, 3]
    half = (0.5 + margin_vox) * vs
    lo = np.array([*foot_xy.min(axis=0), z[0]]) - half
    hi = np.array([*foot_xy.max(axis=0), z[1]]) + half
    edge = float(np.max(hi - lo)) * res / (res - 2 * PAD_VOXELS)
    T = np.eye(4)
    T[:3, 3] = 0.5 * (lo + hi) - 0.5 * edge
    frame = GridFrame(T, edge / res, res)
    # Nearest-neighbour resampling, separable: source (i, j) depends on the new (i, j) only
    # (rotated frame -> mesh frame is R^T), source k on the new k only.
    axis = (np.arange(res) + 0.5) * frame.voxel_size_m
    qx, qy = np.meshgrid(axis + T[0, 3], axis + T[1, 3], indexing="ij")
    px = R[0, 0] * qx + R[1, 0] * qy
    py = R[0, 1] * qx + R[1, 1] * qy
    si = np.floor((px - src.T_frame_grid[0, 3]) / vs).astype(np.int64)
    sj = np.floor((py - src.T_frame_grid[1, 3]) / vs).astype(np.int64)
    sk = np.floor((axis + T[2, 3] - src.T_frame_grid[2, 3]) / vs).astype(np.int64)
    ok_ij = (si >= 0) & (si < res) & (sj >= 0) & (sj < res)
    ok_k = (sk >= 0) & (sk < res)
    gathered = ex.solid[
        np.clip(si, 0, res - 1)[:, :, None],
        np.clip(sj, 0, res - 1)[:, :, None],
        np.clip(sk, 0, res - 1)[None, None, :],
    ]
    solid = gathered & ok_ij[:, :, None] & ok_k[None, None, :]
    labels = transfer_labels(ex, labels_surface, R, solid, frame) if with_labels else None
    return solid, labels, frame


def transfer_labels(
    ex: ObjectExample,
    labels_surface: np.ndarray,
    R: np.ndarray,
    solid: np.ndarray,
    frame: GridFrame,
    max_dist_vox: float = 2.0,
) -> np.ndarray:
    """(R, R, R) uint8: each surface voxel of ``solid`` (on ``frame``, rotated object frame)
    gets the label of the nearest source surface voxel (source points rotated by ``R``);
    2 elsewhere or when the nearest is farther than ``max_dist_vox`` voxels."""
    out = np.full(solid.shape, IGNORE, np.uint8)
    ijk = np.argwhere(surface_of(solid))
    if len(ijk) == 0 or len(ex.surface_ijk) == 0:
        return out
    src_pts = ex.frame.indices_to_points(ex.surface_ijk) @ R.T
    dist, idx = cKDTree(src_pts).query(frame.indices_to_points(ijk))
    lab = labels_surface[idx].copy()
    lab[dist > max_dist_vox * frame.voxel_size_m] = IGNORE
    out[ijk[:, 0], ijk[:, 1], ijk[:, 2]] = lab
    return out


def tsdf_defects(solid: np.ndarray, rng: np.random.Generator, cfg: AugmentConfig) -> np.ndarray:
    """A copy of ``solid`` with TSDF-like defects: maybe one-voxel dilation or erosion
    (erosion skipped where it would remove more than half the solid: thin parts), then
    speckle on the surface (removing some surface voxels, adding some outside neighbours)."""
    out = solid.copy()
    u = rng.random()
    if u < cfg.p_dilate:
        out = binary_dilation(out)
    elif u < cfg.p_dilate + cfg.p_erode:
        eroded = binary_erosion(out)
        if eroded.sum() > 0.5 * out.sum():
            out = eroded
    if cfg.speckle > 0:
        surf = surface_of(out)
        shell = binary_dilation(out) & ~out
        out &= ~(surf & (rng.random(out.shape) < cfg.speckle))
        out |= shell & (rng.random(out.shape) < cfg.speckle)
    if not out.any():
        return solid.copy()
    return out


def augment(
    ex: ObjectExample, p: int, rng: np.random.Generator, cfg: AugmentConfig = AugmentConfig()
) -> tuple[np.ndarray, np.ndarray, float]:
    """One training sample of participant index ``p``: (solid (R, R, R) bool, labels (R, R, R)
    uint8, voxel size m), randomly yawed and maybe given TSDF-like defects."""
    yaw = math.radians(rng.uniform(-cfg.max_yaw_deg, cfg.max_yaw_deg)) if cfg.rotate else 0.0
    tsdf = rng.random() < cfg.p_tsdf
    margin = rng.uniform(-cfg.margin_jitter_vox, cfg.margin_jitter_vox) if tsdf else 0.0
    if not cfg.rotate and not tsdf:
        return ex.solid, ex.label_grid(p), ex.frame.voxel_size_m
    solid, labels, frame = rotate_example(ex, ex.labels[p], yaw, margin, with_labels=not tsdf)
    if tsdf:
        solid = tsdf_defects(solid, rng, cfg)
        labels = transfer_labels(
            ex, ex.labels[p], _rot_z(yaw), solid, frame, cfg.label_max_dist_vox
        )
    return solid, labels, frame.voxel_size_m


def make_batch(
    examples: Sequence[ObjectExample],
    rng: np.random.Generator,
    cfg: AugmentConfig = AugmentConfig(),
) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, 5, R, R, R) float32 inputs and (B, R, R, R) int64 labels (one random participant
    map per object)."""
    xs, ys = [], []
    for ex in examples:
        p = int(rng.integers(len(ex.participants)))
        solid, labels, size = augment(ex, p, rng, cfg)
        xs.append(input_channels(solid, size))
        ys.append(labels.astype(np.int64))
    return torch.from_numpy(np.stack(xs)), torch.from_numpy(np.stack(ys))


# ---------------------------------------------------------------------------------------
# Loss


def contact_loss(
    logits: torch.Tensor,
    labels: torch.Tensor,
    surface: torch.Tensor | None = None,
    class_weights: Sequence[float] = (1.0, 10.0),
) -> torch.Tensor:
    """Weighted cross-entropy over surface voxels only.

    ``logits`` (B, 2, R, R, R); ``labels`` (B, R, R, R) int in {0, 1, 2}; ``surface`` (B, R,
    R, R) bool (voxels outside it are ignored whatever their label; None: labels alone say,
    2 = ignore). Mean weighted by class weight, as `torch.nn.functional.cross_entropy`.
    """
    target = labels.long()
    if surface is not None:
        target = torch.where(surface.bool(), target, torch.full_like(target, IGNORE))
    if not (target != IGNORE).any():
        return logits.sum() * 0.0
    weight = torch.as_tensor(class_weights, dtype=logits.dtype)
    return F.cross_entropy(logits, target, weight=weight, ignore_index=IGNORE)


# ---------------------------------------------------------------------------------------
# Metrics


def majority_labels(labels: np.ndarray) -> np.ndarray:
    """(S,) uint8 majority vote over (P, S) participant labels: 1 where more participants
    who observed the voxel marked contact than not, 2 where nobody observed it."""
    labels = np.asarray(labels)
    n1 = (labels == 1).sum(axis=0)
    n0 = (labels == 0).sum(axis=0)
    out = (n1 > n0).astype(np.uint8)
    out[(n0 + n1) == 0] = IGNORE
    return out


def f1_score(pred: np.ndarray, target: np.ndarray) -> float:
    """F1 of the positive class over voxels where ``target`` is 0/1 (``pred`` bool)."""
    keep = target != IGNORE
    p, t = np.asarray(pred, bool)[keep], target[keep] == 1
    tp = float(np.sum(p & t))
    denom = float(np.sum(p) + np.sum(t))
    return 2.0 * tp / denom if denom > 0 else 1.0


def best_participant_error(pred: np.ndarray, labels: np.ndarray) -> tuple[float, int]:
    """(share of misclassified observed surface voxels for the best-matching participant
    map, its index) for (S,) bool ``pred`` and (P, S) ``labels``."""
    labels = np.asarray(labels)
    obs = labels != IGNORE
    wrong = (labels == 1) != np.asarray(pred, bool)[None]
    err = (wrong & obs).sum(axis=1) / np.maximum(obs.sum(axis=1), 1)
    i = int(np.argmin(err))
    return float(err[i]), i


def surface_metrics(pred: np.ndarray, labels: np.ndarray) -> dict[str, float]:
    """ContactDB error (best participant) and majority-vote F1 for (S,) bool predictions."""
    err, _ = best_participant_error(pred, labels)
    return {
        "error_best": err,
        "f1_majority": f1_score(pred, majority_labels(labels)),
        "pred_contact_share": float(np.mean(pred)),
    }


def surface_probabilities(net: VoxNet, examples: Sequence[ObjectExample]) -> list[np.ndarray]:
    """(S,) contact probability at each example's surface voxels (unrotated solid input)."""
    net.eval()
    out = []
    with torch.no_grad():
        for ex in examples:
            x = torch.from_numpy(input_channels(ex.solid, ex.frame.voxel_size_m)[None])
            prob = torch.softmax(net(x), 1)[0, 1].numpy()
            i, j, k = ex.surface_ijk.T.astype(np.int64)
            out.append(prob[i, j, k])
    return out


def evaluate_examples(
    net: VoxNet,
    examples: Sequence[ObjectExample],
    threshold: float = 0.5,
    probs: Sequence[np.ndarray] | None = None,
) -> dict[str, dict[str, float]]:
    """Per-object `surface_metrics` of the net on the (unrotated) solid voxelizations."""
    probs = surface_probabilities(net, examples) if probs is None else probs
    return {
        ex.name: surface_metrics(p >= threshold, ex.labels)
        for ex, p in zip(examples, probs, strict=True)
    }


THRESHOLDS = tuple(np.round(np.arange(0.3, 0.96, 0.05), 2))


def calibrate_threshold(examples: Sequence[ObjectExample], probs: Sequence[np.ndarray]) -> float:
    """The probability threshold (of `THRESHOLDS`) with the best mean majority-vote F1 on
    ``examples`` (the class weights push probabilities up, so 0.5 over-predicts contact)."""
    best, best_f1 = 0.5, -1.0
    for t in THRESHOLDS:
        f1 = np.mean(
            [
                f1_score(p >= t, majority_labels(ex.labels))
                for ex, p in zip(examples, probs, strict=True)
            ]
        )
        if f1 > best_f1 + 1e-9:
            best, best_f1 = float(t), float(f1)
    return best


# ---------------------------------------------------------------------------------------
# Training loop


@dataclass(frozen=True)
class TrainConfig:
    """Training settings; an epoch draws every training object once (batches of
    ``batch_size``, one random participant map each)."""

    split: str = "all"
    epochs: int = 60
    batch_size: int = 2
    lr: float = 3e-3
    min_lr: float = 1e-4
    weight_decay: float = 1e-4
    warmup_steps: int = 20
    class_weights: tuple[float, float] = (1.0, 10.0)
    widths: tuple[int, int, int, int] = DEFAULT_WIDTHS
    seed: int = 0
    threads: int = 1
    augment: AugmentConfig = field(default_factory=AugmentConfig)


def lr_at(step: int, total: int, cfg: TrainConfig) -> float:
    """Linear warm-up then cosine decay from ``lr`` to ``min_lr``."""
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    t = (step - cfg.warmup_steps) / max(1, total - cfg.warmup_steps)
    return cfg.min_lr + 0.5 * (cfg.lr - cfg.min_lr) * (1 + math.cos(math.pi * min(1.0, t)))


def state_path(out: Path) -> Path:
    """The resumable training state written beside the weights file ``out``."""
    return Path(out).with_name(Path(out).name + ".state")


def _config_json(cfg: TrainConfig) -> dict:
    d = asdict(cfg)
    d["class_weights"] = list(cfg.class_weights)
    d["widths"] = list(cfg.widths)
    return d


@contextmanager
def deterministic_torch(threads: int):
    """Fixed thread count and deterministic kernels inside, the previous settings after."""
    old = (
        torch.get_num_threads(),
        torch.are_deterministic_algorithms_enabled(),
        torch.is_deterministic_algorithms_warn_only_enabled(),
    )
    torch.set_num_threads(threads)
    torch.use_deterministic_algorithms(True, warn_only=True)
    try:
        yield
    finally:
        torch.set_num_threads(old[0])
        torch.use_deterministic_algorithms(old[1], warn_only=old[2])


@dataclass
class TrainResult:
    net: VoxNet
    history: list[dict]
    card: dict
    weights_path: Path | None


def train(
    examples: Sequence[ObjectExample],
    cfg: TrainConfig,
    out: Path | None = None,
    resume: bool = False,
    eval_examples: Sequence[ObjectExample] = (),
    progress: bool = True,
    extra_card: dict | None = None,
    on_epoch: Callable[[int, dict], None] | None = None,
) -> TrainResult:
    """Train a `VoxNet` on ``examples``; with ``out`` write the state after every epoch
    (``out.state``) and, at the end, the weights (``out``), the model card (``.json`` and
    ``.md``) and the loss curve (``_loss.png``). ``resume`` continues from ``out.state``.
    Deterministic per ``cfg.seed`` (and thread count), whether resumed or not."""
    with deterministic_torch(cfg.threads):
        return _train(examples, cfg, out, resume, eval_examples, progress, extra_card, on_epoch)


def _train(examples, cfg, out, resume, eval_examples, progress, extra_card, on_epoch):
    from tqdm import tqdm

    if not examples:
        raise InputError("no training objects; check the split and the contact maps")
    torch.manual_seed(cfg.seed)
    net = VoxNet(cfg.widths)
    opt = torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    steps_per_epoch = math.ceil(len(examples) / cfg.batch_size)
    total = steps_per_epoch * cfg.epochs
    history: list[dict] = []
    start_epoch, wall_before = 0, 0.0
    if resume and out is not None and state_path(out).is_file():
        start_epoch, history, wall_before, planned = _load_state(state_path(out), net, opt, cfg)
        log.info("resuming from %s at epoch %d", state_path(out), start_epoch)
        if planned != cfg.epochs:
            # allowed (e.g. to finish sooner on a busy machine) but recorded: the learning
            # rate schedule then differs from an uninterrupted run of cfg.epochs
            log.warning("resuming a run planned for %d epochs with %d", planned, cfg.epochs)
            extra_card = {
                **(extra_card or {}),
                "resumed_with_changed_epochs": {
                    "planned": planned,
                    "at_epoch": start_epoch,
                    "now": cfg.epochs,
                },
            }
    t_start = time.perf_counter()
    bar = tqdm(
        range(start_epoch, cfg.epochs),
        desc=f"train {cfg.split}",
        disable=not progress,
        initial=start_epoch,
        total=cfg.epochs,
    )
    for epoch in bar:
        rng = np.random.default_rng([cfg.seed, epoch])
        torch.manual_seed(cfg.seed * 100003 + epoch)
        order = rng.permutation(len(examples))
        net.train()
        losses = []
        t_epoch = time.perf_counter()
        for b in range(steps_per_epoch):
            step = epoch * steps_per_epoch + b
            for g in opt.param_groups:
                g["lr"] = lr_at(step, total, cfg)
            batch = [examples[i] for i in order[b * cfg.batch_size : (b + 1) * cfg.batch_size]]
            x, y = make_batch(batch, rng, cfg.augment)
            loss = contact_loss(net(x), y, class_weights=cfg.class_weights)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            losses.append(float(loss.detach()))
        row = {
            "epoch": epoch + 1,
            "loss": float(np.mean(losses)),
            "lr": lr_at((epoch + 1) * steps_per_epoch - 1, total, cfg),
            "seconds": time.perf_counter() - t_epoch,
        }
        history.append(row)
        bar.set_postfix(loss=f"{row['loss']:.3f}")
        wall = wall_before + time.perf_counter() - t_start
        if out is not None:
            _save_state(state_path(out), net, opt, cfg, epoch + 1, history, wall)
        if on_epoch is not None:
            on_epoch(epoch + 1, row)
    wall = wall_before + time.perf_counter() - t_start
    card = _model_card(net, cfg, examples, eval_examples, history, wall, extra_card or {})
    if out is not None:
        write_outputs(Path(out), net, card)
    return TrainResult(net, history, card, Path(out) if out is not None else None)


def _save_state(path: Path, net, opt, cfg: TrainConfig, epoch: int, history, wall) -> None:
    payload = {
        "arch": {"name": ARCH_NAME, "version": ARCH_VERSION, "widths": list(cfg.widths)},
        "config": json.dumps(_config_json(cfg), sort_keys=True),
        "epoch": epoch,
        "history": json.dumps(history),
        "wall_s": float(wall),
        "model": net.state_dict(),
        "optimizer": opt.state_dict(),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)


def _load_state(path: Path, net, opt, cfg: TrainConfig) -> tuple[int, list[dict], float, int]:
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
        saved_cfg = json.loads(payload["config"])
    except Exception as exc:  # noqa: BLE001 - any unreadable state is the same problem
        raise CheckpointError(
            f"cannot resume from {path} ({type(exc).__name__}); delete it to start afresh"
        ) from exc
    mine = json.loads(json.dumps(_config_json(cfg), sort_keys=True))
    diff = sorted(k for k in mine if k != "epochs" and saved_cfg.get(k) != mine[k])
    if diff:
        raise CheckpointError(
            f"cannot resume from {path}: it was trained with other settings ({', '.join(diff)});"
            " use the same options or delete it"
        )
    try:
        net.load_state_dict(payload["model"])
        opt.load_state_dict(payload["optimizer"])
    except (KeyError, RuntimeError, ValueError) as exc:
        raise CheckpointError(f"cannot resume from {path}: {str(exc)[:120]}") from exc
    return (
        int(payload["epoch"]),
        json.loads(payload["history"]),
        float(payload["wall_s"]),
        int(saved_cfg["epochs"]),
    )


def _model_card(net, cfg, examples, eval_examples, history, wall, extra) -> dict:
    train_probs = surface_probabilities(net, examples)
    held_probs = surface_probabilities(net, eval_examples) if eval_examples else []
    threshold = calibrate_threshold(examples, train_probs)

    def mean(d: dict, key: str) -> float | None:
        return float(np.mean([v[key] for v in d.values()])) if d else None

    metrics: dict = {"threshold_calibrated": threshold}
    for t_name, t in (("t050", 0.5), ("calibrated", threshold)):
        tr = evaluate_examples(net, examples, t, train_probs)
        he = evaluate_examples(net, eval_examples, t, held_probs) if eval_examples else {}
        metrics[t_name] = {
            "threshold": t,
            "train_mean_error_best": mean(tr, "error_best"),
            "train_mean_f1_majority": mean(tr, "f1_majority"),
            "heldout_mean_error_best": mean(he, "error_best"),
            "heldout_mean_f1_majority": mean(he, "f1_majority"),
            "per_object": {**tr, **he},
        }
    sources = sorted({ex.contact_source for ex in examples})
    return {
        "model": f"{ARCH_NAME} v{ARCH_VERSION}",
        "widths": list(cfg.widths),
        "parameters": parameter_count(net),
        "split": cfg.split,
        "train_objects": [ex.name for ex in examples],
        "heldout_objects": [ex.name for ex in eval_examples],
        "contact_source": sources[0] if len(sources) == 1 else sources,
        "data_version": data_version(list(examples) + list(eval_examples)),
        "epochs": cfg.epochs,
        "seed": cfg.seed,
        "config": _config_json(cfg),
        "wall_time_s": round(float(wall), 1),
        "torch": torch.__version__,
        "threads": cfg.threads,
        "machine": platform.processor() or platform.machine(),
        "final_loss": history[-1]["loss"] if history else None,
        "loss_curve": [round(h["loss"], 5) for h in history],
        "threshold": threshold,
        "metrics": metrics,
        **extra,
    }


def write_outputs(out: Path, net: VoxNet, card: dict) -> None:
    """Weights (``out``), ``.json``/``.md`` model card and ``_loss.png`` beside them."""
    save_checkpoint(out, net, card)
    out.with_suffix(".json").write_text(json.dumps(card, indent=1, sort_keys=True) + "\n")
    out.with_suffix(".md").write_text(card_markdown(card))
    plot_loss(card["loss_curve"], out.with_name(out.stem + "_loss.png"), card["split"])


def card_markdown(card: dict) -> str:
    m = card["metrics"]

    def f(v):
        return "-" if v is None else f"{v:.3f}"

    lines = [
        f"# Contact model `{card['split']}`",
        "",
        f"- model: {card['model']}, widths {card['widths']}, {card['parameters']:,} parameters",
        f"- data: contact source `{card['contact_source']}`, data version `{card['data_version']}`",
        f"- training objects ({len(card['train_objects'])}): {', '.join(card['train_objects'])}",
        f"- held out: {', '.join(card['heldout_objects']) or 'none'}",
        f"- epochs {card['epochs']}, batch {card['config']['batch_size']}, seed {card['seed']}, "
        f"{card['threads']} thread(s), torch {card['torch']}",
        f"- wall time: {card['wall_time_s'] / 60:.1f} min; final loss {f(card['final_loss'])}",
        "",
        "Surface voxels, unrotated mesh voxelizations; error = share of misclassified",
        "observed surface voxels for the best-matching participant map (ContactDB's metric),",
        "F1 = contact voxels against the majority-vote map.",
        "",
        "| objects | threshold | error, best participant | F1 vs majority |",
        "|---|---|---|---|",
    ]
    for key in ("t050", "calibrated"):
        mm = m[key]
        for part in ("train", "heldout"):
            lines.append(
                f"| {'training' if part == 'train' else 'held out'} | {mm['threshold']:.2f} | "
                f"{f(mm[part + '_mean_error_best'])} | {f(mm[part + '_mean_f1_majority'])} |"
            )
    lines += [
        "",
        f"Threshold {card['threshold']:.2f} chosen for the best mean F1 on the training objects.",
        "",
        "Re-create: `contacthandover train-contacts --split "
        f"{card['split']} --epochs {card['epochs']} --seed {card['seed']} --widths "
        f"{' '.join(map(str, card['widths']))} --batch-size {card['config']['batch_size']} "
        f"--threads {card['threads']} --out PATH`",
        "",
    ]
    return "\n".join(lines)


def plot_loss(losses: Sequence[float], path: Path, title: str = "") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4.5, 3), dpi=90)
    ax.plot(np.arange(1, len(losses) + 1), losses, lw=1.5)
    ax.set_xlabel("epoch")
    ax.set_ylabel("weighted CE (surface voxels)")
    ax.set_title(f"contact model {title}".strip())
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
