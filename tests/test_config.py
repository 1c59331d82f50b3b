"""The one pipeline config: JSON round trip, nested command-line flags reaching their stage,
the short aliases replacing only their field, and readable errors."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from contacthandover.config import (
    PipelineConfig,
    config_diff,
    config_from_json,
    config_sha256,
    config_to_json,
    first_difference,
    flatten,
    read_config_json,
    write_config_json,
)
from contacthandover.errors import InputError
from contacthandover.grasping.rerank import RerankConfig, rank_from_scores


def _non_default() -> PipelineConfig:
    base = PipelineConfig()
    return dataclasses.replace(
        base,
        position=dataclasses.replace(base.position, alpha=0.7),
        rerank=dataclasses.replace(base.rerank, lam=0.3, rank_by="score"),
        contacts=dataclasses.replace(base.contacts, data=Path("/tmp/maps"), threshold=0.6),
        capture=dataclasses.replace(
            base.capture, low=dataclasses.replace(base.capture.low, ring_heights_m=(0.1, 0.2))
        ),
        orientation=dataclasses.replace(base.orientation, mode="random", widen_step_deg=None),
    )


@pytest.mark.parametrize("config", [PipelineConfig(), _non_default()], ids=["base", "changed"])
def test_config_json_round_trip(tmp_path, config):
    """config.json -> PipelineConfig -> the same config.json, byte for byte."""
    first = write_config_json(config, tmp_path / "a" / "config.json")
    back = read_config_json(first)
    assert back == config
    second = write_config_json(back, tmp_path / "b" / "config.json")
    assert first.read_text() == second.read_text()
    assert config_sha256(back) == config_sha256(config)
    data = json.loads(first.read_text())  # strict JSON: inf is spelled "inf"
    assert data["rerank"]["ray_max_m"] == "inf" and math.isinf(back.rerank.ray_max_m)
    assert isinstance(back.capture.low.ring_heights_m, tuple)


def test_config_tree_holds_every_stage():
    tree = config_to_json(PipelineConfig())
    for stage in (
        "world",
        "capture",
        "tsdf",
        "cloud",
        "contacts",
        "cluster",
        "grasp_net",
        "grasp_filter",
        "rerank",
        "grasp",
        "motion",
        "position",
        "orientation",
        "visibility",
    ):
        assert isinstance(tree[stage], dict), stage
    assert tree["world"]["receiver"]["height_m"] == pytest.approx(1.70)
    assert "max_grasp_attempts" not in tree  # the one setting is grasp.max_attempts
    assert tree["grasp"]["max_attempts"] == 10
    assert tree["cluster"]["threshold"] is None  # derived at run time, recorded as such


def test_bad_config_json_names_the_field():
    tree = config_to_json(PipelineConfig())
    tree["rerank"]["lamda"] = 0.3
    with pytest.raises(InputError, match=r"rerank\.lamda is not a setting"):
        config_from_json(tree)
    tree = config_to_json(PipelineConfig())
    tree["position"]["alpha"] = "high"
    with pytest.raises(InputError, match=r"position\.alpha"):
        config_from_json(tree)
    tree = config_to_json(PipelineConfig())
    tree["rerank"]["rank_by"] = "best"
    with pytest.raises(InputError, match=r"rerank\.rank_by"):
        config_from_json(tree)


def test_diff_and_first_difference():
    a, b = PipelineConfig(), _non_default()
    diff = config_diff(b, a)
    assert diff["position.alpha"] == 0.7 and diff["rerank.lam"] == 0.3
    assert "position.step_deg" not in diff
    assert first_difference(config_to_json(a), config_to_json(a)) is None
    assert first_difference(config_to_json(a), config_to_json(b)) == list(diff)[0]
    assert set(diff) <= set(flatten(config_to_json(a)))


def _captured_config(monkeypatch, argv):
    """Run the handover command up to `prepare` and return the config it was handed."""
    from contacthandover import pipeline
    from contacthandover.cli import main
    from contacthandover.errors import ContactHandoverError

    seen = {}

    class Stop(ContactHandoverError):
        pass

    def fake_prepare(object_name, seed, config=None, out_dir=None):
        seen["config"] = config
        raise Stop("stop here")

    monkeypatch.setattr(pipeline, "prepare", fake_prepare)
    assert main(argv) == 2
    return seen["config"]


def test_nested_flags_reach_the_config(monkeypatch, tmp_path):
    cfg = _captured_config(
        monkeypatch,
        [
            "handover",
            "--object",
            "mug",
            "--out",
            str(tmp_path),
            "--pipeline.position.alpha",
            "0.7",
            "--pipeline.rerank.lam",
            "0.3",
            "--pipeline.grasp.max-attempts",
            "4",
            "--pipeline.world.receiver.height-m",
            "1.8",
        ],
    )
    base = PipelineConfig()
    assert cfg.position.alpha == 0.7 and cfg.rerank.lam == 0.3
    assert cfg.grasp.max_attempts == 4 and cfg.world.receiver.height_m == 1.8
    assert set(config_diff(cfg, base)) == {
        "position.alpha",
        "rerank.lam",
        "grasp.max_attempts",
        "world.receiver.height_m",
    }


def test_alpha_alias_keeps_the_other_position_fields(monkeypatch, tmp_path):
    cfg = _captured_config(
        monkeypatch,
        [
            "handover",
            "--object",
            "mug",
            "--out",
            str(tmp_path),
            "--pipeline.position.step-deg",
            "10",
            "--alpha",
            "0.6",
        ],
    )
    assert cfg.position.alpha == 0.6 and cfg.position.step_deg == 10.0
    assert set(config_diff(cfg, PipelineConfig())) == {"position.alpha", "position.step_deg"}


def test_rerank_settings_reach_the_ranking():
    """The stage computes C with the configured λ and orders by the configured key."""
    from contacthandover.pipeline import Prepared

    S = np.array([0.9, 0.8, 0.5])
    O = np.array([0.8, 0.0, 0.1])
    base = RerankConfig()
    prepared = Prepared.__new__(Prepared)
    prepared.config, prepared.cluster = PipelineConfig(), None  # the prepared contacts
    prepared.rankings = {base: rank_from_scores(S, O, base)}
    r = prepared.ranking(RerankConfig(lam=0.3))
    np.testing.assert_allclose(r.C, 0.3 * S - 0.7 * O)
    assert r.order.tolist() == [1, 2, 0]
    assert prepared.ranking(RerankConfig(rank_by="score")).order.tolist() == [0, 1, 2]


def test_position_config_reaches_the_position_stage(monkeypatch):
    """`_position_step` hands the method's PositionConfig (with --pipeline.position.alpha)
    to the delivery stage unchanged."""
    from types import SimpleNamespace

    from contacthandover import pipeline

    seen = {}

    def fake_position(human, mass, config):
        seen["config"] = config
        return SimpleNamespace(to_json=lambda: {"position_world": [0, 0, 1]})

    monkeypatch.setattr(pipeline.steps, "handover_position", fake_position)
    cfg = dataclasses.replace(
        PipelineConfig(),
        position=dataclasses.replace(PipelineConfig().position, alpha=0.7, step_deg=10.0),
    )
    world = SimpleNamespace(human_model=lambda: None, obj=SimpleNamespace(mass_kg=0.2))
    ep = pipeline.Episode(
        prepared=SimpleNamespace(world=world),
        method="ours",
        config=cfg,
        rng=np.random.default_rng(0),
        timer=pipeline.StageTimer(),
        fields={},
    )
    pipeline.steps.position_step(ep)
    assert seen["config"] is cfg.position
    assert ep.fields["handover"]["alpha"] == 0.7
