"""Realism report of the `use` contact maps (synthetic by default, or real with --contact-data).

Per object: share of surface voxels in contact per map (median and 10-90 % range), share
ignored, mean pairwise IoU of the contact voxels between maps, and for objects held with two
hands the share of maps whose contacts form two or more separate clusters. Prints a markdown
table and the medians across objects.

Usage: .venv/bin/python scripts/contact_map_stats.py [--contact-data DIR] [--no-cache] [names]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from contacthandover import assets
from contacthandover.contacts.maps import load_object_maps
from contacthandover.contacts.stats import contact_clusters, mean_pairwise_iou
from contacthandover.contacts.synthetic import object_grasps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("names", nargs="*")
    parser.add_argument("--contact-data", type=Path, default=None)
    parser.add_argument("--no-cache", action="store_true")
    args = parser.parse_args()
    names = args.names or assets.benchmark_objects()
    print(
        "| object | maps | contact share median [p10, p90] | ignored | mean IoU | "
        "two-hand: maps with >=2 clusters | build s |"
    )
    print("|---|---|---|---|---|---|---|")
    medians, ious = [], []
    for name in names:
        t0 = time.perf_counter()
        maps = load_object_maps(name, args.contact_data, cache=not args.no_cache)
        dt = time.perf_counter() - t0
        lab = maps.labels[:, maps.surface]
        share = (lab == 1).mean(axis=1)
        ignored = (lab == 2).mean(axis=1)
        iou = mean_pairwise_iou(lab == 1)
        two = ""
        grasps = object_grasps(name)
        if grasps.pick == "two_hands":
            n = [contact_clusters(maps.labels[i] == 1) for i in range(len(maps.labels))]
            two = f"{100 * np.mean(np.array(n) >= 2):.0f}% (p_both {grasps.p_both:.2f})"
        medians.append(np.median(share))
        ious.append(iou)
        print(
            f"| {name} | {len(lab)} | {100 * np.median(share):.1f}% "
            f"[{100 * np.percentile(share, 10):.1f}, {100 * np.percentile(share, 90):.1f}] | "
            f"{100 * np.median(ignored):.1f}% | {iou:.2f} | {two} | {dt:.1f} |"
        )
    print(
        f"\nmedian across objects of the per-object median contact share: "
        f"{100 * np.median(medians):.1f}%; mean IoU median {np.median(ious):.2f} "
        f"(range {min(ious):.2f}-{max(ious):.2f}); source {maps.contact_source}"
    )


if __name__ == "__main__":
    main()
