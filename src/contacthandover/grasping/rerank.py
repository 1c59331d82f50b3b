"""Occlusion of the contact cluster by the gripper, and contact-guided re-ranking of grasps.

``O(g)``: the fraction of ``C_pred``'s points whose ray along the outward surface normal hits
the robot's gripper (palm and fingers as boxes, `robot/gripper.py`; ``geometry``, default the
Fetch's) posed at grasp g and opened to its width. ``C(g) = λ S(g) − (1 − λ) O(g)``;
``rank_by="combined"`` orders grasps by C, ``"score"`` by S alone (the stage knows no method
names: `methods.py` maps them to these).

The occlusion works on the robot's end-effector poses (the Fetch's ``gripper_link``: x
approach, y closing; the Panda's hand: z approach, y closing), so callers pass the grasps
converted to them (`grasping.frames.grasps_to_ee`) with that robot's boxes rather than
``Grasps.T_world_grasp`` itself.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np

from contacthandover.errors import InputError
from contacthandover.grasping.cluster import ContactCluster
from contacthandover.grasping.grasps import Grasps
from contacthandover.robot.gripper import (
    FetchGripperGeometry,
    pose_gripper_boxes,
    rays_hit_boxes,
)

log = logging.getLogger(__name__)

RankBy = Literal["combined", "score"]
RANK_BY: tuple[str, ...] = get_args(RankBy)


@dataclass(frozen=True)
class RerankConfig:
    """``lam`` λ in C = λ S − (1 − λ) O; ``rank_by`` "combined" (order by C) or "score" (by S
    alone); ``ray_max_m``: rays longer than this do not count as blocked (inf: any distance);
    ``ray_start_offset_m``: rays start this far out along the normal, so that a finger resting
    on the surface still covers the point while the point's own voxel does not."""

    lam: float = 0.5
    rank_by: RankBy = "combined"
    ray_max_m: float = np.inf
    ray_start_offset_m: float = 0.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.lam <= 1.0:
            raise InputError(f"rerank lam {self.lam} must lie in [0, 1]")
        if self.rank_by not in RANK_BY:
            raise InputError(f"unknown rerank rank_by '{self.rank_by}'; use one of {RANK_BY}")
        if not (self.ray_max_m > 0):  # +inf: any distance; NaN fails here
            raise InputError(
                f"rerank ray_max_m must be > 0 (m, inf: no limit), got {self.ray_max_m}"
            )
        if not (np.isfinite(self.ray_start_offset_m) and self.ray_start_offset_m >= 0):
            raise InputError(
                f"rerank ray_start_offset_m must be a finite number >= 0 (m), got "
                f"{self.ray_start_offset_m}"
            )


def occlusion(
    points_world: np.ndarray,
    normals_world: np.ndarray,
    T_world_gripper: np.ndarray,
    widths_m: np.ndarray,
    config: RerankConfig = RerankConfig(),
    geometry: FetchGripperGeometry | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``O`` (M,) in [0, 1] and the blocked mask (M, N) for N contact points (N, 3) world with
    outward normals (N, 3), at M Fetch gripper poses (M, 4, 4) opened to ``widths_m`` (M,).
    With no contact point O is 0 for every grasp (the cluster record says why)."""
    p = np.asarray(points_world, dtype=float).reshape(-1, 3)
    n = np.asarray(normals_world, dtype=float).reshape(-1, 3)
    if n.shape != p.shape:
        raise InputError(f"normals {n.shape} do not match contact points {p.shape}")
    norm = np.linalg.norm(n, axis=1)
    if (norm < 1e-9).any() or not np.isfinite(norm).all():
        raise InputError(f"{int((norm < 1e-9).sum())} contact normals are zero or NaN")
    n = n / norm[:, None]
    boxes = pose_gripper_boxes(T_world_gripper, widths_m, geometry)
    M = boxes.centre_world.shape[0]
    if p.shape[0] == 0:
        return np.zeros(M), np.zeros((M, 0), dtype=bool)
    origins = p + config.ray_start_offset_m * n
    blocked = rays_hit_boxes(origins, n, boxes, config.ray_max_m)
    return blocked.mean(1), blocked


def combined_score(S: np.ndarray, O: np.ndarray, lam: float) -> np.ndarray:
    """C = λ S − (1 − λ) O, elementwise."""
    return lam * np.asarray(S, float) - (1.0 - lam) * np.asarray(O, float)


@dataclass(frozen=True)
class RerankResult:
    """Per grasp (input order): ``S``, ``O``, ``C`` (M,); ``order`` (M,) input indices best
    first under ``rank_by``; ``rank`` (M,) int, 0 = tried first; ``occlusion_defined`` False
    when the cluster was empty (O then 0)."""

    S: np.ndarray
    O: np.ndarray
    C: np.ndarray
    order: np.ndarray
    rank: np.ndarray
    rank_by: str
    lam: float
    occlusion_defined: bool

    def to_json(self) -> dict:
        top = int(self.order[0]) if len(self.order) else None
        return {
            "rank_by": self.rank_by,
            "lambda": self.lam,
            "n_grasps": int(len(self.S)),
            "occlusion_defined": self.occlusion_defined,
            "first_index": top,
            "first_S": None if top is None else float(self.S[top]),
            "first_O": None if top is None else float(self.O[top]),
            "first_C": None if top is None else float(self.C[top]),
        }

    def to_npz_dict(self) -> dict[str, np.ndarray]:
        return {"S": self.S, "O": self.O, "C": self.C, "rank": self.rank}


def rank_from_scores(S: np.ndarray, O: np.ndarray, config: RerankConfig) -> RerankResult:
    """Order grasps by C (``rank_by="combined"``) or by S (``"score"``), ties (to 1e-12)
    broken by S, then by input index."""
    S = np.asarray(S, float).reshape(-1)
    O = np.asarray(O, float).reshape(-1)
    if S.shape != O.shape:
        raise InputError(f"{S.shape[0]} scores but {O.shape[0]} occlusion values")
    C = combined_score(S, O, config.lam)
    key = np.round(C if config.rank_by == "combined" else S, 12)  # float-equal C values tie
    order = np.lexsort((np.arange(len(S)), -S, -key))
    rank = np.empty(len(S), dtype=np.int64)
    rank[order] = np.arange(len(S))
    return RerankResult(S, O, C, order, rank, config.rank_by, config.lam, True)


def rerank_grasps(
    grasps: Grasps,
    cluster: ContactCluster,
    T_world_gripper: np.ndarray,
    config: RerankConfig = RerankConfig(),
    geometry: FetchGripperGeometry | None = None,
) -> RerankResult:
    """Score and order `grasps` (M) against the contact cluster; ``T_world_gripper`` (M, 4, 4)
    are the grasps as Fetch gripper_link poses (the same rows as `grasps`)."""
    T = np.asarray(T_world_gripper, dtype=float)
    if T.shape != (len(grasps), 4, 4):
        raise InputError(f"need one Fetch pose per grasp: {len(grasps)} grasps, poses {T.shape}")
    O, _ = occlusion(
        cluster.points_world, cluster.normals_world, T, grasps.widths_m, config, geometry
    )
    res = rank_from_scores(grasps.scores, O, config)
    if len(cluster) == 0:
        log.warning("empty contact cluster (%s): O set to 0, ranking by S", cluster.fallback)
        res = RerankResult(res.S, res.O, res.C, res.order, res.rank, res.rank_by, res.lam, False)
    return res
