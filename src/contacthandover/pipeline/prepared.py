"""What the methods of one (object, seed) share: the `Prepared` record, its caches (grasp
rankings, carried grasps, each candidate's grasp outcome, the oracle's and receiver steps'
lazy state), the loaded models, and the per-stage timer.

Every episode steps its physics in a fresh world made from a snapshot (`Prepared.use_world`,
`HandoverWorld.from_snapshot`), never in a world an earlier method has run in: a restored
PyBullet client keeps its history, so the same state would step differently after
different methods."""

from __future__ import annotations

import dataclasses
import hashlib
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from contacthandover.config import PipelineConfig
from contacthandover.grasping.rerank import (
    RerankConfig,
    RerankResult,
    rank_from_scores,
    rerank_grasps,
)
from contacthandover.pipeline.grasp_cache import GraspCache

if TYPE_CHECKING:
    from contacthandover.camera_model import PinholeCamera
    from contacthandover.contacts.config import ContactsConfig
    from contacthandover.contacts.maps import ContactMaps
    from contacthandover.contacts.voxnet import ContactModel, SurfaceContacts
    from contacthandover.grasping.cluster import ContactCluster
    from contacthandover.grasping.contact_graspnet import ContactGraspNet
    from contacthandover.grasping.grasps import Grasps
    from contacthandover.perception.grid import ObjectGrid
    from contacthandover.sim.grasp_execution import GraspExecution
    from contacthandover.sim.motion import BaseMotion
    from contacthandover.sim.world import HandoverWorld, WorldSnapshot


class StageTimer:
    """Accumulates wall time per named stage. ``StageTimer.active`` is the stack of the
    stage names being timed in this process, innermost last, for a profiler to attribute
    the calls it sees to a stage (``benchmarks/profile_sweep.py``)."""

    active: ClassVar[list[str]] = []

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    def __call__(self, name: str):
        timer = self

        class _Span:
            def __enter__(self):
                StageTimer.active.append(name)
                self.t0 = time.perf_counter()

            def __exit__(self, *exc):
                timer.seconds[name] = timer.seconds.get(name, 0.0) + time.perf_counter() - self.t0
                StageTimer.active.pop()

        return _Span()


@dataclass(frozen=True)
class CarriedGrasp:
    """The grasp phase of one order of candidates (and grasp and motion settings), shared by
    the methods that have it: the execution, the drive to the receiver (None when the grasp
    failed), the world snapshot after it (None when the grasp failed), and the first method
    that ran it."""

    execution: GraspExecution
    moved: BaseMotion | None
    state_id: WorldSnapshot | None
    first_method: str


