"""The benchmark's robot axis: parsing --robots, one run folder per robot (its config's
robot), Table I with one block of columns per robot, and the flags' one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from contacthandover.benchmark.robots import parse_robots, run_robot_axis
from contacthandover.errors import InputError


def test_parse_robots():
    assert parse_robots("fetch, panda,fetch") == ["fetch", "panda"]
    for bad, words in (("", "--robots is empty"), ("fetch,ur5", "unknown robot 'ur5'")):
        with pytest.raises(InputError, match=words):
            parse_robots(bad)


def test_small_benchmark_with_a_robot_axis(tmp_path):
    """Two robots x 1 object x 2 seeds x 2 methods through the real benchmark runner (serial,
    a fake episode module): each robot in its own folder with its config, one table."""
    from contacthandover.benchmark.episodes import read_episodes
    from contacthandover.config import PipelineConfig
    from contacthandover.report.robots import robot_tables

    module = str(Path(__file__).with_name("robot_episodes.py"))
    kwargs = dict(
        out_dir=tmp_path,
        config=PipelineConfig(),
        workers=1,
        executor="serial",
        episode_module=module,
        progress=False,
    )
    robots = parse_robots("fetch,panda")
    summaries = run_robot_axis(robots, "obj_a", "0-1", "ours,a1", **kwargs)
    assert [s.written for s in summaries] == [4, 4]
    robot_tables(tmp_path, robots)
    for name in robots:
        recs = read_episodes(tmp_path / "robots" / name / "episodes.jsonl")
        assert {r["robot"] for r in recs} == {name}
        assert json.loads((tmp_path / "robots" / name / "config.json").read_text())["robot"] == name
    data = json.loads((tmp_path / "robots.json").read_text())
    rows = {k: {r["method"]: r for r in v["rows"]} for k, v in data["tables"].items()}
    assert rows["fetch"]["ours"]["success"] == 1.0 and rows["panda"]["ours"]["success"] == 0.0
    assert rows["panda"]["a1"]["reachability"] == pytest.approx(0.3)
    assert rows["panda"]["ours"]["grasp_success"] == 1.0
    assert rows["panda"]["ours"]["episode_s_median"] == 2.0
    table = (tmp_path / "robots.md").read_text()
    assert "fetch: success %" in table and "panda: success %" in table
    assert "| ours | 2 | 100.0 | 100.0 | 100.0 |" in table  # fetch: n, grasp, planning, success
    assert [s.written for s in run_robot_axis(robots, "obj_a", "0-1", "ours,a1", **kwargs)] == [
        0,
        0,
    ]  # resuming runs nothing new


def test_an_episode_that_could_not_run_records_its_robot():
    import dataclasses

    from contacthandover.benchmark.tasks import Task, run_task
    from contacthandover.config import PipelineConfig

    module = str(Path(__file__).with_name("robot_episodes.py"))
    config = dataclasses.replace(PipelineConfig(), robot="panda")
    records: list[dict] = []
    assert run_task(module, Task("broken", 0, ("ours",), None, config), records.append) == 1
    assert records[0]["failure"].startswith("error: prepare: RuntimeError")
    assert records[0]["robot"] == "panda"


@pytest.mark.parametrize(
    "args, words",
    [
        (["--robots", "fetch,ur5"], "unknown robot 'ur5'; use one of fetch, panda"),
        (["--robots", ""], "--robots is empty"),
        (["--robots", "fetch,panda", "--robot", "fetch"], "--robots excludes --robot"),
        (["--robots", "panda", "--receivers", "seated"], "--robots excludes --robot and"),
    ],
)
def test_bad_robot_flags_exit_2_with_one_line(tmp_path, capsys, args, words):
    from contacthandover.cli import main

    out = tmp_path / "out"
    assert main(["benchmark", *args, "--objects", "mug", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err
    assert not out.exists()  # refused before the run folder is made
