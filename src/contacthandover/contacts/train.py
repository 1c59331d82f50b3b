"""Training the contact `VoxNet`.

Two recipes share the loop (`TrainConfig`):

* **fused + soft** (default, since issue 16): inputs are perception's own TSDF-fused grids of
  the training objects resting at many table poses (``scripts/cache_fused_grids.py`` renders
  them once into a cache; `contacts.fused`), turned by random quarter turns about the
  vertical and mirrored (exact symmetries of a z-up, world-aligned grid); the target at each
  fused surface voxel is the *share* of participants who marked its nearest ground-truth
  voxel (soft labels), the loss a binary cross-entropy with class weights (1, 1), so the
  predicted probability estimates that share and 0.5 is where the majority vote flips. The
  threshold is then calibrated on F1 against the majority map on poses held out of training
  (``val_seeds``).
* **mesh + participant** (the paper's VoxNet recipe, ``inputs="mesh"``,
  ``target="participant"``, ``class_weights=(1, 10)``): mesh voxelizations with a random yaw
  and TSDF-like defects (`contacts.augment`), one random participant map per draw, weighted
  cross-entropy. Kept as the baseline; ``docs/contacts/experiments.md`` shows why it
  over-predicts (its optimum marks every voxel touched by more than ~29 % of participants).

The loop: AdamW with a cosine learning rate, deterministic per seed (per-epoch generators,
deterministic torch kernels, fixed thread count), a state file after every epoch to resume
from, and at the end the weights, a model card (`contacts.model_card`) and the loss curve.
"""

from __future__ import annotations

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
from torch.nn import functional as F

from contacthandover.contacts.augment import AugmentConfig, make_batch
from contacthandover.contacts.examples import IGNORE, ObjectExample, data_version
from contacthandover.contacts.fused import (
    FusedExample,
    fused_example,
    load_fused,
    target_grids,
)
from contacthandover.contacts.model_card import write_outputs
from contacthandover.contacts.quality import (
    calibrate_threshold,
    evaluate_examples,
    f1_score,
    surface_metrics,
    surface_probabilities,
)
from contacthandover.contacts.voxnet import (
    ARCH_NAME,
    ARCH_VERSION,
    DEFAULT_WIDTHS,
    ContactModel,
    VoxNet,
    input_channels,
    parameter_count,
)
from contacthandover.errors import CheckpointError, InputError
from contacthandover.voxelgrid import rot_flip

log = logging.getLogger(__name__)

INPUTS = ("fused", "mesh")
TARGETS = ("soft", "participant")

# ---------------------------------------------------------------------------------------
# Loss


