"""A method's own contacts (`Prepared.contact_cluster`): the prepared cluster for the prepared
rule, the method's ``contacts.rule`` applied to the same predicted probabilities otherwise,
and the receiver-first steps' object knowledge built from the cluster the method asks for
(not from the prepared one). Hand-built box grid with known probabilities; no simulator."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from contacthandover.config import PipelineConfig
from contacthandover.delivery.orientation import to_object_frame
from contacthandover.perception.grid import ObjectGrid
from contacthandover.pipeline import Prepared
from contacthandover.pipeline.prepared import rule_cluster
from contacthandover.pipeline.receiver_steps import knowledge
from contacthandover.voxelgrid import frame_cube, surface_of

HALF_M = np.array([0.10, 0.03, 0.03])  # a 20 x 6 x 6 cm box along x


def _box_grid() -> ObjectGrid:
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    frame = frame_cube(corners * HALF_M + [0.0, 0.0, 0.8])
    centres = frame.indices_to_points(np.argwhere(np.ones((frame.resolution,) * 3, bool)))
    r = frame.resolution
    inside = np.all(np.abs(centres - [0.0, 0.0, 0.8]) <= HALF_M, axis=1).reshape(r, r, r)
    surface = surface_of(inside)
    ijk = np.argwhere(surface)
    pts = frame.indices_to_points(ijk)
    d = (pts - [0.0, 0.0, 0.8]) / HALF_M  # outward normal: the face nearest the point
    normals = np.zeros_like(pts)
    axis = np.argmax(np.abs(d), axis=1)
    normals[np.arange(len(pts)), axis] = np.sign(d[np.arange(len(pts)), axis])
    return ObjectGrid(
        inside, surface, frame, ijk, pts, normals, np.zeros(inside.shape, np.float32), (), ()
    )


def _prepared() -> tuple[Prepared, ObjectGrid]:
    """A bare `Prepared` of the box: a small sure patch (0.9) at the -x end, the +x half
    diffuse (0.4, below the 0.475 threshold) and the rest unlikely (0.02). The threshold rule
    marks the patch; the expected share (the summed probability, about 0.4 x the half) marks
    the patch and most of the +x half, whose cluster is the largest."""
    grid = _box_grid()
    prob = np.full(grid.occupancy.shape, 0.02, np.float32)
    x = grid.points_world[:, 0]
    ijk = grid.surface_ijk
    half = x > 0.0
    patch = x < -0.085
    prob[tuple(ijk[half].T)] = 0.4
    prob[tuple(ijk[patch].T)] = 0.9
    config = PipelineConfig()
    prepared = Prepared.__new__(Prepared)
    prepared.object_name, prepared.config, prepared.grid = "box", config, grid
    prepared.contact_prob = prob
    prepared.surface_contacts, prepared.cluster = rule_cluster(
        grid, prob, config.contacts, config.cluster
    )
    prepared.variants, prepared.receiver_cache = {}, {}
    prepared.T_world_obj_rest, prepared.ground_truth = np.eye(4), None
    prepared.world = SimpleNamespace(robot=SimpleNamespace(gripper_geometry=None))
    return prepared, grid


def test_each_rule_gets_its_own_cluster_of_the_same_probabilities():
    prepared, _ = _prepared()
    base = prepared.config.contacts
    assert prepared.contact_cluster() is prepared.cluster
    assert prepared.contact_cluster(base) is prepared.cluster
    assert prepared.cluster.centroid_world[0] < -0.08  # the sure patch at -x
    share = dataclasses.replace(base, rule="expected_share")
    cluster = prepared.contact_cluster(share)
    assert cluster is not prepared.cluster
    assert cluster.centroid_world[0] > 0.0  # the diffuse +x half
    assert cluster.contact_rule["rule"] == "expected_share"
    assert prepared.contact_cluster(share) is cluster  # once per (object, seed)
    direct = rule_cluster(prepared.grid, prepared.contact_prob, share, prepared.config.cluster)[1]
    np.testing.assert_array_equal(cluster.points_world, direct.points_world)
    record = prepared.cluster_record(share)
    assert record["cluster"]["source"] == "predicted"
    assert record["cluster"]["n_points"] == len(cluster)


def test_another_contact_model_is_refused_not_read_as_the_prepared_one():
    from contacthandover.errors import InputError

    prepared, _ = _prepared()
    other = dataclasses.replace(prepared.config.contacts, model="heldout")
    with pytest.raises(InputError, match="contacts.model 'heldout' differs"):
        prepared.contact_cluster(other)


def test_receiver_knowledge_reads_the_methods_cluster():
    """ours+'s delivery and its variants plan with the contacts of their own config: the
    knowledge of another rule holds that rule's cluster, the default one the prepared one."""
    prepared, _ = _prepared()
    base = prepared.config.contacts
    share = dataclasses.replace(base, rule="expected_share")
    plain, other = knowledge(prepared, base), knowledge(prepared, share)
    assert knowledge(prepared) is plain
    np.testing.assert_allclose(
        plain.points_obj, to_object_frame(np.eye(4), prepared.cluster.points_world)
    )
    np.testing.assert_allclose(
        other.points_obj,
        to_object_frame(np.eye(4), prepared.contact_cluster(share).points_world),
    )
    assert len(other.points_obj) != len(plain.points_obj)


