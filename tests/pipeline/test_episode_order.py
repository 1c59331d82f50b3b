"""One episode, one answer: an episode's record does not depend on which methods ran before
it in the same (object, seed) task, and a grasp reused from the task's cache gives the same
record as one executed again."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytestmark = [pytest.mark.slow, pytest.mark.sim]

POSE_FIELDS = ("T_world_obj_at_handover", "robot_T_world_base_at_handover")
METRIC_FIELDS = ("visibility", "reachability", "success", "failure", "metric_readings")


def _outcome(record: dict) -> dict:
    """What must not depend on the order: poses, metrics, the grasp attempt log (timings
    and the bookkeeping of who shared what left out)."""
    grasp = record.get("grasp") or {}
    attempts = [{k: v for k, v in a.items() if k != "seconds"} for a in grasp.get("attempts", [])]
    out = {k: record.get(k) for k in METRIC_FIELDS}
    out["attempts"] = attempts
    out["executed_index"] = grasp.get("executed_index")
    return out


def _assert_same(a: dict, b: dict, what: str) -> None:
    for f in POSE_FIELDS:
        if a.get(f) is None or b.get(f) is None:
            assert a.get(f) is None and b.get(f) is None, (what, f)
            continue
        dev = float(np.abs(np.asarray(a[f]) - np.asarray(b[f])).max())
        assert dev <= 1e-9, f"{what}: {f} differs by {dev:.3g} m"
    assert _outcome(a) == _outcome(b), what


def _forget(prepared, everything: bool) -> None:
    """Drop the shared grasp phases (and, with `everything`, every candidate's outcome)."""
    from contacthandover.pipeline.grasp_cache import GraspCache

    prepared.carried.clear()
    if everything:
        prepared.grasp_cache = GraspCache()


def test_records_do_not_depend_on_order_or_method_set(caplog):
    import logging

    from contacthandover import pipeline
    from contacthandover.config import PipelineConfig

    base = PipelineConfig()
    config = dataclasses.replace(
        base, save_pictures=False, take=dataclasses.replace(base.take, enabled=False)
    )
    caplog.set_level(logging.INFO, logger="contacthandover.sim.grasp_execution")
    prepared = pipeline.prepare("mug", 6, config)
    try:
        # a4 first (as alone: it executes its grasps), then a1 (same grasps, reused)
        first = {m: pipeline.run_method(prepared, m).to_json() for m in ("a4", "a1")}
        _forget(prepared, everything=True)
        # the other order: a1 executes, a4 reuses a1's grasp phase
        second = {m: pipeline.run_method(prepared, m).to_json() for m in ("a1", "a4")}
        assert second["a4"]["grasp"]["shared_with"] == "a1"
        # a4 again with the shared phase dropped: its candidates' outcomes reused
        _forget(prepared, everything=False)
        executed = prepared.grasp_cache.counts["executed"]
        again = pipeline.run_method(prepared, "a4").to_json()
        assert prepared.grasp_cache.counts["executed"] == executed  # nothing re-executed
        scans = prepared.grasp_cache.counts["scans"]
    finally:
        prepared.close()
    assert first["a4"]["grasp"]["attempts"], "a4 tried no grasp"
    # the cache's kinematic scans end on purpose at an executable pre-grasp: not an error
    assert scans > 0 and not [r for r in caplog.records if "ScanStop" in r.getMessage()]
    _assert_same(first["a4"], second["a4"], "a4 alone vs after a1")
    _assert_same(first["a1"], second["a1"], "a1 after a4 vs alone")
    _assert_same(first["a4"], again, "a4 from reused candidate outcomes vs executed")