def contact_loss(
    logits: torch.Tensor,
    labels: torch.Tensor,
    surface: torch.Tensor | None = None,
    class_weights: Sequence[float] = (1.0, 10.0),
) -> torch.Tensor:
    """Weighted cross-entropy over surface voxels only (hard participant labels).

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


LOSS_NORMS = ("voxel", "object")


def soft_contact_loss(
    logits: torch.Tensor,
    soft: torch.Tensor,
    mask: torch.Tensor,
    class_weights: Sequence[float] = (1.0, 1.0),
    norm: str = "voxel",
) -> torch.Tensor:
    """Binary cross-entropy against soft targets on the masked voxels.

    ``logits`` (B, 2, R, R, R); ``soft`` (B, R, R, R) float in [0, 1] (share of participants
    marking contact); ``mask`` (B, R, R, R) bool. Each voxel's terms are weighted
    ``w1 * q`` and ``w0 * (1 - q)``. ``norm="voxel"``: the sum is divided by the summed
    weights (objects with many surface voxels weigh more); ``"object"``: each item's weighted
    mean, then the mean over the items that have masked voxels (every object weighs the
    same). With weights (1, 1) the minimiser is p = q either way.
    """
    if norm not in LOSS_NORMS:
        raise InputError(f"unknown loss norm {norm!r}; choose one of {', '.join(LOSS_NORMS)}")
    m = mask.bool()
    if not m.any():
        return logits.sum() * 0.0
    z = logits[:, 1] - logits[:, 0]
    q = soft.to(z.dtype)
    w0, w1 = (float(w) for w in class_weights)
    mf = m.to(z.dtype)
    pos = w1 * q * mf
    neg = w0 * (1.0 - q) * mf
    loss = pos * F.softplus(-z) + neg * F.softplus(z)
    if norm == "voxel":
        return loss.sum() / (pos + neg).sum().clamp_min(1e-8)
    per = loss.flatten(1).sum(1) / (pos + neg).flatten(1).sum(1).clamp_min(1e-8)
    has = m.flatten(1).any(1)
    return per[has].mean()


# ---------------------------------------------------------------------------------------
# Fused-grid batches


def fused_examples_for(
    examples: Sequence[ObjectExample], root: Path, seeds: Sequence[int], max_dist_vox: float
) -> list[list[FusedExample]]:
    """Per object of ``examples``, its `FusedExample` at each of ``seeds`` from the cache."""
    out = []
    for ex in examples:
        out.append([fused_example(ex, fg, max_dist_vox) for fg in load_fused(root, ex.name, seeds)])
    return out


def fused_batch(
    items: Sequence[FusedExample], rng: np.random.Generator, flip: bool = True
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(B, 5, R, R, R) inputs, (B, R, R, R) soft targets and masks, each item turned by a
    random quarter turn about z and (``flip``) mirrored with probability 0.5."""
    xs, ts, ms = [], [], []
    for fx in items:
        k = int(rng.integers(4))
        fl = bool(flip and rng.random() < 0.5)
        t, m = target_grids(fx)
        xs.append(input_channels(rot_flip(fx.occupancy, k, fl), fx.voxel_size_m))
        ts.append(rot_flip(t, k, fl))
        ms.append(rot_flip(m, k, fl))
    return (
        torch.from_numpy(np.stack(xs)),
        torch.from_numpy(np.stack(ts)),
        torch.from_numpy(np.stack(ms)),
    )


def fused_participant_batch(
    items: Sequence[FusedExample], rng: np.random.Generator, flip: bool = True
) -> tuple[torch.Tensor, torch.Tensor]:
    """As `fused_batch`, with one random participant's hard labels (2 = ignore) as target."""
    xs, ys = [], []
    for fx in items:
        k = int(rng.integers(4))
        fl = bool(flip and rng.random() < 0.5)
        p = int(rng.integers(len(fx.labels)))
        y = np.full(fx.occupancy.shape, IGNORE, np.int64)
        i, j, kk = fx.surface_ijk.T
        y[i, j, kk] = fx.labels[p]
        xs.append(input_channels(rot_flip(fx.occupancy, k, fl), fx.voxel_size_m))
        ys.append(rot_flip(y, k, fl))
    return torch.from_numpy(np.stack(xs)), torch.from_numpy(np.stack(ys))


def fused_probabilities(model: ContactModel, items: Sequence[FusedExample]) -> list[np.ndarray]:
    """(M,) predicted contact probability at each item's fused surface voxels."""
    out = []
    for fx in items:
        prob = model.predict_batch(fx.occupancy[None], np.array([fx.voxel_size_m]))[0]
        i, j, k = fx.surface_ijk.T
        out.append(prob[i, j, k])
    return out


def fused_metrics(items: Sequence[FusedExample], probs, threshold: float) -> dict[str, dict]:
    """Per item (``object@seed``): `surface_metrics` on the fused surface voxels."""
    return {
        f"{fx.name}@{fx.seed}": surface_metrics(p >= threshold, fx.labels)
        for fx, p in zip(items, probs, strict=True)
    }


FUSED_THRESHOLDS = tuple(np.round(np.arange(0.05, 0.951, 0.025), 3))


