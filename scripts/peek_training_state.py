"""Look into a contact-model training run while it runs, or at its loss floors.

    .venv/bin/python scripts/peek_training_state.py ~/runs/all.pt.state [--seeds 1010]
    .venv/bin/python scripts/peek_training_state.py --floor [--seeds 1000]

With a state file (``OUT.pt.state``, rewritten by `train-contacts` after every epoch): the
validation F1 against the majority map at 0.5 and at the calibrated threshold, the median
predicted share and percentiles of the predicted probability, on the fused grids of the
training objects at ``--seeds`` (validation poses; default 1010). With ``--floor``: the two
reference values of the soft-target loss on the fused grids at ``--seeds`` (default 1000),
per object then averaged: the entropy of the soft targets (the loss of a perfect model) and
the loss of one constant per object (its mean contact rate: a model that learned nothing
spatial). Uses one CPU thread.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from contacthandover.contacts import examples as E
from contacthandover.contacts import train as T
from contacthandover.contacts.fused import default_cache_dir, target_grids
from contacthandover.contacts.voxnet import ContactModel, VoxNet
from contacthandover.errors import CheckpointError


def _items(seeds):
    names, _ = E.split_objects("all", E.contact_objects())
    ex = E.load_examples(names, None, progress=False)
    return [fx for per in T.fused_examples_for(ex, default_cache_dir(), seeds, 2.0) for fx in per]


def _bce(p: np.ndarray, q: np.ndarray) -> float:
    p = np.clip(p, 1e-6, 1 - 1e-6)
    return float(-(q * np.log(p) + (1 - q) * np.log(1 - p)).mean())


def floors(seeds) -> None:
    perfect, constant = [], []
    for fx in _items(seeds):
        t, m = target_grids(fx)
        q = t[m]
        perfect.append(_bce(q, q))
        constant.append(_bce(np.full_like(q, q.mean()), q))
    print(f"loss floors over {len(perfect)} objects at seeds {list(seeds)}:")
    print(f"  perfect model (entropy of the soft targets): {np.mean(perfect):.3f}")
    print(f"  one constant per object (nothing spatial):   {np.mean(constant):.3f}")


def peek(state: Path, seeds) -> None:
    try:
        payload = torch.load(state, map_location="cpu", weights_only=True)
        net = VoxNet(tuple(payload["arch"]["widths"]))
        net.load_state_dict(payload["model"])
    except Exception as exc:  # noqa: BLE001 - any unreadable state is the same problem
        raise CheckpointError(f"cannot read training state {state} ({type(exc).__name__})") from exc
    net.eval()
    model = ContactModel(net, {"tta_views": 2})
    items = _items(seeds)
    probs = T.fused_probabilities(model, items)
    t = T.calibrate_fused_threshold(items, probs)
    for th in (0.5, t):
        d = T.fused_metrics(items, probs, th)
        f1 = [v["f1_majority"] for v in d.values()]
        sh = [v["pred_contact_share"] for v in d.values()]
        print(
            f"epoch {payload['epoch']} threshold {th:.3f}: F1 mean {np.mean(f1):.3f} median "
            f"{np.median(f1):.3f}, predicted share median {np.median(sh):.3f}"
        )
    pct = np.percentile(np.concatenate(probs), [5, 50, 95, 99])
    print("probability percentiles 5/50/95/99:", np.round(pct, 3))


def main() -> int:
    ap = argparse.ArgumentParser(description="validation F1 of a training state, or loss floors")
    ap.add_argument("state", nargs="?", type=Path)
    ap.add_argument("--floor", action="store_true")
    ap.add_argument("--seeds", nargs="+", type=int, default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    if args.floor:
        floors(args.seeds or [1000])
    elif args.state is None:
        ap.error("give a state file, or --floor")
    else:
        try:
            peek(args.state, args.seeds or [1010])
        except CheckpointError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
