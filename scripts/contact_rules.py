"""The contact rules (``contacts.rule``) and two-part rules (``cluster.two_part``) judged
without episodes: the shipped contact model on perception's fused grids of the benchmark's
poses, scored against the synthetic maps (every object) and the real ContactDB maps (the
objects whose real map fits the asset mesh).

    nice -n 10 .venv/bin/python scripts/contact_rules.py --model all --seeds 0 1 2 \
        [--real-data real] [--out docs/contacts/rules_eval] \
        [--figure docs/contacts/rules_figs/two_part.png]

Per (object, seed): the model's probabilities on the fused surface voxels (one prediction,
shared by every rule and both map sets), each rule's marking there, carried to the ground-
truth surface voxels (placed in the world by the object's true pose) through the nearest
fused surface voxel; F1 against the majority map (for a real map, its one person). Also the
mean F1 against each participant's map (for the synthetic maps, what one person would
recognise; a real map has one person). Clusters: the pipeline's `largest_contact_cluster` at
each rule's cut-off with each two-part rule; its centroid's distance to the nearest region
of the reference contacts (a DBSCAN cluster of the majority map's contact voxels, eps 1 cm,
5 points, holding >= 10 % of them; the region's centroid). Seed agreement: per object,
whether the kept cluster's centroid, in the object's frame, lies within 2 cm across all
seeds. Fused grids come from ``scripts/cache_fused_grids.py --fresh-world`` (a missing one
is rendered and cached here).
Writes OUT.md and OUT.json (and, with --figure PNG, a picture of the two-part objects' kept
clusters in the object frame); prints the table. Real maps are evaluation data only.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from eval_contact_model import fused_grid  # scripts/ (run as a file): the one fused-grid cache
from scipy.spatial import cKDTree

from contacthandover.contacts.examples import contact_objects, load_examples
from contacthandover.contacts.fused import FusedGrid, default_cache_dir
from contacthandover.contacts.quality import f1_score, majority_labels
from contacthandover.contacts.rules import CONTACT_RULES, TWO_PART_RULES, mark_contacts
from contacthandover.contacts.voxnet import ContactModel, occupancy_normals
from contacthandover.grasping.cluster import ClusterConfig, dbscan_labels, largest_contact_cluster
from contacthandover.runtime import setup_logging

log = logging.getLogger("contact_rules")
WITHIN_M = 0.02
REGION_MIN_SHARE = 0.10
TWO_PART_OBJECTS = ("binoculars", "headphones", "ps_controller")


@dataclass(frozen=True)
class Row:
    maps: str  # "synthetic" | "real"
    object_name: str
    seed: int
    rule: str
    two_part: str
    f1: float
    f1_participants: float
    pred_share: float
    ref_share: float
    cutoff: float
    fallback: str | None
    two_parts_seen: bool
    centroid_dist_m: float | None
    centroid_obj: list | None
    # share of the participants (a real map: its one person) with a contact region within
    # 2 cm of the kept centroid; None without a centroid or without any participant region
    centroid_participants: float | None = None


@dataclass(frozen=True)
class OracleRow:
    """One (object, rule, left-out participant) of the leave-one-out oracle: the rule applied
    to the other participants' per-voxel contact frequency on the true surface, scored against
    the left-out participant's map."""

    object_name: str
    participant: int
    rule: str
    f1: float
    pred_share: float
    ref_share: float
    centroid_dist_m: float | None


def reference_regions(truth_pts: np.ndarray, contact: np.ndarray) -> np.ndarray:
    """(R, 3) centroids (world, m) of the reference contact regions (module docstring)."""
    pts = truth_pts[contact]
    if len(pts) == 0:
        return np.zeros((0, 3))
    labels, _ = dbscan_labels(pts, 0.01, 5)
    ids, counts = np.unique(labels[labels >= 0], return_counts=True)
    keep = ids[counts >= REGION_MIN_SHARE * len(pts)]
    if keep.size == 0:  # scattered contacts: their centroid is the one region
        return pts.mean(0, keepdims=True)
    return np.array([pts[labels == i].mean(0) for i in keep])


def participant_regions(truth_pts: np.ndarray, labels: np.ndarray) -> list[np.ndarray]:
    """Per participant (row of the (P, S) ``labels``), the centroids of its contact regions
    (`reference_regions`)."""
    return [reference_regions(truth_pts, lab == 1) for lab in labels]


