"""Quality of the contact model against the `use` maps, from the mesh voxelization and from
perception's TSDF-fused grid.

Metrics on the object's surface voxels (`train.surface_metrics`): the share of misclassified
observed voxels for the best-matching participant map (ContactDB's metric) and the F1 of
contact voxels against the majority-vote map. For a fused grid (world frame, framed around
what the cameras saw) the ground-truth surface voxels are placed in the world with the
object's true pose and each takes the prediction of the nearest fused surface voxel, so
both inputs are scored on the same voxels.

Lives in `evaluation/` (not `contacts/`): the fused-grid rows need the simulator, which no
stage touches; `sim.capture.capture_object` renders the views and hands back the true pose,
and this module fuses and scores (`scripts/eval_contact_model.py` drives it).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from contacthandover.contacts.examples import ObjectExample
from contacthandover.contacts.quality import majority_labels, surface_metrics
from contacthandover.contacts.voxnet import ContactModel

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class EvalRow:
    """One object (and seed, for fused input): metrics at the model's threshold."""

    object_name: str
    input: str  # "mesh" | "tsdf"
    seed: int | None
    error_best: float
    f1_majority: float
    pred_contact_share: float
    majority_contact_share: float
    error_all_no_contact: float
    match_dist_vox: float | None = None
    seconds: float = 0.0


def _baselines(labels: np.ndarray) -> tuple[float, float]:
    """(contact share of the majority map, best-participant error of "no contact anywhere")."""
    maj = majority_labels(labels)
    share = float(np.mean(maj[maj != 2] == 1)) if np.any(maj != 2) else 0.0
    err = surface_metrics(np.zeros(labels.shape[1], bool), labels)["error_best"]
    return share, err


def mesh_row(model: ContactModel, ex: ObjectExample, threshold: float) -> EvalRow:
    """Metrics with the mesh voxelization (mesh frame, as in training) as input."""
    t0 = time.perf_counter()
    prob = model.predict((ex.solid, ex.frame))
    i, j, k = ex.surface_ijk.T.astype(np.int64)
    m = surface_metrics(prob[i, j, k] >= threshold, ex.labels)
    share, err0 = _baselines(ex.labels)
    return EvalRow(
        ex.name,
        "mesh",
        None,
        m["error_best"],
        m["f1_majority"],
        m["pred_contact_share"],
        share,
        err0,
        None,
        time.perf_counter() - t0,
    )


def transfer_to_truth(
    prob: np.ndarray, grid, ex: ObjectExample, T_world_obj: np.ndarray
) -> tuple[np.ndarray, float]:
    """(S,) predicted probability at each ground-truth surface voxel of ``ex`` (placed in the
    world by ``T_world_obj``): that of the nearest surface voxel of the fused ``grid``; and
    the median matching distance in fused voxels."""
    ijk = (
        np.asarray(grid.surface_ijk) if hasattr(grid, "surface_ijk") else np.argwhere(grid.surface)
    )
    fused_pts = grid.frame.indices_to_points(ijk)
    truth_pts = ex.frame.reframed(T_world_obj).indices_to_points(ex.surface_ijk)
    dist, idx = cKDTree(fused_pts).query(truth_pts)
    p = prob[ijk[idx, 0], ijk[idx, 1], ijk[idx, 2]]
    return p, float(np.median(dist) / grid.frame.voxel_size_m)


def tsdf_row(
    model: ContactModel, ex: ObjectExample, object_name: str, seed: int, threshold: float
) -> EvalRow:
    """Metrics with perception's fused grid of the simulated object (seed = its pose)."""
    from contacthandover.perception.tsdf import fuse_object
    from contacthandover.sim.capture import capture_object

    t0 = time.perf_counter()
    capture, T_world_obj = capture_object(object_name, seed)
    grid = fuse_object(capture.views, capture.object_id)
    prob = model.predict(grid)
    p, dist = transfer_to_truth(prob, grid, ex, T_world_obj)
    m = surface_metrics(p >= threshold, ex.labels)
    share, err0 = _baselines(ex.labels)
    return EvalRow(
        object_name,
        "tsdf",
        seed,
        m["error_best"],
        m["f1_majority"],
        m["pred_contact_share"],
        share,
        err0,
        dist,
        time.perf_counter() - t0,
    )


def evaluate(
    model: ContactModel,
    examples: Sequence[ObjectExample],
    seeds: Sequence[int] = (0,),
    tsdf: bool = True,
    threshold: float | None = None,
) -> list[EvalRow]:
    """Rows for every example: mesh input, and fused input for each seed (``tsdf``)."""
    threshold = model.threshold if threshold is None else threshold
    rows = []
    for ex in examples:
        rows.append(mesh_row(model, ex, threshold))
        if tsdf:
            for s in seeds:
                rows.append(tsdf_row(model, ex, ex.name, int(s), threshold))
        log.info("evaluated %s", ex.name)
    return rows


def summary_table(rows: Sequence[EvalRow]) -> str:
    """Markdown: per object and input (fused rows averaged over seeds), then the means."""
    lines = [
        "| object | input | error, best participant | F1 vs majority | predicted contact "
        "share | majority contact share (= chance F1) | error of 'no contact' |",
        "|---|---|---|---|---|---|---|",
    ]
    groups: dict[tuple[str, str], list[EvalRow]] = {}
    for r in rows:
        groups.setdefault((r.object_name, r.input), []).append(r)
    by_input: dict[str, list[tuple[float, ...]]] = {}
    for (name, inp), rs in groups.items():
        vals = tuple(
            float(np.mean([getattr(r, a) for r in rs]))
            for a in (
                "error_best",
                "f1_majority",
                "pred_contact_share",
                "majority_contact_share",
                "error_all_no_contact",
            )
        )
        by_input.setdefault(inp, []).append(vals)
        label = inp if inp == "mesh" else f"tsdf ({len(rs)} seed{'s' * (len(rs) > 1)})"
        lines.append(f"| {name} | {label} | " + " | ".join(f"{v:.3f}" for v in vals) + " |")
    for inp, vals in by_input.items():
        mean = np.mean(np.asarray(vals), axis=0)
        lines.append(f"| **mean** | {inp} | " + " | ".join(f"**{v:.3f}**" for v in mean) + " |")
    return "\n".join(lines)
