"""The episode result: one frozen record per handover episode, written as result.json and as
one line of a benchmark's episodes.jsonl.

Built once, at the end of `pipeline.run_method`, from the fields the stages produced. To
add a field, add one line here (with a default) and set it where it is produced; `to_json`
writes every field, in this order.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class EpisodeResult:
    """``object``, ``seed``, ``method``: the key; ``robot``: the robot that handed over (a
    name of `contacthandover.robot.robots`, the config's); ``contact_source``: where the
    ground truth came from ("synthetic" | "contactdb" | "predicted" without maps); ``grasp``: the
    executed grasp record (S, O, C, attempts, ranking, shared_with); ``handover``: position,
    orientation and the realised gripper pose; ``visibility``, ``reachability`` in [0, 1]
    (medians over the participant maps) and ``success`` (both > 0.5), 0/0/False when
    ``failure`` names why the episode stopped; ``cluster``: the predicted contact cluster
    record; ``*_per_map``: one value per participant map; ``scored_against``: what the
    metrics used as ground truth; ``timings_s``: wall time per stage (``shared_*``: the
    (object, seed) preparation); ``config_sha256``: of the method's resolved
    `PipelineConfig` (`contacthandover.config.config_sha256`); ``constraints``: the
    presentation constraints at the realised handover state, ``{name: {"ok", "value",
    "limit"}}`` (`contacthandover.delivery.constraints`); ``receiver``: who received
    (`contacthandover.sim.human.HumanFigure.record`); ``safety``: the motion's safety record
    (`contacthandover.sim.motion.safety_record`; an unsafe episode is failed); ``plan``: the
    arm's plan; ``metric_readings``: the delivered state under both readings,
    ``{"strict": {...}, "lenient": {...}}`` (`contacthandover.metrics`);
    ``visibility_loss`` / ``reachability_loss``: where the strict reading lost the contact
    voxels (shares summing to 1); ``cluster_precision``: share of the cluster's points
    within one voxel of the ground-truth majority map; ``failure_stage``: the one stage the
    episode was lost at (`contacthandover.metrics.attribution.STAGES`, strict reading;
    "receiver", "planning" and "safety" are set by those steps when they stop it);
    ``ground_truth_maps``: source, number of maps, a description and, for real maps, each
    file's provenance (file, sha256, participant or null, source, registration); ``take``:
    the receiver hand's take (`contacthandover.pipeline.take_step`; its reading is
    ``metric_readings["take"]``) and ``take_failure`` its reason when it failed."""

    object: str
    seed: int
    method: str
    contact_source: str
    robot: str | None = None
    grasp: dict | None = None
    handover: dict | None = None
    robot_T_world_base_at_handover: list | None = None
    T_world_obj_at_handover: list | None = None
    visibility: float | None = None
    reachability: float | None = None
    success: bool | None = None
    failure: str | None = None
    cluster: dict | None = None
    visibility_per_map: list | None = None
    reachability_per_map: list | None = None
    scored_against: str | None = None
    timings_s: dict = dataclasses.field(default_factory=dict)
    config_sha256: str | None = None
    constraints: dict | None = None
    receiver: dict | None = None  # the receiver: preset, parameters, T_world_base, landmarks
    safety: dict | None = None  # clearance, contacts with the receiver, planning time, path
    plan: dict | None = None  # the arm's motion plan (planner, seconds, length, failure)
    ground_truth_maps: dict | None = None
    metric_readings: dict | None = None
    visibility_loss: dict | None = None
    reachability_loss: dict | None = None
    cluster_precision: float | None = None
    failure_stage: str | None = None
    take: dict | None = None  # the take: per-map hand poses, the physics outcome(s)
    take_failure: str | None = None  # why the take reading failed (`pipeline.take_step`)

    def to_json(self) -> dict[str, Any]:
        """result.json: every field, in declaration order (nested records as they are)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))
