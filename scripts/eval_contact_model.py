"""Quality of a contact model on perception's fused grids (the inputs it meets in the
pipeline), against the `use` maps: per (object, seed) F1 against the majority map, predicted
and majority contact share, ContactDB's best-participant error, the distance between the
largest predicted cluster's centroid and the majority map's largest cluster's centroid, and
the prediction time.

    .venv/bin/python scripts/eval_contact_model.py --model all --objects all --seeds 0 1 2 \
        [--contact-data ../shared/contact_real/contactdb] [--out docs/contacts/eval_all]

Fused grids come from the cache of ``scripts/cache_fused_grids.py`` (seeds 0.. are the
benchmark's poses, never trained on); a missing one is rendered here with a fresh world, as
the benchmark builds it, and added to the cache. Scoring is on the ground-truth surface
voxels placed in the world with the object's true pose: each takes the prediction of the
nearest fused surface voxel. Clusters: the pipeline's `largest_contact_cluster` (DBSCAN,
eps 1 cm, 5 points) on the fused surface points at the model's threshold, and on the
majority map's contact voxels (world). Writes OUT.md and OUT.json; prints the table.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from scipy.spatial import cKDTree

from contacthandover.contacts.examples import HELDOUT_OBJECTS, contact_objects, load_examples
from contacthandover.contacts.fused import FusedGrid, default_cache_dir, fused_path
from contacthandover.contacts.quality import majority_labels, surface_metrics
from contacthandover.contacts.voxnet import ContactModel, occupancy_normals
from contacthandover.grasping.cluster import ClusterConfig, largest_contact_cluster
from contacthandover.runtime import setup_logging

log = logging.getLogger("eval_contact_model")


@dataclass(frozen=True)
class Row:
    object_name: str
    seed: int
    f1_majority: float
    error_best: float
    pred_contact_share: float
    majority_contact_share: float
    centroid_dist_m: float | None
    cluster_fallback: str | None
    predict_s: float
    predict_cpu_s: float


def fused_grid(root: Path, name: str, seed: int) -> FusedGrid:
    path = fused_path(root, name, seed)
    if not path.is_file():
        from contacthandover.perception.tsdf import fuse_object
        from contacthandover.sim.capture import capture_views
        from contacthandover.sim.world import HandoverWorld

        with HandoverWorld(name, seed=seed) as world:
            cap = capture_views(world)
            grid = fuse_object(cap.views, cap.object_id)
            FusedGrid.from_object_grid(
                name, seed, grid, world.T_world_obj(), world.placement.yaw_rad
            ).save(path)
    return FusedGrid.load(path)


def _centroid(points: np.ndarray, prob: np.ndarray, normals: np.ndarray, threshold: float):
    c = largest_contact_cluster(points, normals, prob, ClusterConfig(threshold=threshold))
    return c.centroid_world, c.fallback


RULES = ("threshold", "expected-share")


def rule_threshold(model: ContactModel, p_fused: np.ndarray, rule: str) -> float:
    """The threshold of ``rule``: "threshold", the model card's; "expected-share", per object
    the one that marks the share of the surface a participant is expected to touch, the mean
    predicted probability (the highest-probability voxels up to that share: one plausible
    participant's extent where they agree most, also where no majority exists)."""
    if rule == "threshold":
        return float(model.threshold)
    share = float(np.mean(p_fused))
    return float(np.quantile(p_fused, 1.0 - share)) if share > 0 else 1.0


def evaluate_one(
    model: ContactModel, ex, fg: FusedGrid, rule: str = "threshold"
) -> tuple[Row, dict]:
    t0, c0 = time.perf_counter(), time.process_time()
    prob = model.predict((fg.occupancy, fg.frame))
    dt, dc = time.perf_counter() - t0, time.process_time() - c0
    ijk = fg.surface_ijk.astype(np.int64)
    fused_pts = fg.frame.indices_to_points(ijk)
    p_fused = prob[ijk[:, 0], ijk[:, 1], ijk[:, 2]]
    truth_frame = ex.frame.reframed(fg.T_world_obj)
    truth_pts = truth_frame.indices_to_points(ex.surface_ijk)
    _, idx = cKDTree(fused_pts).query(truth_pts)
    p_truth = p_fused[idx]
    t = rule_threshold(model, p_fused, rule)
    m = surface_metrics(p_truth >= t, ex.labels)
    maj = majority_labels(ex.labels)
    share = float(np.mean(maj[maj != 2] == 1)) if np.any(maj != 2) else 0.0
    n_grid = occupancy_normals(fg.occupancy)[ijk[:, 0], ijk[:, 1], ijk[:, 2]]
    pred_c, fallback = _centroid(fused_pts, p_fused, n_grid @ fg.frame.T_frame_grid[:3, :3].T, t)
    dist = None
    if np.any(maj == 1):
        n_truth = np.zeros_like(truth_pts)
        n_truth[:, 2] = 1.0
        maj_c, _ = _centroid(truth_pts, (maj == 1).astype(float), n_truth, 0.5)
        if pred_c is not None and maj_c is not None:
            dist = float(np.linalg.norm(pred_c - maj_c))
    row = Row(
        ex.name,
        fg.seed,
        m["f1_majority"],
        m["error_best"],
        m["pred_contact_share"],
        share,
        dist,
        fallback,
        dt,
        dc,
    )
    return row, {"prob_fused": p_fused, "fused_pts": fused_pts}


def summary(rows: list[Row]) -> dict:
    by_obj: dict[str, list[Row]] = {}
    for r in rows:
        by_obj.setdefault(r.object_name, []).append(r)

    def per_obj(attr):
        return np.array([np.mean([getattr(r, attr) for r in rs]) for rs in by_obj.values()])

    f1 = per_obj("f1_majority")
    pred = per_obj("pred_contact_share")
    maj = per_obj("majority_contact_share")
    dists = [r.centroid_dist_m for r in rows if r.centroid_dist_m is not None]
    return {
        "objects": len(by_obj),
        "pairs": len(rows),
        "mean_f1": float(f1.mean()),
        "median_f1": float(np.median(f1)),
        "median_pred_share": float(np.median(pred)),
        "median_majority_share": float(np.median(maj)),
        "median_abs_share_diff": float(np.median(np.abs(pred - maj))),
        "centroid_within_2cm": float(np.mean([d <= 0.02 for d in dists])) if dists else None,
        "centroid_pairs": len(dists),
        "median_centroid_dist_m": float(np.median(dists)) if dists else None,
        "median_predict_s": float(np.median([r.predict_s for r in rows])),
        "max_predict_s": float(np.max([r.predict_s for r in rows])),
        "median_predict_cpu_s": float(np.median([r.predict_cpu_s for r in rows])),
    }


def table(rows: list[Row], s: dict) -> str:
    lines = [
        "| object | seeds | F1 vs majority | predicted share | majority share | error, best "
        "participant | centroid distance (cm, median) |",
        "|---|---|---|---|---|---|---|",
    ]
    by_obj: dict[str, list[Row]] = {}
    for r in rows:
        by_obj.setdefault(r.object_name, []).append(r)
    for name, rs in by_obj.items():
        d = [r.centroid_dist_m for r in rs if r.centroid_dist_m is not None]
        dist = f"{100 * np.median(d):.1f}" if d else "-"
        vals = [
            np.mean([getattr(r, a) for r in rs])
            for a in ("f1_majority", "pred_contact_share", "majority_contact_share", "error_best")
        ]
        lines.append(
            f"| {name} | {len(rs)} | " + " | ".join(f"{v:.3f}" for v in vals) + f" | {dist} |"
        )
    lines += [
        "",
        f"- objects {s['objects']}, (object, seed) pairs {s['pairs']}",
        f"- F1 vs majority: mean {s['mean_f1']:.3f}, median {s['median_f1']:.3f}",
        f"- predicted share: median {s['median_pred_share']:.3f} (majority map: "
        f"{s['median_majority_share']:.3f}); median |predicted - majority| "
        f"{s['median_abs_share_diff']:.3f}",
    ]
    if s["centroid_within_2cm"] is not None:
        lines.append(
            f"- largest-cluster centroid within 2 cm of the majority map's: "
            f"{100 * s['centroid_within_2cm']:.0f} % of {s['centroid_pairs']} pairs (median "
            f"{100 * s['median_centroid_dist_m']:.1f} cm)"
        )
    lines.append(
        f"- prediction time per object: median {s['median_predict_s']:.3f} s, max "
        f"{s['max_predict_s']:.3f} s wall on a shared machine; median "
        f"{s['median_predict_cpu_s']:.3f} s of CPU time ({torch.get_num_threads()} torch threads)"
    )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="heldout", help="all | heldout | path to a .pt file")
    ap.add_argument(
        "--objects", nargs="+", default=list(HELDOUT_OBJECTS), help="names, or 'all' (26)"
    )
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    ap.add_argument("--contact-data", type=Path, default=None, help="real ContactDB maps folder")
    ap.add_argument("--threshold", type=float, default=None, help="default: the model card's")
    ap.add_argument("--tta-views", type=int, default=None, help="default: the model card's")
    ap.add_argument(
        "--rule", choices=RULES, default="threshold", help="how contact voxels are marked"
    )
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--cache", type=Path, default=None, help="fused-grid cache folder")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    setup_logging()
    logging.getLogger("contacthandover.sim").setLevel(logging.ERROR)
    logging.getLogger("contacthandover.grasping.cluster").setLevel(logging.ERROR)
    torch.set_num_threads(args.threads)
    if args.model in ("all", "heldout"):
        model = ContactModel.from_pretrained(args.model)
    else:
        model = ContactModel.from_checkpoint(Path(args.model))
    if args.threshold is not None:
        model.card["threshold"] = args.threshold
    if args.tta_views is not None:
        model.card["tta_views"] = args.tta_views
    objects = contact_objects() if args.objects == ["all"] else args.objects
    root = default_cache_dir() if args.cache is None else args.cache
    examples = load_examples(objects, contact_data=args.contact_data, progress=False)
    rows = []
    for ex in examples:
        for s in args.seeds:
            row, _ = evaluate_one(model, ex, fused_grid(root, ex.name, s), args.rule)
            rows.append(row)
    s = summary(rows)
    head = (
        f"Contact model `{args.model}` ("
        + (
            f"threshold {model.threshold:.3f}"
            if args.rule == "threshold"
            else "per-object threshold at the expected participant share"
        )
        + f", {model.tta_views} "
        f"test-time view(s), trained on contact source {model.card.get('contact_source', '?')}, "
        f"data {model.card.get('data_version')}); maps: "
        f"{'real ' + str(args.contact_data) if args.contact_data else 'synthetic'}; fused "
        f"grids at seeds {args.seeds}\n\n"
    )
    text = head + table(rows, s) + "\n"
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.with_suffix(".md").write_text(text)
        args.out.with_suffix(".json").write_text(
            json.dumps({"summary": s, "rows": [asdict(r) for r in rows]}, indent=1) + "\n"
        )


if __name__ == "__main__":
    main()
