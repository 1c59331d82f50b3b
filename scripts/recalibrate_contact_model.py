"""Recompute a trained contact model's calibrated threshold and model card with the current
code (`contacts.train.recalibrate`: the same validation poses and recipe as its card says),
keeping its training record; rewrites the checkpoint's card and the .json/.md beside it.

    .venv/bin/python scripts/recalibrate_contact_model.py PATH.pt [--fused-cache DIR]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from contacthandover.contacts.examples import contact_objects, load_examples, split_objects
from contacthandover.contacts.train import recalibrate
from contacthandover.contacts.voxnet import load_checkpoint
from contacthandover.runtime import setup_logging


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("weights", type=Path)
    ap.add_argument("--fused-cache", type=Path, default=None)
    args = ap.parse_args()
    setup_logging()
    _, card = load_checkpoint(args.weights)
    train_names, held_names = split_objects(card["split"], contact_objects())
    card = recalibrate(
        args.weights,
        load_examples(train_names, progress=False),
        load_examples(held_names, progress=False),
        args.fused_cache,
    )
    m = card["metrics"]["calibrated"]
    print(
        f"threshold {card['threshold']:.3f} (was {card['recalibrated_from_threshold']}); "
        f"validation F1 mean {m['train_mean_f1_majority']:.3f}"
    )


if __name__ == "__main__":
    main()