@dataclass
class Prepared:
    """What the methods of one (object, seed) share. Holds live worlds (physics clients):
    ``world`` the current episode's (at first the one `prepare` built), ``home`` the one
    `prepare` built (kinematic checks run there); ``state_id`` the snapshot every method
    starts from."""

    object_name: str
    seed: int
    config: PipelineConfig
    world: HandoverWorld
    state_id: WorldSnapshot
    capture_cameras: tuple[PinholeCamera, ...]  # the cameras whose views the fusion was handed
    grid: ObjectGrid
    contact_prob: np.ndarray
    surface_contacts: SurfaceContacts
    cluster: ContactCluster
    grasps: Grasps  # Contact-GraspNet candidates with S >= min_score (Panda frames)
    T_world_gripper: np.ndarray  # the same grasps as Fetch gripper_link poses (M, 4, 4)
    rankings: dict[RerankConfig, RerankResult]  # by the rerank settings that produced them
    T_world_obj_rest: np.ndarray
    ground_truth: ContactMaps | None  # None without maps (YCB)
    contact_source: str
    timings_s: dict[str, float]
    out_dir: Path | None = None
    carried: dict[tuple, CarriedGrasp] = field(default_factory=dict)
    receiver_cache: dict = field(default_factory=dict)  # receiver-first steps' lazy state
    # the clusters, rankings and precisions of the contacts other methods ask for (another
    # rule, the ground-truth majority map: `contact_cluster`)
    variants: dict = field(default_factory=dict)
    home: HandoverWorld | None = None
    grasp_cache: GraspCache = field(default_factory=GraspCache)

    def close(self) -> None:
        """Close the worlds and delete the snapshots' files."""
        self.world.close()
        if self.home is not None:
            self.home.close()
        cache = self.grasp_cache
        snaps = [self.state_id, *(c.state_id for c in self.carried.values())]
        snaps += [o.grasped for o in cache.outcomes.values()]
        snaps += [snap for _, snap in cache.drives.values()]
        for snap in snaps:
            if hasattr(snap, "discard"):
                snap.discard()

    def use_world(self, state: WorldSnapshot | None = None) -> HandoverWorld:
        """Make ``world`` a fresh world in `state` (default: the pre-grasp ``state_id``);
        the previous episode world is closed (the home world is kept)."""
        from contacthandover.sim.world import HandoverWorld

        new = HandoverWorld.from_snapshot(self.state_id if state is None else state)
        old, self.world = self.world, new
        if old is not self.home:
            old.close()
        return new

    def contacts_key(self, contacts: ContactsConfig | None) -> tuple:
        """Which contacts ``contacts`` (a method's `ContactsConfig`; None: the prepared
        config's) asks for: ("ground_truth_majority",) or ("predicted", rule, threshold).
        The probabilities are the prepared model's, so a ``contacts.model`` other than the
        prepared one is an `InputError` (it would be read as the prepared model's)."""
        c = contacts if contacts is not None else self.config.contacts
        if c.model != self.config.contacts.model:
            from contacthandover.errors import InputError

            raise InputError(
                f"contacts.model {c.model!r} differs from the prepared "
                f"{self.config.contacts.model!r}: a method cannot change the contact model; "
                "set it on the base config"
            )
        if c.source != "predicted":
            return (c.source,)
        return ("predicted", c.rule, c.threshold)

    def contact_cluster(self, contacts: ContactsConfig | None = None) -> ContactCluster:
        """The contact cluster a method's ``contacts`` config asks for: the prepared one
        (``cluster``) when its source is "predicted" under the prepared rule; the predicted
        probabilities under the method's own ``contacts.rule`` (`rule_cluster`); or,
        for ``source`` "ground_truth_majority", ours' cluster stage run on the ground-truth
        majority map (`oracle_contacts`; the predicted one for an object without maps,
        recorded by `cluster_record`). Each is computed once per (object, seed)."""
        key = self.contacts_key(contacts)
        if key == self.contacts_key(None):
            return self.cluster
        if ("cluster", key) not in self.variants:
            if key[0] == "predicted":
                c = dataclasses.replace(self.config.contacts, rule=key[1], threshold=key[2])
                cluster = rule_cluster(self.grid, self.contact_prob, c, self.config.cluster)[1]
            else:
                from contacthandover.pipeline.oracle_contacts import majority_cluster

                cluster = majority_cluster(self)
            self.variants[("cluster", key)] = cluster if cluster is not None else self.cluster
        return self.variants[("cluster", key)]

    def cluster_record(self, contacts: ContactsConfig | None = None) -> dict:
        """The cluster's JSON record with its ``source`` and ``cluster_precision`` (share of
        its points within one voxel of the majority map; None without maps)."""
        from contacthandover.pipeline.oracle_contacts import cluster_precision_of

        source = (contacts if contacts is not None else self.config.contacts).source
        cluster = self.contact_cluster(contacts)
        used = "predicted" if source != "predicted" and cluster is self.cluster else source
        key = ("precision", self.contacts_key(contacts))
        if key not in self.variants:
            self.variants[key] = cluster_precision_of(self, cluster)
        record = {**cluster.to_json(), "source": used}
        if used != source:
            record["source_fallback"] = f"no ground-truth maps for {self.object_name}"
        return {"cluster": record, "cluster_precision": self.variants[key]}

    def ranking(self, rerank: RerankConfig, contacts: ContactsConfig | None = None) -> RerankResult:
        """The grasp ranking under ``rerank`` (cached; the occlusion O is reused when only
        ``lam`` or ``rank_by`` differ from a ranking already computed) against the contact
        cluster ``contacts`` asks for (`contact_cluster`)."""
        cluster = self.contact_cluster(contacts)
        if cluster is not self.cluster:
            key = ("ranking", self.contacts_key(contacts), rerank)
            if key not in self.variants:
                self.variants[key] = rerank_grasps(
                    self.grasps, cluster, self.T_world_gripper, rerank
                )
            return self.variants[key]
        if rerank not in self.rankings:
            same_rays = next(
                (
                    r
                    for cfg, r in self.rankings.items()
                    if (cfg.ray_max_m, cfg.ray_start_offset_m)
                    == (rerank.ray_max_m, rerank.ray_start_offset_m)
                ),
                None,
            )
            if same_rays is not None:
                res = rank_from_scores(same_rays.S, same_rays.O, rerank)
                if not same_rays.occlusion_defined:
                    res = dataclasses.replace(res, occlusion_defined=False)
            else:
                res = rerank_grasps(self.grasps, self.cluster, self.T_world_gripper, rerank)
            self.rankings[rerank] = res
        return self.rankings[rerank]


