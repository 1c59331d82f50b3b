"""The oracle methods through the real pipeline: a small benchmark with the oracles in it,
and the orientation oracle's candidate score reproduced by the metric's own final-state
scoring at the staged state."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from contacthandover import pipeline
from contacthandover.benchmark import run_benchmark
from contacthandover.benchmark.episodes import read_episodes
from contacthandover.benchmark.tasks import load_episode_module
from contacthandover.config import PipelineConfig
from contacthandover.metrics.attribution import STAGES, failure_stage
from contacthandover.report.tables import write_report

pytestmark = [pytest.mark.slow, pytest.mark.sim]
OBJECT = "mug"  # synthetic maps; ours' grasp holds at seed 0
ORACLES = ("oracle-contacts", "oracle-orientation", "oracle")


def _no_take(**changes) -> PipelineConfig:
    """The default config without the receiver's take reading: nothing here checks it, and
    it took about half of each episode (tests/metrics/test_take.py covers it)."""
    base = PipelineConfig()
    return dataclasses.replace(base, take=dataclasses.replace(base.take, enabled=False), **changes)


METHODS = ("ours", *ORACLES)
KEPT = str(Path(__file__).with_name("kept_episodes.py"))


@pytest.fixture(scope="module")
def oracle_run(tmp_path_factory):
    """The small benchmark (serial, in this process) through the real pipeline, its prepared
    (object, seed) kept open (`kept_episodes`) for the candidate-score test; released after
    the module's tests."""
    out = tmp_path_factory.mktemp("oracles")
    summary = run_benchmark(
        OBJECT,
        "0",
        ",".join(METHODS),
        out_dir=out,
        executor="serial",
        episode_module=KEPT,
        progress=False,
        on_finish=write_report,  # the tables, as the benchmark command draws them
        config=_no_take(),
    )
    kept = load_episode_module(KEPT).KEPT
    assert (OBJECT, 0) in kept, f"no prepared scene kept: {summary}"
    prepared = kept.pop((OBJECT, 0))
    try:
        yield out, summary, prepared
    finally:
        pipeline.release(prepared)


def test_small_benchmark_with_the_oracles(oracle_run):
    tmp_path, s, _ = oracle_run
    methods = METHODS
    records = {r["method"]: r for r in read_episodes(tmp_path / "episodes.jsonl")}
    assert s.written == 4 and set(records) == set(methods)
    for r in records.values():
        assert r["take"] is None  # the config reached the episodes
        assert not str(r["failure"] or "").startswith("error:"), r["failure"]
        assert r["failure_stage"] in STAGES and r["failure_stage"] == failure_stage(r)
        if r["failure"] is None:
            strict, lenient = r["metric_readings"]["strict"], r["metric_readings"]["lenient"]
            assert lenient["visibility"] >= strict["visibility"] == r["visibility"]
            assert lenient["reachability"] >= strict["reachability"] == r["reachability"]
            assert sum(r["visibility_loss"].values()) == pytest.approx(1.0)
            assert sum(r["reachability_loss"].values()) == pytest.approx(1.0)
    ours, contacts = records["ours"], records["oracle-contacts"]
    assert ours["cluster"]["source"] == "predicted"
    assert contacts["cluster"]["source"] == "ground_truth_majority"
    assert contacts["cluster_precision"] == 1.0  # the majority map's own cluster
    assert 0.0 <= ours["cluster_precision"] <= 1.0
    # oracle-orientation keeps ours' grasp; the oracle keeps oracle-contacts' grasp
    assert records["oracle-orientation"]["grasp"]["shared_with"] == "ours"
    assert records["oracle"]["grasp"]["shared_with"] == "oracle-contacts"
    for name in ("oracle-orientation", "oracle"):
        handover = records[name]["handover"]
        assert handover["orientation"]["method"] == "oracle"
        assert handover["orientation_oracle"]["n_scored"] >= 1
    with open(tmp_path / "attribution.csv") as f:
        rows = list(csv.DictReader(f))
    assert {(r["method"], r["reading"]) for r in rows} == {
        (m, reading) for m in methods for reading in ("strict", "lenient")
    }
    assert "Ceilings" in (tmp_path / "table.md").read_text()


def test_oracle_candidate_score_is_the_final_state_metric(oracle_run):
    """Stage the oracle's chosen candidate again and score it with `score_episode` (what
    scores a final state): the candidate score the oracle recorded comes back exactly (the
    benchmark's oracle-orientation episode, on its prepared scene kept open)."""
    from contacthandover.sim import motion
    from contacthandover.sim.staging import stage_held_object

    tmp_path, _, prepared = oracle_run
    records = {r["method"]: r for r in read_episodes(tmp_path / "episodes.jsonl")}
    result = records["oracle-orientation"]
    assert result["handover"]["orientation"]["method"] == "oracle", result["failure"]
    best = result["handover"]["orientation_oracle"]["best"]
    assert result["grasp"]["shared_with"] == "ours"
    (carried,) = [c for c in prepared.carried.values() if c.first_method == "ours"]
    prepared.world.restore_state(carried.state_id)
    T_world_obj = np.array(result["handover"]["orientation"]["T_world_obj"])
    T_world_gripper = np.array(result["handover"]["orientation"]["T_world_gripper"])
    ik = motion.reachability_checker(prepared.world, carried.moved.T_world_base)(T_world_gripper)
    assert ik.success
    stage_held_object(prepared.world, ik.joint_positions, T_world_obj)
    np.testing.assert_allclose(prepared.world.T_world_obj(), T_world_obj, atol=1e-6)
    fk = prepared.world.fetch.T_world_gripper()
    assert np.linalg.norm(fk[:3, 3] - T_world_gripper[:3, 3]) < 0.01  # the IK tolerance
    scores = pipeline.score_episode(prepared, T_world_obj, T_world_gripper)
    assert scores["success"] == best["success"]
    assert scores["visibility"] == pytest.approx(best["visibility"], abs=1e-12)
    assert scores["reachability"] == pytest.approx(best["reachability"], abs=1e-12)


def test_the_shared_orientation_search_gives_the_oracle_its_own_record(oracle_run):
    """The benchmark's ``oracle`` (after ``oracle-orientation``, same grasp and carried
    state) reused that method's orientation search, and ends exactly where ``oracle`` run
    alone ends: the search runs in a scratch world, so computing it leaves nothing in the
    episode world's history (computed in the episode world, this mug's oracle ended 4.1 cm
    apart)."""
    from tests.pipeline.test_episode_order import _assert_same

    tmp_path, _, _ = oracle_run
    records = {r["method"]: r for r in read_episodes(tmp_path / "episodes.jsonl")}
    after = records["oracle"]
    assert after["handover"]["orientation_oracle"]["shared_with"] == "oracle-orientation"
    prepared = pipeline.prepare(OBJECT, 0, _no_take())
    try:
        alone = pipeline.run_method(prepared, "oracle").to_json()
    finally:
        prepared.close()
    assert alone["handover"]["orientation_oracle"]["shared_with"] is None
    assert after["timings_s"]["orientation"] < 0.5 * alone["timings_s"]["orientation"]
    assert (
        alone["handover"]["orientation"]["T_world_obj"]
        == (after["handover"]["orientation"]["T_world_obj"])
    )
    _assert_same(alone, after, "oracle alone vs after oracle-orientation")
