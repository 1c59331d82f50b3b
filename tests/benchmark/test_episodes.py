"""The episode store: fsync'ed appends, truncated-last-line tolerance, normalisation."""

from __future__ import annotations

import json

import numpy as np
import pytest

from contacthandover.benchmark.episodes import (
    EpisodeWriter,
    normalise_episode,
    read_episodes,
)
from contacthandover.errors import InputError


def rec(obj="mug", seed=0, method="ours", **kw) -> dict:
    base = {
        "object": obj,
        "seed": seed,
        "method": method,
        "visibility": 0.6,
        "reachability": 0.7,
        "success": True,
        "failure": None,
    }
    return {**base, **kw}


def test_write_then_read_round_trip(tmp_path):
    path = tmp_path / "episodes.jsonl"
    with EpisodeWriter(path) as w:
        w.write(rec(T=np.eye(4), x=np.float32(0.5), bad=float("nan")))
        w.write(rec(method="a1"))
    lines = path.read_text().splitlines()
    assert len(lines) == 2
    first = json.loads(lines[0])
    assert first["T"] == np.eye(4).tolist() and first["x"] == 0.5 and first["bad"] is None
    assert [r["method"] for r in read_episodes(path)] == ["ours", "a1"]


def test_truncated_last_line_is_tolerated_and_cut_before_appending(tmp_path):
    path = tmp_path / "episodes.jsonl"
    good = json.dumps(rec()) + "\n"
    path.write_text(good + json.dumps(rec(method="a1"))[:25])  # a kill mid-write
    assert [r["method"] for r in read_episodes(path)] == ["ours"]
    with EpisodeWriter(path) as w:
        w.write(rec(method="a2"))
    assert path.read_text().startswith(good)
    assert [r["method"] for r in read_episodes(path)] == ["ours", "a2"]
    assert len(path.read_text().splitlines()) == 2


def test_complete_last_line_without_newline_is_kept(tmp_path):
    path = tmp_path / "episodes.jsonl"
    path.write_text(json.dumps(rec()) + "\n" + json.dumps(rec(method="a1")))
    with EpisodeWriter(path) as w:
        w.write(rec(method="a2"))
    assert [r["method"] for r in read_episodes(path)] == ["ours", "a1", "a2"]


def test_corrupt_middle_line_raises_naming_it(tmp_path):
    path = tmp_path / "episodes.jsonl"
    path.write_text(json.dumps(rec()) + "\n{oops\n" + json.dumps(rec(method="a1")) + "\n")
    with pytest.raises(InputError, match="line 2"):
        read_episodes(path)


def test_duplicate_keys_count_once(tmp_path):
    path = tmp_path / "episodes.jsonl"
    path.write_text(json.dumps(rec(visibility=0.1)) + "\n" + json.dumps(rec(visibility=0.2)) + "\n")
    records = read_episodes(path)
    assert len(records) == 1 and records[0]["visibility"] == 0.2


def test_failed_episode_scores_zero_and_missing_metrics_become_failure():
    r = normalise_episode(rec(failure="dropped object"), "mug", 0, "ours")
    assert (r["visibility"], r["reachability"], r["success"]) == (0.0, 0.0, False)
    assert r["failure"] == "dropped object"
    r = normalise_episode({"visibility": 0.5}, "mug", 1, "a2")
    assert r["failure"].startswith("error: episode reported no reachability, success")
    assert (r["object"], r["seed"], r["method"], r["success"]) == ("mug", 1, "a2", False)
    r = normalise_episode(rec(success=np.bool_(True)), "mug", 0, "ours")
    assert r["success"] is True and r["failure"] is None


def test_success_follows_the_rule_not_the_report():
    r = normalise_episode(rec(visibility=0.5, reachability=0.9, success=True), "mug", 0, "ours")
    assert r["success"] is False and r["success_reported"] is True


def test_a_run_records_the_checkout_it_ran_from():
    """`git_revision` finds the checkout the package runs from (run.json's ``git``): its
    HEAD commit and whether tracked files changed. (It looked four folders up from
    `run_record.py`, one above the repository, and recorded None for every run.)"""
    import subprocess
    from pathlib import Path

    import contacthandover
    from contacthandover.benchmark import git_revision

    root = Path(contacthandover.__file__).resolve().parents[2]
    if not (root / ".git").exists():
        pytest.skip("the package does not run from a git checkout here")
    head = subprocess.run(
        ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True
    ).stdout.strip()
    info = git_revision()
    assert info["commit"] == head and len(head) == 40
    assert isinstance(info["dirty"], bool)
