"""Per object, the share of participant maps whose contacts fall into two separate regions,
each too far from the other for one hand: the maps a one-handed take cannot cover half of.

Regions: contact voxels linked when within ``--link-m`` (3 cm: wider than the gaps between one
hand's fingers); a map counts when its second-largest region holds at least ``--min-share``
of its contacts (a quarter: more than a thumb's share of a fingertip grip).

    python scripts/take_two_hand_maps.py [--objects all] [--contact-data real]
"""

from __future__ import annotations

import argparse

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from contacthandover.assets import benchmark_objects
from contacthandover.contacts.maps import load_object_maps


def second_region_share(points: np.ndarray, link_m: float) -> float:
    """Share of the points (K, 3) in their second-largest linked region (0 for one region)."""
    n = len(points)
    if n < 2:
        return 0.0
    pairs = cKDTree(points).query_pairs(link_m, output_type="ndarray")
    graph = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    sizes = np.sort(np.bincount(connected_components(graph, directed=False)[1]))[::-1]
    return float(sizes[1] / n) if len(sizes) > 1 else 0.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", default="all")
    ap.add_argument("--contact-data", default=None)
    ap.add_argument("--link-m", type=float, default=0.03)
    ap.add_argument("--min-share", type=float, default=0.25)
    args = ap.parse_args()
    names = benchmark_objects() if args.objects == "all" else args.objects.split(",")
    shares = []
    print("| object | maps | two-region maps |\n|---|---|---|")
    for name in names:
        maps = load_object_maps(name, contact_data=args.contact_data)
        second = [
            second_region_share(maps.frame.indices_to_points(np.argwhere(lab == 1)), args.link_m)
            for lab in maps.labels
            if (lab == 1).any()
        ]
        share = float(np.mean(np.asarray(second) >= args.min_share)) if second else 0.0
        shares.append(share)
        print(f"| {name} | {len(maps.labels)} | {share:.2f} |", flush=True)
    print(f"\nmean over {len(names)} objects: {np.mean(shares):.2f}")


if __name__ == "__main__":
    import sys

    from contacthandover.errors import ContactHandoverError

    try:
        main()
    except ContactHandoverError as exc:
        sys.exit(f"take_two_hand_maps: {exc}")
