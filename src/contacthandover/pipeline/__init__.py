"""The two phases end to end: contact-guided grasping, then delivery, then the metrics.

`prepare(object, seed, config)` builds the world and runs everything the methods share
(perception, contact prediction, contact clustering, grasp prediction, occlusion);
`run_method(prepared, method)` restores the world to its state after preparation and runs
one handover with the method's config. This is the episode module the benchmark calls
(`contacthandover.benchmark.EpisodeModule`).

A method is a config variant (`contacthandover.methods`): the pipeline reads only config
switches (``rerank.rank_by``, ``orientation.mode``, ...), never a method's name. An episode
is a sequence of small steps (`steps`: grasp phase, position, receiver load, orientation,
delivery, metrics); a step that cannot go on raises `EpisodeFailed` with the one-line
reason. A new orientation mode is one entry in `steps.ORIENTATION_STEPS`.

Methods that share the grasp phase's settings (``rerank``, ``grasp``, ``motion``) share the
executed grasp and the drive to the receiver (restored from a saved state); their results
say which method they share with.

Modules: `prepared` (the shared record, its caches, the models), `prepare`, `steps`,
`episode` (`run_method`), `scoring` (the metric of a state), `oracle_steps` and
`receiver_steps` (the world side of the ceilings and of ours+), `pictures`, `run_folder`
(what a run folder holds), `result` (`EpisodeResult`).
"""

from __future__ import annotations

from contacthandover.config import PipelineConfig
from contacthandover.pipeline.episode import EPISODE_STEPS, run_method
from contacthandover.pipeline.prepare import prepare, release
from contacthandover.pipeline.prepared import CarriedGrasp, Prepared, StageTimer, artifacts
from contacthandover.pipeline.scoring import score_episode, score_view
from contacthandover.pipeline.steps import Episode, EpisodeFailed, execute_grasp, grasp_record

__all__ = [
    "EPISODE_STEPS",
    "CarriedGrasp",
    "Episode",
    "EpisodeFailed",
    "PipelineConfig",
    "Prepared",
    "StageTimer",
    "artifacts",
    "execute_grasp",
    "grasp_record",
    "prepare",
    "release",
    "run_method",
    "score_episode",
    "score_view",
]