def calibrate_fused_threshold(items: Sequence[FusedExample], probs) -> float:
    """The threshold of `FUSED_THRESHOLDS` (0.05-0.95 in steps of 0.025) with the best mean
    majority-vote F1 over ``items``."""
    best, best_f1 = 0.5, -1.0
    for t in FUSED_THRESHOLDS:
        f1 = float(
            np.mean([f1_score(p >= t, fx.majority) for fx, p in zip(items, probs, strict=True)])
        )
        if f1 > best_f1 + 1e-9:
            best, best_f1 = float(t), f1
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
    class_weights: tuple[float, float] = (1.0, 1.0)
    widths: tuple[int, int, int, int] = DEFAULT_WIDTHS
    seed: int = 0
    threads: int = 1
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    inputs: str = "fused"
    target: str = "soft"
    train_seeds: tuple[int, ...] = tuple(range(1000, 1010))
    val_seeds: tuple[int, ...] = (1010, 1011)
    flip: bool = True
    label_max_dist_vox: float = 2.0
    tta_views: int = 4
    loss_norm: str = "object"

    def __post_init__(self) -> None:
        if self.inputs not in INPUTS:
            raise InputError(f"unknown inputs {self.inputs!r}; choose one of {', '.join(INPUTS)}")
        if self.target not in TARGETS:
            raise InputError(f"unknown target {self.target!r}; choose one of {', '.join(TARGETS)}")
        if self.inputs == "mesh" and self.target == "soft":
            raise InputError("target 'soft' needs inputs 'fused'; use --target participant")
        if self.loss_norm not in LOSS_NORMS:
            raise InputError(
                f"unknown loss norm {self.loss_norm!r}; choose one of {', '.join(LOSS_NORMS)}"
            )
        if self.tta_views not in (1, 2, 4, 8):
            raise InputError(f"tta_views must be 1, 2, 4 or 8, got {self.tta_views}")
        if set(self.train_seeds) & set(self.val_seeds):
            raise InputError("train_seeds and val_seeds overlap; keep validation poses apart")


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
    d["train_seeds"] = list(cfg.train_seeds)
    d["val_seeds"] = list(cfg.val_seeds)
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
    fused_root: Path | None = None,
) -> TrainResult:
    """Train a `VoxNet` on ``examples``; with ``out`` write the state after every epoch
    (``out.state``) and, at the end, the weights (``out``), the model card (``.json`` and
    ``.md``) and the loss curve (``_loss.png``). ``resume`` continues from ``out.state``.
    ``fused_root``: the cache of fused grids (`contacts.fused.default_cache_dir()` when
    None) for ``cfg.inputs == "fused"``. Deterministic per ``cfg.seed`` (and thread count),
    whether resumed or not."""
    from contacthandover.contacts.fused import default_cache_dir

    root = default_cache_dir() if fused_root is None else Path(fused_root)
    with deterministic_torch(cfg.threads):
        return _train(
            examples, cfg, out, resume, eval_examples, progress, extra_card, on_epoch, root
        )


@dataclass(frozen=True)
class _TrainRun:
    """What every epoch of one training run shares: the net and its optimiser, the
    settings, the training objects, their fused examples per object (None for mesh
    inputs), the optimiser steps per epoch and in the whole run (for the schedule)."""

    net: VoxNet
    opt: torch.optim.Optimizer
    cfg: TrainConfig
    examples: Sequence[ObjectExample]
    fused: list[list[FusedExample]] | None
    steps_per_epoch: int
    total: int


def _resume_state(
    path: Path,
    net: VoxNet,
    opt: torch.optim.Optimizer,
    cfg: TrainConfig,
    extra_card: dict | None,
) -> tuple[int, list[dict], float, dict | None]:
    """Load the state file ``path`` into ``net`` and ``opt``. Returns (the epoch to start
    at, the loss history so far, the wall time spent so far (s), ``extra_card`` with a
    record added when the run was planned for another number of epochs)."""
    start_epoch, history, wall_before, planned = _load_state(path, net, opt, cfg)
    log.info("resuming from %s at epoch %d", path, start_epoch)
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
    return start_epoch, history, wall_before, extra_card


