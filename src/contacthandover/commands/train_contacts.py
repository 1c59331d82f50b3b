"""``contacthandover train-contacts``: train the human-contact VoxNet on the `use` maps."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from contacthandover.commands._flags import check_seed, output_folder

NAME = "train-contacts"


def main(
    split: Literal["all", "heldout"] = "all",
    out: Path = Path("runs/contacts/all.pt"),
    epochs: int = 120,
    seed: int = 0,
    resume: bool = False,
    batch_size: int = 2,
    threads: int = 1,
    widths: tuple[int, int, int, int] = (16, 24, 48, 64),  # = voxnet.DEFAULT_WIDTHS
    contact_data: Path | None = None,
    inputs: Literal["fused", "mesh"] = "fused",
    target: Literal["soft", "participant"] = "soft",
    class_weights: tuple[float, float] = (1.0, 1.0),
    tta_views: int = 2,
    loss_norm: Literal["object", "voxel"] = "object",
    fused_cache: Path | None = None,
) -> int:
    """Train the contact model and write its weights, model card and loss curve.

    ``OUT`` gets the weights; beside it ``OUT.json``/``OUT.md`` (model card: data source and
    version, split, epochs, seed, wall time, metrics), ``<stem>_loss.png`` and ``OUT.state``
    (the resumable training state, rewritten after every epoch).

    Args:
        split: "all" trains on every object with maps; "heldout" leaves mug, pan and
            wine_glass out (ContactDB's test objects) and reports metrics on them.
        out: weights file to write (e.g. src/contacthandover/contacts/checkpoints/all.pt).
        epochs: passes over the training objects (one random participant map per object
            each time it is drawn).
        seed: seeds model initialisation, object order, participant choice, augmentation.
        resume: continue from OUT.state if it exists (same settings required).
        batch_size: objects per optimisation step.
        threads: torch CPU threads (results are reproducible for a fixed count).
        widths: channels c1..c4 (c1: stem and head, 32^3; c2: 32^3; c3: 16^3; c4: 8^3, 4^3).
        contact_data: folder of real ContactDB maps to train on instead of the synthetic ones.
        inputs: "fused": perception's fused grids of the objects at the training poses
            (seeds 1000-1009; 1010-1011 calibrate the threshold), rendered beforehand by
            scripts/cache_fused_grids.py; "mesh": mesh voxelizations (the paper's recipe).
        target: "soft": share of participants marking each voxel (binary cross-entropy);
            "participant": one random participant map per draw (the paper's recipe).
        class_weights: (no contact, contact) loss weights; the paper's recipe used (1, 10).
        tta_views: test-time views averaged at prediction (quarter turns about z; 8 adds
            mirror images); written into the model card.
        loss_norm: "object": every object in a batch weighs the same in the loss;
            "voxel": every surface voxel does (objects with large surfaces dominate).
        fused_cache: folder of the fused-grid cache (default: <user cache>/contacthandover/
            fused_grids).
    """
    from contacthandover.contacts import train as T

    check_counts(epochs, batch_size, threads, widths, seed)
    out = weights_file(out)
    cfg = T.TrainConfig(
        split=split,
        epochs=epochs,
        seed=seed,
        batch_size=batch_size,
        threads=threads,
        widths=tuple(int(w) for w in widths),
        inputs=inputs,
        target=target,
        class_weights=(float(class_weights[0]), float(class_weights[1])),
        tta_views=int(tta_views),
        loss_norm=loss_norm,
    )  # the flags' values are checked here, before the data on disk
    check_training_data(contact_data, inputs, fused_cache)
    result, held = train_split(cfg, out, resume, contact_data, fused_cache)
    print_metrics(result, out, held)
    return 0


def check_counts(epochs: int, batch_size: int, threads: int, widths, seed: int) -> None:
    """`InputError` unless the counts are >= 1 and the seed an integer >= 0."""
    from contacthandover.errors import InputError

    if epochs < 1 or batch_size < 1 or threads < 1 or min(widths) < 1:
        raise InputError("--epochs, --batch-size, --threads and --widths must be at least 1")
    check_seed(seed)


def weights_file(out: Path) -> Path:
    """``out`` if it names a .pt file in a folder that can be written (created if missing)."""
    from contacthandover.errors import InputError

    out = Path(out)
    if out.suffix != ".pt":
        raise InputError(f"--out must name a .pt weights file, got {out}")
    output_folder(out.parent)
    return out


def check_training_data(contact_data: Path | None, inputs: str, fused_cache: Path | None) -> None:
    """`InputError` when --contact-data is not a folder or names the shared real maps (the
    evaluation data), or when --inputs fused has no fused-grid cache folder."""
    from contacthandover.errors import InputError

    if contact_data is not None:
        from contacthandover.contacts.maps import REAL_CONTACT_DATA, resolve_contact_data
        from contacthandover.errors import AssetError

        try:
            real = resolve_contact_data(REAL_CONTACT_DATA).resolve()
        except AssetError:  # no shared real maps here: nothing to protect
            real = None
        if str(contact_data) == REAL_CONTACT_DATA or Path(contact_data).resolve() == real:
            raise InputError(
                "--contact-data names the shared real ContactDB maps, which are evaluation "
                "data (one person per object): train on synthetic maps or your own ContactDB "
                "folder, and score on the real ones"
            )
        if not Path(contact_data).is_dir():
            raise InputError(f"--contact-data {contact_data}: not a folder")
    if inputs == "fused":
        from contacthandover.contacts.fused import default_cache_dir

        root = default_cache_dir() if fused_cache is None else Path(fused_cache)
        if not root.is_dir():
            raise InputError(
                f"--fused-cache {root}: no such folder; render the grids with "
                "scripts/cache_fused_grids.py, or train with --inputs mesh"
            )


def train_split(cfg, out: Path, resume: bool, contact_data: Path | None, fused_cache):
    """Load the split's training and held-out examples and train on them: (the
    `contacts.train` result, the held-out examples)."""
    import logging

    from contacthandover.contacts import examples as E
    from contacthandover.contacts import train as T

    train_names, held_names = E.split_objects(cfg.split, E.contact_objects())
    examples = E.load_examples(train_names, contact_data)
    held = E.load_examples(held_names, contact_data)
    logging.getLogger(__name__).info(
        "training on %d objects (%d held out), %d epochs -> %s",
        len(examples),
        len(held),
        cfg.epochs,
        out,
    )
    result = T.train(
        examples, cfg, out=out, resume=resume, eval_examples=held, fused_root=fused_cache
    )
    return result, held


def print_metrics(result, out: Path, held) -> None:
    """The run's lines: where the weights went, the threshold and the train (and held-out)
    error and F1 from the model card."""
    m = result.card["metrics"]["calibrated"]
    print(f"wrote {out} ({result.card['wall_time_s'] / 60:.1f} min)")
    print(
        f"threshold {m['threshold']:.2f}; train: error {m['train_mean_error_best']:.3f}, "
        f"F1 {m['train_mean_f1_majority']:.3f}"
    )
    if held:
        print(
            f"held out: error {m['heldout_mean_error_best']:.3f}, "
            f"F1 {m['heldout_mean_f1_majority']:.3f}"
        )
