"""Quality table of a contact model on objects' `use` maps: mesh voxelization vs perception's
TSDF-fused grid as input (the heldout model on ContactDB's test objects by default).

    .venv/bin/python scripts/eval_contact_model.py [--model heldout] [--objects mug pan
        wine_glass] [--seeds 0 1 2] [--no-tsdf] [--out docs/contacts/eval_heldout]

Writes OUT.md (the table) and OUT.json (every row) and prints the table.
"""

from __future__ import annotations

import argparse
import json
import logging
from dataclasses import asdict
from pathlib import Path

from contacthandover.contacts.train import HELDOUT_OBJECTS, load_examples
from contacthandover.contacts.voxnet import ContactModel
from contacthandover.evaluation.contact_model import evaluate, summary_table
from contacthandover.runtime import setup_logging


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="heldout", help="all | heldout | path to a .pt file")
    ap.add_argument("--objects", nargs="+", default=list(HELDOUT_OBJECTS))
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    ap.add_argument("--no-tsdf", action="store_true", help="mesh voxelization input only")
    ap.add_argument("--threshold", type=float, default=None, help="default: the model card's")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    setup_logging()
    logging.getLogger("contacthandover.sim").setLevel(logging.ERROR)
    if args.model in ("all", "heldout"):
        model = ContactModel.from_pretrained(args.model)
    else:
        model = ContactModel.from_checkpoint(Path(args.model))
    examples = load_examples(args.objects, progress=False)
    rows = evaluate(model, examples, args.seeds, tsdf=not args.no_tsdf, threshold=args.threshold)
    threshold = model.threshold if args.threshold is None else args.threshold
    head = (
        f"Contact model `{args.model}` (threshold {threshold:.2f}, contact source "
        f"{model.card.get('contact_source', '?')}, data {model.card.get('data_version')}); "
        f"objects: {', '.join(args.objects)}; fused-grid seeds: {args.seeds}\n\n"
    )
    table = head + summary_table(rows) + "\n"
    print(table)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.with_suffix(".md").write_text(table)
        args.out.with_suffix(".json").write_text(json.dumps([asdict(r) for r in rows], indent=1))


if __name__ == "__main__":
    main()