def _batch_loss(run: _TrainRun, idx: np.ndarray, rng: np.random.Generator) -> torch.Tensor:
    """The loss of the batch of training objects ``idx`` (indices into ``run.examples``),
    drawn with ``rng`` (augmentation, or one fused pose per object, turns and mirrors)."""
    cfg, net, fused = run.cfg, run.net, run.fused
    if fused is None:
        x, y = make_batch([run.examples[i] for i in idx], rng, cfg.augment)
        return contact_loss(net(x), y, class_weights=cfg.class_weights)
    items = [fused[i][int(rng.integers(len(fused[i])))] for i in idx]
    if cfg.target == "soft":
        x, t, m = fused_batch(items, rng, cfg.flip)
        return soft_contact_loss(net(x), t, m, cfg.class_weights, cfg.loss_norm)
    x, y = fused_participant_batch(items, rng, cfg.flip)
    return contact_loss(net(x), y, class_weights=cfg.class_weights)


def _train_epoch(run: _TrainRun, epoch: int) -> dict:
    """One epoch (0-based ``epoch``): every training object once, in an order drawn from
    the epoch's generator, the learning rate set per step. Returns its history row (epoch
    1-based, mean loss, the last step's learning rate, seconds)."""
    cfg, net, opt = run.cfg, run.net, run.opt
    rng = np.random.default_rng([cfg.seed, epoch])
    torch.manual_seed(cfg.seed * 100003 + epoch)
    order = rng.permutation(len(run.examples))
    net.train()
    losses = []
    t_epoch = time.perf_counter()
    for b in range(run.steps_per_epoch):
        step = epoch * run.steps_per_epoch + b
        for g in opt.param_groups:
            g["lr"] = lr_at(step, run.total, cfg)
        idx = order[b * cfg.batch_size : (b + 1) * cfg.batch_size]
        loss = _batch_loss(run, idx, rng)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    return {
        "epoch": epoch + 1,
        "loss": float(np.mean(losses)),
        "lr": lr_at((epoch + 1) * run.steps_per_epoch - 1, run.total, cfg),
        "seconds": time.perf_counter() - t_epoch,
    }


def _train(examples, cfg, out, resume, eval_examples, progress, extra_card, on_epoch, root):
    from tqdm import tqdm

    if not examples:
        raise InputError("no training objects; check the split and the contact maps")
    fused = None
    if cfg.inputs == "fused":
        fused = fused_examples_for(examples, root, cfg.train_seeds, cfg.label_max_dist_vox)
    torch.manual_seed(cfg.seed)
    net = VoxNet(cfg.widths)
    opt = torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    steps_per_epoch = math.ceil(len(examples) / cfg.batch_size)
    total = steps_per_epoch * cfg.epochs
    run = _TrainRun(net, opt, cfg, examples, fused, steps_per_epoch, total)
    history: list[dict] = []
    start_epoch, wall_before = 0, 0.0
    if resume and out is not None and state_path(out).is_file():
        start_epoch, history, wall_before, extra_card = _resume_state(
            state_path(out), net, opt, cfg, extra_card
        )
    t_start = time.perf_counter()
    bar = tqdm(
        range(start_epoch, cfg.epochs),
        desc=f"train {cfg.split}",
        disable=not progress,
        initial=start_epoch,
        total=cfg.epochs,
    )
    for epoch in bar:
        row = _train_epoch(run, epoch)
        history.append(row)
        bar.set_postfix(loss=f"{row['loss']:.3f}")
        wall = wall_before + time.perf_counter() - t_start
        if out is not None:
            _save_state(state_path(out), net, opt, cfg, epoch + 1, history, wall)
        if on_epoch is not None:
            on_epoch(epoch + 1, row)
    wall = wall_before + time.perf_counter() - t_start
    card = _model_card(net, cfg, examples, eval_examples, history, wall, extra_card or {}, root)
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


def _mean(d: dict, key: str) -> float | None:
    return float(np.mean([v[key] for v in d.values()])) if d else None


def _median(d: dict, key: str) -> float | None:
    return float(np.median([v[key] for v in d.values()])) if d else None