def share_within(centroid: np.ndarray | None, regions: list[np.ndarray]) -> float | None:
    """Share of the participants with a region within `WITHIN_M` of ``centroid``."""
    hits = [
        float(np.min(np.linalg.norm(r - centroid, axis=1)) <= WITHIN_M) for r in regions if len(r)
    ]
    return float(np.mean(hits)) if centroid is not None and hits else None


def oracle_rows(ex, threshold: float) -> list[OracleRow]:
    """The leave-one-out oracle of one object (`OracleRow`): for each participant j, the
    probabilities are the share of the *other* participants marking each true surface voxel
    among those that observed it (a perfect model of the participants' marginals that never
    saw j); each rule marks them and is scored against j's map (F1, kept cluster's centroid
    to j's nearest region; two-part rule "largest"). Synthetic maps only: it needs many
    participants."""
    pts = ex.frame.indices_to_points(ex.surface_ijk)
    normals = np.zeros_like(pts)  # the cluster stage keeps them, it does not decide with them
    pos = (ex.labels == 1).astype(np.int64)
    obs = (ex.labels != 2).astype(np.int64)
    n_pos, n_obs = pos.sum(0), obs.sum(0)
    rows = []
    for j, lab in enumerate(ex.labels):
        others = n_obs - obs[j]
        q = np.where(others > 0, (n_pos - pos[j]) / np.maximum(others, 1), 0.0)
        regions = reference_regions(pts, lab == 1) if np.any(lab == 1) else np.zeros((0, 3))
        keep = lab != 2
        for rule in CONTACT_RULES:
            marking = mark_contacts(q, rule, threshold)
            c = largest_contact_cluster(pts, normals, q, ClusterConfig(threshold=marking.threshold))
            cw = c.centroid_world
            dist = None
            if cw is not None and len(regions):
                dist = float(np.min(np.linalg.norm(regions - cw, axis=1)))
            rows.append(
                OracleRow(
                    ex.name,
                    j,
                    rule,
                    f1_score(marking.is_contact, lab),
                    float(np.mean(marking.is_contact[keep])) if keep.any() else 0.0,
                    float(np.mean(lab[keep] == 1)) if keep.any() else 0.0,
                    dist,
                )
            )
    return rows


def summarise_oracle(rows: list[OracleRow]) -> list[dict]:
    """Per rule: F1 against the left-out participant (mean over participants per object, then
    mean / median over objects), shares and the centroid-within-2-cm share over every
    (object, participant) with a region."""
    out = []
    for rule in CONTACT_RULES:
        rs = [r for r in rows if r.rule == rule]
        objs = sorted({r.object_name for r in rs})
        f1 = np.array([np.mean([r.f1 for r in rs if r.object_name == o]) for o in objs])
        dists = [r.centroid_dist_m for r in rs if r.centroid_dist_m is not None]
        out.append(
            {
                "rule": rule,
                "objects": len(objs),
                "pairs": len(rs),
                "mean_f1": float(f1.mean()),
                "median_f1": float(np.median(f1)),
                "median_pred_share": float(np.median([r.pred_share for r in rs])),
                "median_ref_share": float(np.median([r.ref_share for r in rs])),
                "centroid_within_2cm": float(np.mean([d <= WITHIN_M for d in dists]))
                if dists
                else None,
            }
        )
    return out


def oracle_table(summary: list[dict]) -> str:
    lines = [
        "| contact rule | objects (object, participant pairs) | F1 vs the left-out person, mean "
        "| median | predicted share (median) | that person's share (median) | centroid within "
        "2 cm of that person's regions |",
        "|---|---|---|---|---|---|---|",
    ]
    for s in summary:
        lines.append(
            f"| {s['rule']} | {s['objects']} ({s['pairs']}) | {_fmt(s['mean_f1'])} | "
            f"{_fmt(s['median_f1'])} | {_fmt(s['median_pred_share'])} | "
            f"{_fmt(s['median_ref_share'])} | {_fmt(s['centroid_within_2cm'], True)} |"
        )
    return "\n".join(lines)


def fitting_real_objects(real_data: str) -> list[str]:
    from contacthandover.contacts import data
    from contacthandover.contacts.maps import resolve_contact_data

    entries = data.read_manifest(resolve_contact_data(real_data))
    return sorted(n for n, e in entries.items() if e.fits_asset_mesh)


