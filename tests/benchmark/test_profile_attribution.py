"""benchmarks/profile_sweep: PyBullet time is charged to the stage that ran it, the shared
``world`` apart from the episode's ``world``, and never above 100 % of a stage."""

from __future__ import annotations

import inspect
import time

import pybullet as pb
from benchmarks.profile_sweep import Phase, Profile, PybulletTracer, pybullet_share

import contacthandover.pipeline as pipeline
from contacthandover.pipeline.prepared import StageTimer


def test_world_stages_are_charged_apart_and_at_most_their_time(monkeypatch):
    timer = StageTimer()

    def fake_prepare(object_name, seed, config=None):
        with timer("world"):
            pb.getNumBodies(physicsClientId=c)
            time.sleep(0.01)
        pb.getNumBodies(physicsClientId=c)  # outside every stage

    monkeypatch.setattr(pipeline, "prepare", fake_prepare)
    phase = Phase()
    tracer = PybulletTracer(phase)
    c = pb.connect(pb.DIRECT)
    tracer.install()
    phase.install()
    try:
        assert "config" in inspect.signature(pipeline.prepare).parameters
        pipeline.prepare("mug", 0)
        shared_s = timer.seconds["world"]
        timer.seconds.clear()
        with timer("world"):  # an episode's world
            for _ in range(3):
                pb.getNumBodies(physicsClientId=c)
        episode_s = timer.seconds["world"]
    finally:
        phase.uninstall()
        tracer.uninstall()
        pb.disconnect(c)
    assert pipeline.prepare is fake_prepare
    assert tracer.calls[("shared_world", "getNumBodies")] == 1
    assert tracer.calls[("prepare (untimed)", "getNumBodies")] == 1
    assert tracer.calls[("world", "getNumBodies")] == 3
    profile = Profile()
    profile.stages["shared_world"].append(shared_s)
    profile.stages["world"].append(episode_s)
    share = pybullet_share(tracer, profile)
    assert set(share) == {"shared_world", "world"}
    assert 0 < share["shared_world"] < 0.5  # the sleep is not PyBullet
    assert 0 < share["world"] <= 1.0


def test_a_pybullet_call_inside_a_traced_one_counts_once():
    tracer = PybulletTracer()
    c = pb.connect(pb.DIRECT)
    tracer.install()
    inner = pb.getNumBodies

    def outer(**kwargs):  # a wrapper calling the module again, as a recorder would
        return inner(**kwargs)

    wrapped = tracer._wrap("outer", outer, StageTimer.active)
    try:
        wrapped(physicsClientId=c)
    finally:
        tracer.uninstall()
        pb.disconnect(c)
    assert tracer.calls == {("episode (untimed)", "outer"): 1}