def _model_card(net, cfg, examples, eval_examples, history, wall, extra, root) -> dict:
    model = ContactModel(net, {"tta_views": cfg.tta_views})
    metrics: dict = {}
    if cfg.inputs == "fused":
        # threshold: best F1 on poses of the training objects held out of training
        tr = [
            fx
            for per in fused_examples_for(examples, root, cfg.val_seeds, cfg.label_max_dist_vox)
            for fx in per
        ]
        he = [
            fx
            for per in fused_examples_for(
                eval_examples, root, cfg.val_seeds, cfg.label_max_dist_vox
            )
            for fx in per
        ]
        tr_p, he_p = fused_probabilities(model, tr), fused_probabilities(model, he)
        threshold = calibrate_fused_threshold(tr, tr_p)
        evaluated_on = f"fused grids at validation poses (seeds {list(cfg.val_seeds)})"
        groups = ((tr, tr_p, "train"), (he, he_p, "heldout"))
    else:
        train_probs = surface_probabilities(net, examples)
        held_probs = surface_probabilities(net, eval_examples) if eval_examples else []
        threshold = calibrate_threshold(examples, train_probs)
        evaluated_on = "unrotated mesh voxelizations"
        groups = ((examples, train_probs, "train"), (eval_examples, held_probs, "heldout"))
    metrics["threshold_calibrated"] = threshold
    for t_name, t in (("t050", 0.5), ("calibrated", threshold)):
        row: dict = {"threshold": t, "per_object": {}}
        for items, probs, part in groups:
            if cfg.inputs == "fused":
                d = fused_metrics(items, probs, t)
            else:
                d = evaluate_examples(net, items, t, probs) if items else {}
            row[f"{part}_mean_error_best"] = _mean(d, "error_best")
            row[f"{part}_mean_f1_majority"] = _mean(d, "f1_majority")
            row[f"{part}_median_f1_majority"] = _median(d, "f1_majority")
            row[f"{part}_median_pred_contact_share"] = _median(d, "pred_contact_share")
            row["per_object"].update(d)
        metrics[t_name] = row
    sources = sorted({ex.contact_source for ex in examples})
    return {
        "model": f"{ARCH_NAME} v{ARCH_VERSION}",
        "widths": list(cfg.widths),
        "parameters": parameter_count(net),
        "split": cfg.split,
        "inputs": cfg.inputs,
        "target": cfg.target,
        "tta_views": cfg.tta_views,
        "evaluated_on": evaluated_on,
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


def config_from_card(card: dict) -> TrainConfig:
    """The `TrainConfig` a model card records (tuples restored)."""
    c = dict(card["config"])
    c.setdefault("loss_norm", "voxel")  # cards written before the option trained that way
    aug = AugmentConfig(**c.pop("augment"))
    for key in ("class_weights", "widths", "train_seeds", "val_seeds"):
        if key in c:
            c[key] = tuple(c[key])
    return TrainConfig(**{**c, "augment": aug})


def recalibrate(
    weights: Path,
    examples: Sequence[ObjectExample],
    eval_examples: Sequence[ObjectExample] = (),
    fused_root: Path | None = None,
) -> dict:
    """Recompute the model card of a trained checkpoint with this code's calibration (same
    validation poses, same recipe from the card), keeping its training record (history,
    wall time); rewrite the weights file's card, ``.json``, ``.md`` and loss curve."""
    from contacthandover.contacts.fused import default_cache_dir
    from contacthandover.contacts.voxnet import load_checkpoint

    net, old = load_checkpoint(Path(weights))
    cfg = config_from_card(old)
    root = default_cache_dir() if fused_root is None else Path(fused_root)
    history = [{"loss": v} for v in old.get("loss_curve", [])]
    keep = {k: old[k] for k in ("resumed_with_changed_epochs",) if k in old}
    keep["recalibrated_from_threshold"] = old.get("threshold")
    with deterministic_torch(cfg.threads):
        card = _model_card(
            net, cfg, examples, eval_examples, history, old.get("wall_time_s", 0.0), keep, root
        )
    write_outputs(Path(weights), net, card)
    return card
