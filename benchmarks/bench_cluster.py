"""The contact-cluster stage before and after: scikit-learn's DBSCAN vs `dbscan_labels`.

Both run in this process on the same points (the median of ``--repeats`` runs each, after
one warm-up), and must give the same cluster (indices, sizes). The points are the contact
model's predictions on the surface of each object: from the episode folders of a run
(``--run DIR``: ``DIR/episodes/*/contacts.npz``, the points `pipeline.prepare` clustered,
at the threshold recorded in ``DIR/episodes.jsonl``), else from the objects' mesh
voxelizations (``--objects``). The first call in a process also pays the imports: scikit-learn's
``sklearn.cluster`` against scipy's k-d tree and csgraph, each timed in a fresh interpreter
that has numpy, scipy.spatial and torch loaded, as a benchmark worker has.

Usage: .venv/bin/python -m benchmarks.bench_cluster [--run runs/profile] [--objects mug,apple]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

IMPORTS = {
    "scikit-learn (before)": "from sklearn.cluster import DBSCAN",
    "scipy k-d tree + csgraph (after)": (
        "from scipy.spatial import cKDTree; from scipy.sparse.csgraph import connected_components"
    ),
}


def points_from_run(run: Path) -> dict[str, tuple[np.ndarray, np.ndarray, float]]:
    """label -> (points (N, 3), probabilities (N,), threshold) of a run's episode folders."""
    thresholds = {}
    store = run / "episodes.jsonl"
    if store.is_file():
        for line in store.read_text().splitlines():
            r = json.loads(line)
            if r.get("cluster") and r["cluster"].get("threshold") is not None:
                thresholds[f"{r['object']}_s{r['seed']}"] = float(r["cluster"]["threshold"])
    out = {}
    for path in sorted(run.glob("episodes/*/contacts.npz")):
        with np.load(path) as z:
            label = path.parent.name
            out[label] = (z["points_world"], z["prob_points"], thresholds.get(label, 0.5))
    return out


def points_from_meshes(objects: list[str]) -> dict[str, tuple[np.ndarray, np.ndarray, float]]:
    """label -> (points, probabilities, threshold): the `all` contact model on each object's
    mesh voxelization (surface voxel centres)."""
    from contacthandover.contacts.examples import example_from_maps
    from contacthandover.contacts.maps import load_object_maps
    from contacthandover.contacts.voxnet import ContactModel

    model = ContactModel.from_pretrained("all")
    out = {}
    for name in objects:
        ex = example_from_maps(load_object_maps(name))
        prob = model.predict((ex.solid, ex.frame))
        i, j, k = ex.surface_ijk.T.astype(np.int64)
        points = ex.frame.indices_to_points(ex.surface_ijk)
        out[name] = (points, prob[i, j, k].astype(np.float64), float(model.threshold))
    return out


def _median_s(fn, repeats: int) -> float:
    fn()  # warm-up: imports and caches
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def compare(points, prob, threshold: float, repeats: int) -> dict:
    """Median seconds of the stage with scikit-learn's DBSCAN and with `dbscan_labels`; both
    results must be the same cluster."""
    from unittest import mock

    from contacthandover.grasping import cluster as module

    config = module.ClusterConfig()
    normals = np.zeros_like(points)

    def new():
        return module.largest_contact_cluster(points, normals, prob, config, threshold)

    def old():
        with mock.patch.object(module, "dbscan_labels", module._dbscan_sklearn):
            return module.largest_contact_cluster(points, normals, prob, config, threshold)

    a, b = old(), new()
    same = np.array_equal(a.indices, b.indices) and a.cluster_sizes == b.cluster_sizes
    return {
        "points": int((prob >= threshold).sum()),
        "clusters": len(b.cluster_sizes),
        "kept": len(b),
        "same": bool(same and a.fallback == b.fallback),
        "before_s": _median_s(old, repeats),
        "after_s": _median_s(new, repeats),
    }


def import_seconds(statement: str, repeats: int = 3) -> float:
    """Median seconds of ``statement`` in a fresh interpreter with numpy, scipy.spatial and
    torch already imported."""
    code = (
        "import time, numpy, scipy.spatial, torch\n"
        f"t0 = time.perf_counter()\n{statement}\nprint(time.perf_counter() - t0)"
    )
    runs = [
        float(subprocess.check_output([sys.executable, "-c", code], text=True).split()[-1])
        for _ in range(repeats)
    ]
    return statistics.median(runs)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, help="a run folder with episodes/*/contacts.npz")
    parser.add_argument("--objects", default="mug,apple,flashlight,scissors,hammer,pan")
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args(argv)
    import logging
    import os

    logging.getLogger("contacthandover.grasping.cluster").setLevel(logging.ERROR)  # fallbacks

    data = points_from_run(args.run) if args.run else {}
    if not data:
        data = points_from_meshes([o.strip() for o in args.objects.split(",") if o.strip()])
    print(f"load average (1 min): {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    print(
        f"{'points':24s} {'above':>6s} {'clusters':>8s} {'kept':>5s} {'before':>9s} "
        f"{'after':>9s} {'speed-up':>8s} same"
    )
    all_same = True
    for label, (points, prob, threshold) in data.items():
        r = compare(points, prob, threshold, args.repeats)
        all_same &= r["same"]
        print(
            f"{label:24s} {r['points']:6d} {r['clusters']:8d} {r['kept']:5d} "
            f"{1e3 * r['before_s']:7.1f}ms {1e3 * r['after_s']:7.1f}ms "
            f"{r['before_s'] / max(r['after_s'], 1e-9):7.1f}x {r['same']}"
        )
    print("first call in a process also imports (median of 3 fresh interpreters):")
    for what, statement in IMPORTS.items():
        print(f"  {what:34s} {import_seconds(statement):6.2f} s")
    print(f"load average (1 min) at the end: {os.getloadavg()[0]:.2f}")
    return 0 if all_same else 1


if __name__ == "__main__":
    sys.exit(main())