def evaluate_grid(model, fg: FusedGrid, refs: dict) -> list[Row]:
    """Rows of every rule x two-part rule x map set (``refs``: maps -> ObjectExample)."""
    prob = model.predict((fg.occupancy, fg.frame))
    ijk = fg.surface_ijk.astype(np.int64)
    pts = fg.frame.indices_to_points(ijk)
    p = prob[ijk[:, 0], ijk[:, 1], ijk[:, 2]]
    normals = occupancy_normals(fg.occupancy)[ijk[:, 0], ijk[:, 1], ijk[:, 2]]
    normals = normals @ fg.frame.T_frame_grid[:3, :3].T
    T_obj_world = np.linalg.inv(fg.T_world_obj)
    rows = []
    for rule in CONTACT_RULES:
        marking = mark_contacts(p, rule, model.threshold)
        clusters = {}
        for tp in TWO_PART_RULES:
            cfg = ClusterConfig(threshold=marking.threshold, two_part=tp)
            clusters[tp] = largest_contact_cluster(pts, normals, p, cfg)
        for maps, ex in refs.items():
            truth_pts = ex.frame.reframed(fg.T_world_obj).indices_to_points(ex.surface_ijk)
            _, idx = cKDTree(pts).query(truth_pts)
            pred = marking.is_contact[idx]
            maj = majority_labels(ex.labels)
            regions = reference_regions(truth_pts, maj == 1)
            per_person = participant_regions(truth_pts, ex.labels)
            for tp, c in clusters.items():
                cw = c.centroid_world
                dist = obj = None
                if cw is not None:
                    obj = (T_obj_world[:3, :3] @ cw + T_obj_world[:3, 3]).tolist()
                    if len(regions):
                        dist = float(np.min(np.linalg.norm(regions - cw, axis=1)))
                sizes = c.cluster_sizes
                rows.append(
                    Row(
                        maps,
                        fg.object_name,
                        fg.seed,
                        rule,
                        tp,
                        f1_score(pred, maj),
                        float(np.mean([f1_score(pred, lab) for lab in ex.labels])),
                        float(np.mean(pred)),
                        float(np.mean(maj[maj != 2] == 1)) if np.any(maj != 2) else 0.0,
                        marking.threshold,
                        c.fallback,
                        _two_parts_seen(c, p, pts, marking.threshold) if len(sizes) > 1 else False,
                        dist,
                        obj,
                        share_within(cw, per_person),
                    )
                )
    return rows


def _two_parts_seen(c, p, pts, cutoff) -> bool:
    """Whether the two largest clusters at ``cutoff`` are two parts (masses within 20 %)."""
    from contacthandover.contacts.rules import two_parts

    above = np.nonzero(p >= cutoff)[0]
    labels, _ = dbscan_labels(pts[above], c.config.eps_m, c.config.min_samples)
    ids = np.unique(labels[labels >= 0])
    sizes = np.array([(labels == i).sum() for i in ids])
    mass = np.array([p[above][labels == i].sum() for i in ids])
    order = np.lexsort((ids, -mass, -sizes))
    return len(order) > 1 and two_parts(mass[order[0]], mass[order[1]])


def summarise(rows: list[Row]) -> list[dict]:
    out = []
    keys = sorted(
        {(r.maps, r.rule, r.two_part) for r in rows},
        key=lambda k: (k[0] != "synthetic", CONTACT_RULES.index(k[1]), k[2]),
    )
    for maps, rule, tp in keys:
        rs = [r for r in rows if (r.maps, r.rule, r.two_part) == (maps, rule, tp)]
        objs = sorted({r.object_name for r in rs})
        f1 = np.array([np.mean([r.f1 for r in rs if r.object_name == o]) for o in objs])
        f1p = [np.mean([r.f1_participants for r in rs if r.object_name == o]) for o in objs]
        dists = [r.centroid_dist_m for r in rs if r.centroid_dist_m is not None]
        per_person = [r.centroid_participants for r in rs if r.centroid_participants is not None]
        agree = []
        for o in objs:
            cs = np.array([r.centroid_obj for r in rs if r.object_name == o and r.centroid_obj])
            if len(cs) > 1:
                d = np.linalg.norm(cs[:, None] - cs[None], axis=-1)
                agree.append(bool(d.max() <= WITHIN_M))
        two = [r for r in rs if r.object_name in TWO_PART_OBJECTS]
        two_d = [r.centroid_dist_m for r in two if r.centroid_dist_m is not None]
        out.append(
            {
                "maps": maps,
                "rule": rule,
                "two_part": tp,
                "objects": len(objs),
                "pairs": len(rs),
                "mean_f1": float(f1.mean()),
                "median_f1": float(np.median(f1)),
                "mean_f1_participants": float(np.mean(f1p)),
                "median_f1_participants": float(np.median(f1p)),
                "median_pred_share": float(np.median([r.pred_share for r in rs])),
                "median_ref_share": float(np.median([r.ref_share for r in rs])),
                "fallbacks": sum(r.fallback is not None for r in rs),
                "two_parts_seen": sum(r.two_parts_seen for r in rs),
                "centroid_within_2cm": float(np.mean([d <= WITHIN_M for d in dists]))
                if dists
                else None,
                "centroid_within_2cm_of_each_person": float(np.mean(per_person))
                if per_person
                else None,
                "median_centroid_cm": 100 * float(np.median(dists)) if dists else None,
                "seed_agreement": float(np.mean(agree)) if agree else None,
                "two_part_objects_within_2cm": float(np.mean([d <= WITHIN_M for d in two_d]))
                if two_d
                else None,
            }
        )
    return out