_MODELS: dict[Any, Any] = {}


def contact_model(split: str) -> ContactModel:
    from contacthandover.contacts.voxnet import ContactModel

    if ("contacts", split) not in _MODELS:
        _MODELS[("contacts", split)] = ContactModel.from_pretrained(split)
    return _MODELS[("contacts", split)]


def share_once(variants: dict, key, method: str, compute):
    """The value under ``key`` in a task's ``variants``, computed by ``compute()`` for the
    first method that asks and kept with that method's name; returns (value, the first
    method's name, or None when ``method`` computed it). The key must hold everything the
    value depends on within the task, so every method gets what it would compute itself."""
    if key not in variants:
        variants[key] = (compute(), method)
    value, first = variants[key]
    return value, None if first == method else first


def rule_cluster(grid, prob, contacts: ContactsConfig, cluster_config, timer=None):
    """The surface contacts of the probability grid ``prob`` under ``contacts.rule`` (and
    ``contacts.threshold``) and their largest cluster under ``cluster_config``: (
    `SurfaceContacts`, `ContactCluster` with the rule's record), world frame. The prepared
    cluster (`prepare`, the prepared config's rule) and a method's own rule
    (`Prepared.contact_cluster`) both come from here."""
    from contacthandover.contacts.rules import apply_rule
    from contacthandover.grasping.cluster import largest_contact_cluster

    timer = timer if timer is not None else StageTimer()
    with timer("contacts"):
        model = contact_model(contacts.model)
        surface = model.surface_contacts(grid, prob, contacts.threshold)
        surface, marking = apply_rule(surface, contacts.rule, surface.threshold)
    with timer("cluster"):
        cluster = largest_contact_cluster(
            surface.points_world,
            surface.normals_world,
            surface.prob_points,
            cluster_config,
            default_threshold=surface.threshold,
        )
    return surface, dataclasses.replace(cluster, contact_rule=marking.record())


def artifacts(config: PipelineConfig) -> dict[str, dict]:
    """The files besides the config whose content shapes the numbers: the contact model's
    checkpoint, by name and sha256. The benchmark records them in ``artifacts.json`` and
    refuses to resume a folder whose episodes came from other files under the same names."""
    from contacthandover.contacts.voxnet import checkpoint_path

    path = checkpoint_path(config.contacts.model)
    digest = hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else None
    return {"contact_model": {"name": config.contacts.model, "sha256": digest}}


def grasp_net(config) -> ContactGraspNet:
    from contacthandover.grasping.contact_graspnet import ContactGraspNet

    if ("cgn", config) not in _MODELS:
        _MODELS[("cgn", config)] = ContactGraspNet.from_pretrained(config=config)
    return _MODELS[("cgn", config)]
