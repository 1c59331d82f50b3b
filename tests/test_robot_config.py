"""`PipelineConfig.robot`: validated against `robot.robots`, recorded in config.json, set by
``--robot`` (the ``--receiver`` alias's model), a run recorded before the field existed
resumes as the Fetch's, and a described robot the pipeline does not drive is refused in one
line before any world is built."""

from __future__ import annotations

import dataclasses
import hashlib
import json

import pytest

from contacthandover.config import (
    PipelineConfig,
    config_sha256,
    config_to_json,
    read_config_json,
    write_config_json,
)
from contacthandover.errors import InputError


def test_the_robot_is_a_validated_field_of_the_config(tmp_path):
    base = PipelineConfig()
    assert base.robot == "fetch"
    path = write_config_json(base, tmp_path / "config.json")
    assert json.loads(path.read_text())["robot"] == "fetch"
    panda = dataclasses.replace(base, robot="panda")  # described: a valid config
    assert read_config_json(write_config_json(panda, tmp_path / "p.json")).robot == "panda"
    assert config_sha256(panda) != config_sha256(base)
    # the Fetch's config hashes as it did before the field existed (episodes' config_sha256)
    before = {k: v for k, v in config_to_json(base).items() if k != "robot"}
    del before["take"]["squeeze_at"]  # a later field of the same kind (test below)
    text = json.dumps(before, sort_keys=True, separators=(",", ":"))
    assert config_sha256(base) == hashlib.sha256(text.encode()).hexdigest()
    for bad in ("ur5", "", 3, None):
        with pytest.raises(InputError, match="is not known; use one of fetch, panda") as err:
            dataclasses.replace(base, robot=bad)
        assert "\n" not in str(err.value)


def test_a_config_json_without_the_robot_reads_as_the_fetch(tmp_path):
    tree = config_to_json(PipelineConfig())
    del tree["robot"]
    (tmp_path / "config.json").write_text(json.dumps(tree))
    assert read_config_json(tmp_path / "config.json") == PipelineConfig()


def test_a_run_recorded_before_the_field_resumes(tmp_path):
    from contacthandover.benchmark.run_record import check_or_write_config

    tree = config_to_json(PipelineConfig())
    old = {k: v for k, v in tree.items() if k != "robot"}
    (tmp_path / "config.json").write_text(json.dumps(old))
    check_or_write_config(tmp_path, tree, has_episodes=True)  # the Fetch's: accepted
    panda = config_to_json(dataclasses.replace(PipelineConfig(), robot="panda"))
    with pytest.raises(InputError, match="robot is 'fetch' there, 'panda' now"):
        check_or_write_config(tmp_path, panda, has_episodes=True)
    custom = {"threshold": 1}  # a custom episode module's tree has no robot: nothing added
    (tmp_path / "config.json").write_text(json.dumps(custom))
    check_or_write_config(tmp_path, custom, has_episodes=True)


def test_check_pipeline_robot():
    from contacthandover.robot.robots import PLAN_ROBOTS, check_pipeline_robot

    assert check_pipeline_robot("fetch") == "fetch"
    assert check_pipeline_robot("panda") == "panda"  # the handover pipeline drives both
    with pytest.raises(InputError) as err:
        check_pipeline_robot("panda", PLAN_ROBOTS, "the simulator-free plan")
    assert str(err.value) == (
        "robot 'panda' is described and loads in sim/panda.py, but the simulator-free plan "
        "drives only the fetch so far"
    )
    with pytest.raises(InputError, match="unknown robot 'x'; use one of fetch, panda"):
        check_pipeline_robot("x")


def test_the_robot_alias_replaces_only_its_field():
    from contacthandover.commands.handover import apply_aliases

    base = PipelineConfig()
    assert apply_aliases(base) == base
    assert apply_aliases(base, robot="panda") == dataclasses.replace(base, robot="panda")


def test_robot_flag_reaches_prepare(monkeypatch, tmp_path):
    from contacthandover import pipeline
    from contacthandover.cli import main

    calls = []  # the configs handed to prepare

    def stop_at_prepare(object_name, seed, config=None, out_dir=None):
        calls.append(config)
        raise InputError("stopped before the world is built")  # the command exits 2

    monkeypatch.setattr(pipeline, "prepare", stop_at_prepare)
    argv = ["handover", "--object", "mug", "--out", str(tmp_path), "--robot"]
    assert main([*argv, "fetch"]) == 2 and [c.robot for c in calls] == ["fetch"]
    assert main([*argv, "panda"]) == 2 and [c.robot for c in calls] == ["fetch", "panda"]


def test_a_nested_field_added_later_resumes_and_hashes_as_before(tmp_path):
    """``take.squeeze_at`` (a `LEGACY_DEFAULTS` entry by dotted path): a run recorded before
    it existed resumes at its old value and is refused at another; a config at the old value
    hashes as the tree without the field did."""
    from contacthandover.benchmark.run_record import check_or_write_config

    base = PipelineConfig()
    tree = config_to_json(base)
    old = json.loads(json.dumps(tree))
    del old["take"]["squeeze_at"]
    (tmp_path / "config.json").write_text(json.dumps(old))
    check_or_write_config(tmp_path, tree, has_episodes=True)  # "close": accepted
    release = dataclasses.replace(base, take=dataclasses.replace(base.take, squeeze_at="release"))
    with pytest.raises(InputError, match="take.squeeze_at is 'close' there, 'release' now"):
        check_or_write_config(tmp_path, config_to_json(release), has_episodes=True)
    before = {k: v for k, v in old.items() if k != "robot"}
    text = json.dumps(before, sort_keys=True, separators=(",", ":"))
    assert config_sha256(base) == hashlib.sha256(text.encode()).hexdigest()
    assert config_sha256(release) != config_sha256(base)