def _fmt(v, pct=False) -> str:
    if v is None:
        return "-"
    return f"{100 * v:.0f} %" if pct else f"{v:.3f}"


def table(summary: list[dict]) -> str:
    lines = [
        "| maps | contact rule | two-part rule | objects (pairs) | F1 mean | F1 median | "
        "F1 vs each map, mean / median | predicted share (median) | reference share (median) | "
        "centroid within 2 cm | centroid within 2 cm of each person's regions | "
        "centroid distance (cm, median) | two-part objects within 2 cm | same part on all "
        "seeds | fallbacks | two parts seen |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in summary:
        lines.append(
            f"| {s['maps']} | {s['rule']} | {s['two_part']} | {s['objects']} ({s['pairs']}) | "
            f"{_fmt(s['mean_f1'])} | {_fmt(s['median_f1'])} | "
            f"{_fmt(s['mean_f1_participants'])} / {_fmt(s['median_f1_participants'])} | "
            f"{_fmt(s['median_pred_share'])} | "
            f"{_fmt(s['median_ref_share'])} | {_fmt(s['centroid_within_2cm'], True)} | "
            f"{_fmt(s['centroid_within_2cm_of_each_person'], True)} | "
            + ("-" if s["median_centroid_cm"] is None else f"{s['median_centroid_cm']:.1f}")
            + f" | {_fmt(s['two_part_objects_within_2cm'], True)} | "
            f"{_fmt(s['seed_agreement'], True)} | {s['fallbacks']} | {s['two_parts_seen']} |"
        )
    return "\n".join(lines)


def per_object(rows: list[Row], maps: str, two_part: str = "largest") -> str:
    """Markdown: F1 per object (mean over seeds) for each rule."""
    rs = [r for r in rows if r.maps == maps and r.two_part == two_part]
    objs = sorted({r.object_name for r in rs})
    head = "| object | " + " | ".join(f"F1 {r}" for r in CONTACT_RULES) + " | reference share |"
    lines = [head, "|---" * (len(CONTACT_RULES) + 2) + "|"]
    for o in objs:
        vals = [
            np.mean([r.f1 for r in rs if r.object_name == o and r.rule == k]) for k in CONTACT_RULES
        ]
        ref = np.mean([r.ref_share for r in rs if r.object_name == o])
        lines.append(f"| {o} | " + " | ".join(f"{v:.3f}" for v in vals) + f" | {ref:.3f} |")
    return "\n".join(lines)


def two_part_figure(model, root: Path, objects, seeds, path: Path) -> Path:
    """PNG: per object and seed, the fused surface in the object's frame (its two widest
    axes), the points the threshold rule marks and the cluster each two-part rule keeps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(
        2 * len(objects), len(seeds), figsize=(4 * len(seeds), 3 * len(objects) * 2), squeeze=False
    )
    for oi, name in enumerate(objects):
        for si, seed in enumerate(seeds):
            fg = fused_grid(root, name, seed)
            ijk = fg.surface_ijk.astype(np.int64)
            pts = fg.frame.indices_to_points(ijk)
            p = model.predict((fg.occupancy, fg.frame))[ijk[:, 0], ijk[:, 1], ijk[:, 2]]
            T = np.linalg.inv(fg.T_world_obj)
            po = pts @ T[:3, :3].T + T[:3, 3]
            a, b = np.argsort(-po.var(0))[:2]
            marking = mark_contacts(p, "threshold", model.threshold)
            for ti, tp in enumerate(TWO_PART_RULES):
                cfg = ClusterConfig(threshold=marking.threshold, two_part=tp)
                c = largest_contact_cluster(pts, pts, p, cfg)
                ax = axs[2 * oi + ti, si]
                ax.scatter(po[:, a], po[:, b], s=1, c="0.8")
                on = marking.is_contact
                ax.scatter(po[on, a], po[on, b], s=2, c="tab:blue")
                ax.scatter(po[c.indices, a], po[c.indices, b], s=3, c="tab:red")
                ax.set_aspect("equal")
                ax.set_title(f"{name}, seed {seed}, two_part={tp}", fontsize=8)
                ax.tick_params(labelsize=6)
    fig.suptitle(
        "object frame (m): surface grey, marked (threshold rule) blue, kept cluster red",
        fontsize=9,
    )
    fig.tight_layout(rect=(0, 0, 1, 0.98))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=70)
    plt.close(fig)
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="all", help="all | heldout | path to a .pt file")
    ap.add_argument("--objects", nargs="+", default=["all"], help="names, or 'all' (26)")
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    ap.add_argument("--real-data", default="real", help="real maps folder ('real': shared)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--cache", type=Path, default=None, help="fused-grid cache folder")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--figure", type=Path, default=None, help="PNG of the two-part objects")
    ap.add_argument(
        "--oracle",
        action="store_true",
        help="also the leave-one-out oracle: each rule on the other participants' frequencies",
    )
    args = ap.parse_args()
    setup_logging()
    for name in ("contacthandover.sim", "contacthandover.grasping.cluster"):
        logging.getLogger(name).setLevel(logging.ERROR)
    torch.set_num_threads(args.threads)
    if args.model in ("all", "heldout"):
        model = ContactModel.from_pretrained(args.model)
    else:
        model = ContactModel.from_checkpoint(Path(args.model))
    objects = contact_objects() if args.objects == ["all"] else args.objects
    real_objects = [o for o in fitting_real_objects(args.real_data) if o in objects]
    root = default_cache_dir() if args.cache is None else args.cache
    synthetic = dict(zip(objects, load_examples(objects, progress=False), strict=True))
    real = dict(
        zip(
            real_objects,
            load_examples(real_objects, contact_data=args.real_data, progress=False),
            strict=True,
        )
    )
    t0, c0 = time.perf_counter(), time.process_time()
    rows: list[Row] = []
    for name in objects:
        refs = {"synthetic": synthetic[name]}
        if name in real:
            refs["real"] = real[name]
        for s in args.seeds:
            rows += evaluate_grid(model, fused_grid(root, name, s), refs)
        log.info("%s done", name)
    summary = summarise(rows)
    oracle: list[OracleRow] = []
    if args.oracle:
        for name in objects:
            oracle += oracle_rows(synthetic[name], model.threshold)
        log.info("oracle done")
    if args.figure is not None:
        two = [o for o in TWO_PART_OBJECTS if o in objects]
        log.info("figure %s", two_part_figure(model, root, two, args.seeds, args.figure))
    head = (
        f"Contact rules on fused grids: model `{args.model}` (card threshold "
        f"{model.threshold:.3f}, {model.tta_views} test-time views), seeds {args.seeds}, "
        f"{len(objects)} objects with synthetic maps, {len(real_objects)} with a fitting real "
        f"map ({args.real_data}); {time.perf_counter() - t0:.0f} s wall, "
        f"{time.process_time() - c0:.0f} s CPU\n\n"
    )
    text = (
        head
        + table(summary)
        + "\n\nF1 per object, real maps (mean over seeds):\n\n"
        + per_object(rows, "real")
        + "\n\nF1 per object, synthetic maps (mean over seeds):\n\n"
        + per_object(rows, "synthetic")
        + "\n"
    )
    if oracle:
        text += (
            "\nLeave-one-out oracle on the synthetic maps (each rule on the other "
            f"participants' per-voxel frequency, threshold {model.threshold:.3f}; scored "
            "against the left-out participant):\n\n" + oracle_table(summarise_oracle(oracle)) + "\n"
        )
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.with_suffix(".md").write_text(text)
        payload = {"command": " ".join(sys.argv), "summary": summary}
        payload["rows"] = [asdict(r) for r in rows]
        if oracle:
            payload["oracle_summary"] = summarise_oracle(oracle)
        args.out.with_suffix(".json").write_text(
            json.dumps(payload, indent=1, default=lambda o: o.item()) + "\n"
        )


if __name__ == "__main__":
    main()