def test_the_share_method_asks_for_its_rule():
    from contacthandover import methods

    cfg = methods.get("ours+share").config()
    plus = methods.get("ours+").config()
    assert cfg.contacts.rule == "expected_share" and plus.contacts.rule == "threshold"
    assert cfg.orientation == plus.orientation and cfg.receiver_plan == plus.receiver_plan


@pytest.mark.parametrize("rule", ["threshold", "expected_f1"])
def test_rule_cluster_records_its_rule(rule):
    prepared, grid = _prepared()
    c = dataclasses.replace(prepared.config.contacts, rule=rule)
    _, cluster = rule_cluster(grid, prepared.contact_prob, c, prepared.config.cluster)
    assert cluster.contact_rule["rule"] == rule


def test_the_receiver_first_delivery_plans_with_the_methods_contacts(monkeypatch):
    """`orient_for_receiver` hands the planner the knowledge of the episode's own contacts
    config (an oracle's majority map, another rule), not the prepared cluster's: the bug that
    made `oracle-contacts+` plan with the predicted cluster until git 07f7886."""
    import contacthandover.delivery.receiver_plan as receiver_plan
    from contacthandover import methods
    from contacthandover.pipeline import receiver_steps

    asked, planned = [], []
    monkeypatch.setattr(
        receiver_steps, "knowledge", lambda prepared, contacts=None: asked.append(contacts) or "K"
    )
    monkeypatch.setattr(receiver_steps, "_receiver", lambda world, position: "receiver")
    monkeypatch.setattr(
        receiver_plan, "plan_delivery", lambda k, *args: planned.append(k) or SimpleNamespace()
    )
    for name in ("oracle-contacts+", "ours+share"):
        cfg = methods.get(name).config()
        cfg = dataclasses.replace(
            cfg, receiver_plan=dataclasses.replace(cfg.receiver_plan, collision_free_pose=False)
        )
        ep = SimpleNamespace(
            prepared=None,
            config=cfg,
            world=SimpleNamespace(robot=SimpleNamespace(gripper_opening_m=lambda: 0.05)),
            position=SimpleNamespace(position_world=np.zeros(3)),
            carried=SimpleNamespace(execution=SimpleNamespace(T_obj_gripper=np.eye(4))),
            fields={"handover": {}},
        )
        receiver_steps.orient_for_receiver(ep, reachable=object())
        assert asked[-1] is cfg.contacts and planned[-1] == "K"
