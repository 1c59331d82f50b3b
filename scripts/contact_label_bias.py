"""What the old training target and threshold rule do even for a perfect model.

Training drew one random participant map per step with class weights (1, w): the
loss-minimising probability at a surface voxel that a share q of the participants touched is
p = w q / (w q + 1 - q). Thresholding p at t therefore marks every voxel with
q >= t / (w (1 - t) + t); the majority map marks q > 0.5. For each object this prints the
majority share, the share an ideal model marks under the old rule (w = 10, t = 0.80: the
`all` card), and the F1 of that ideal prediction against the majority map; and the same
for the soft target used now (p = q, t = 0.5). Last column: the F1 of an ideal predictor
that only resolves 32^3 (the soft target averaged over the 2x2x2 blocks of the stride-2
stem, thresholded at 0.5): the ceiling the coarse features put on the model.

    .venv/bin/python scripts/contact_label_bias.py [--objects ...] [--weight 10 --threshold 0.8]
"""

from __future__ import annotations

import argparse

import numpy as np

from contacthandover.contacts.examples import contact_objects, load_examples
from contacthandover.contacts.quality import f1_score, majority_labels


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", nargs="+", default=None)
    ap.add_argument("--weight", type=float, default=10.0)
    ap.add_argument("--threshold", type=float, default=0.8)
    args = ap.parse_args()
    objs = args.objects or contact_objects()
    w, t = args.weight, args.threshold
    q_min = t / (w * (1 - t) + t)
    print(f"old rule marks q >= {q_min:.3f} (w={w:g}, t={t:.2f}); majority marks q > 0.5\n")
    print(
        "| object | participants | majority share | ideal share, old rule | ideal F1, old rule "
        "| single participant F1 (median) |"
    )
    print("|---|---|---|---|---|---|")
    rows = []
    for ex in load_examples(objs, progress=False):
        lab = np.asarray(ex.labels)
        n1 = (lab == 1).sum(0)
        n = ((lab == 0) | (lab == 1)).sum(0)
        q = np.where(n > 0, n1 / np.maximum(n, 1), 0.0)
        maj = majority_labels(lab)
        keep = maj != 2
        share = float(np.mean(maj[keep] == 1))
        old = q >= q_min
        single = np.median([f1_score(lab[p] == 1, maj) for p in range(len(lab))])
        block = ex.surface_ijk.astype(np.int64) // 2
        _, inv = np.unique(block, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        qb = np.bincount(inv, q) / np.bincount(inv)
        coarse = qb[inv] > 0.5
        r = (
            share,
            float(np.mean(old[keep])),
            f1_score(old, maj),
            float(single),
            f1_score(coarse, maj),
        )
        rows.append(r)
        print(f"| {ex.name} | {len(lab)} | " + " | ".join(f"{v:.3f}" for v in r) + " |")
    med = np.median(np.asarray(rows), axis=0)
    print("| **median** | | " + " | ".join(f"**{v:.3f}**" for v in med) + " |")


if __name__ == "__main__":
    main()
