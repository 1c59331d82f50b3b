"""The benchmark machinery with the fake episode module (tests/benchmark/fake_episodes.py):
completeness, shared prepare, kill-and-resume, errors, and the Ray executor."""

from __future__ import annotations

import importlib.util
import json
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest

from contacthandover.benchmark import (
    BenchmarkIncomplete,
    load_episode_module,
    parse_seeds,
    run_benchmark,
)
from contacthandover.benchmark.episodes import episode_key, read_episodes
from contacthandover.errors import CheckpointError, InputError
from contacthandover.report.tables import write_report

FAKE = str(Path(__file__).with_name("fake_episodes.py"))
fake = load_episode_module(FAKE)  # by path, as the benchmark loads it
REPO = Path(__file__).resolve().parents[2]


def lines_of(out_dir: Path) -> list[dict]:
    return [json.loads(x) for x in (out_dir / "episodes.jsonl").read_text().splitlines()]


def check_complete(out_dir: Path, objects, seeds, methods=fake.METHODS) -> list[dict]:
    """Every wanted key exactly once, each with the fake module's expected scores, and the
    methods of one (object, seed) sharing one prepare."""
    records = lines_of(out_dir)
    keys = Counter(episode_key(r) for r in records)
    wanted = {(o, s, m) for o in objects for s in seeds for m in methods}
    assert set(keys) == wanted, f"missing {wanted - set(keys)}, extra {set(keys) - wanted}"
    assert max(keys.values()) == 1, f"duplicated: {[k for k, n in keys.items() if n > 1]}"
    tokens: dict = {}
    for r in records:
        exp = fake.expected(r["object"], r["seed"], r["method"])
        got = {k: r[k] for k in exp}
        assert got == pytest.approx(exp), (episode_key(r), got, exp)
        tokens.setdefault((r["object"], r["seed"]), set()).add(r["prepared_token"])
    return records, tokens


@pytest.fixture(autouse=True)
def _fast(monkeypatch):
    monkeypatch.setenv("FAKE_EPISODE_SLEEP_S", "0.01")
    monkeypatch.setenv("FAKE_PREPARE_SLEEP_S", "0.01")


def test_small_benchmark_two_objects_one_seed_five_methods(tmp_path):
    s = run_benchmark(
        "obj_a,obj_c",
        "0",
        "all",
        out_dir=tmp_path,
        executor="serial",
        episode_module=FAKE,
        progress=False,
        on_finish=write_report,  # what the benchmark command hands it
    )
    assert (s.episodes_total, s.written, s.failures, s.done_before) == (10, 10, 1, 0)
    records, tokens = check_complete(tmp_path, ["obj_a", "obj_c"], [0])
    assert all(len(t) == 1 for t in tokens.values())  # prepare once per (object, seed)
    failed = [r for r in records if r["failure"]]
    assert [episode_key(r) for r in failed] == [("obj_c", 0, "a4")]
    assert failed[0]["visibility"] == 0.0  # the reported 0.9 was zeroed
    for name in ("table.md", "table.csv", "per_object.csv", "methods.png", "run.json"):
        assert (tmp_path / name).exists()
    run = json.loads((tmp_path / "run.json").read_text())["runs"][-1]
    assert run["status"] == "complete" and run["episodes_written"] == 10
    assert run["versions"]["numpy"] and "commit" in run["git"]


def test_local_process_pool_shares_prepare_and_is_complete(tmp_path):
    objects, seeds = ["obj_a", "obj_b", "obj_c"], [0, 1]
    s = run_benchmark(
        objects,
        seeds,
        "all",
        out_dir=tmp_path,
        workers=2,
        executor="local",
        episode_module=FAKE,
        progress=False,
    )
    assert s.written == 30
    _, tokens = check_complete(tmp_path, objects, seeds)
    assert len(tokens) == 6 and all(len(t) == 1 for t in tokens.values())
    assert len({r["bench"]["worker_pid"] for r in lines_of(tmp_path)}) >= 1
    assert all(r["bench"]["worker_pid"] != os.getpid() for r in lines_of(tmp_path))


def test_resume_skips_done_and_tolerates_truncated_last_line(tmp_path):
    run_benchmark(
        "obj_a,obj_b",
        "0",
        "all",
        out_dir=tmp_path,
        executor="serial",
        episode_module=FAKE,
        progress=False,
    )
    with open(tmp_path / "episodes.jsonl", "a") as f:
        f.write('{"object": "obj_b", "seed": 1, "meth')  # a kill mid-line
    s = run_benchmark(
        "obj_a,obj_b",
        "0-1",
        "all",
        out_dir=tmp_path,
        executor="serial",
        episode_module=FAKE,
        progress=False,
    )
    assert (s.done_before, s.written) == (10, 10)
    check_complete(tmp_path, ["obj_a", "obj_b"], [0, 1])
    s = run_benchmark(
        "obj_a,obj_b",
        "0-1",
        "all",
        out_dir=tmp_path,
        executor="serial",
        episode_module=FAKE,
        progress=False,
    )
    assert s.written == 0 and len(lines_of(tmp_path)) == 20
    assert len(json.loads((tmp_path / "run.json").read_text())["runs"]) == 3


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie that nobody reaps still answers kill(0): check its state
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


def test_kill_and_resume_loses_and_duplicates_nothing(tmp_path):
    objects, seeds = ["obj_a", "obj_b", "obj_c"], [0, 1, 2]
    cmd = [
        sys.executable,
        "-m",
        "contacthandover.cli",
        "benchmark",
        "--out",
        str(tmp_path),
        "--episode-module",
        FAKE,
        "--objects",
        ",".join(objects),
        "--seeds",
        "0-2",
        "--workers",
        "2",
        "--no-progress",
    ]
    env = {**os.environ, "FAKE_EPISODE_SLEEP_S": "0.15", "FAKE_PREPARE_SLEEP_S": "0.05"}
    store = tmp_path / "episodes.jsonl"
    proc = subprocess.Popen(
        cmd, env=env, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline and proc.poll() is None:
        if store.exists() and store.read_text().count("\n") >= 6:
            break
        time.sleep(0.05)
    assert proc.poll() is None, f"finished or died before the kill: {proc.stderr.read()[-500:]}"
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    proc.stderr.close()
    first = read_episodes(store)
    assert 6 <= len(first) < 45, "the kill must interrupt the run"
    # the killed run's workers notice their parent is gone and exit
    pids = {r["bench"]["worker_pid"] for r in first}
    deadline = time.monotonic() + 15
    while any(_pid_alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(_pid_alive(p) for p in pids), "orphaned worker processes"

    done = subprocess.run(cmd, env=env, cwd=REPO, capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr[-2000:]
    assert f"{len(first)} already on file" in done.stdout
    check_complete(tmp_path, objects, seeds)
    assert len(store.read_text().splitlines()) == 45
    runs = json.loads((tmp_path / "run.json").read_text())["runs"]
    assert [r["status"] for r in runs] == ["running", "complete"]  # the first was killed


def test_prepare_exception_becomes_failed_episodes(tmp_path, monkeypatch):
    monkeypatch.setenv("FAKE_PREPARE_RAISES", "obj_b")
    s = run_benchmark(
        "obj_a,obj_b",
        "0",
        "ours,a1",
        out_dir=tmp_path,
        executor="serial",
        episode_module=FAKE,
        progress=False,
    )
    assert (s.written, s.failures) == (4, 2)
    bad = [r for r in lines_of(tmp_path) if r["object"] == "obj_b"]
    assert all(
        r["failure"] == "error: prepare: RuntimeError: no point cloud for obj_b" for r in bad
    )
    assert all(r["success"] is False and "traceback" in r["bench"] for r in bad)


def test_retry_errors_reruns_exceptions_only(tmp_path, monkeypatch):
    monkeypatch.setenv("FAKE_PREPARE_RAISES", "obj_b")
    run_benchmark(
        "obj_b,obj_c",
        "0",
        "all",
        out_dir=tmp_path,
        executor="serial",
        episode_module=FAKE,
        progress=False,
    )
    monkeypatch.delenv("FAKE_PREPARE_RAISES")  # "the bug is fixed"
    s = run_benchmark(
        "obj_b,obj_c",
        "0",
        "all",
        out_dir=tmp_path,
        executor="serial",
        episode_module=FAKE,
        progress=False,
    )
    assert s.written == 0  # a plain resume keeps the errors
    s = run_benchmark(
        "obj_b,obj_c",
        "0",
        "all",
        out_dir=tmp_path,
        executor="serial",
        episode_module=FAKE,
        progress=False,
        retry_errors=True,
    )
    assert s.written == 5  # obj_b's five; obj_c/a4's honest failure is kept
    records, _ = check_complete(tmp_path, ["obj_b", "obj_c"], [0])
    assert len(records) == 10


@pytest.mark.parametrize("executor", ["serial", "local"])
def test_missing_checkpoint_stops_the_run(tmp_path, monkeypatch, executor):
    monkeypatch.setenv("FAKE_CHECKPOINT_MISSING", "obj_a")
    with pytest.raises(CheckpointError, match="checkpoint missing"):
        run_benchmark(
            "obj_a,obj_b",
            "0",
            "all",
            out_dir=tmp_path,
            workers=1,
            executor=executor,
            episode_module=FAKE,
            progress=False,
        )
    assert all(r["object"] != "obj_a" for r in read_episodes(tmp_path / "episodes.jsonl"))
    status = json.loads((tmp_path / "run.json").read_text())["runs"][-1]["status"]
    assert status.startswith("aborted: contact-model checkpoint missing")


def test_dead_worker_is_reported_and_resumed(tmp_path, monkeypatch):
    monkeypatch.setenv("FAKE_CRASH_OBJECT", "obj_b")
    with pytest.raises(BenchmarkIncomplete, match="rerun the same command"):
        run_benchmark(
            "obj_a,obj_b",
            "0",
            "all",
            out_dir=tmp_path,
            workers=1,
            executor="local",
            episode_module=FAKE,
            progress=False,
        )
    partial = read_episodes(tmp_path / "episodes.jsonl")
    assert all(r["object"] != "obj_b" for r in partial)
    assert json.loads((tmp_path / "run.json").read_text())["runs"][-1]["status"] == "incomplete"
    monkeypatch.delenv("FAKE_CRASH_OBJECT")
    run_benchmark(
        "obj_a,obj_b",
        "0",
        "all",
        out_dir=tmp_path,
        workers=1,
        executor="local",
        episode_module=FAKE,
        progress=False,
    )
    check_complete(tmp_path, ["obj_a", "obj_b"], [0])


def test_bad_configuration_gives_one_line_errors(tmp_path):
    if importlib.util.find_spec("contacthandover.pipeline") is None:
        with pytest.raises(InputError, match="--episode-module"):
            load_episode_module("contacthandover.pipeline")
    with pytest.raises(InputError, match="cannot be imported"):
        load_episode_module("no_such_module_xyz")
    lacking = tmp_path / "lacking.py"
    lacking.write_text("def prepare(o, s):\n    return None\n")
    with pytest.raises(InputError, match="lacks run_method"):
        load_episode_module(str(lacking))
    with pytest.raises(InputError, match="unknown methods a9"):
        run_benchmark("obj_a", "0", "ours,a9", out_dir=tmp_path, episode_module=FAKE)
    with pytest.raises(InputError, match="unknown objects mug"):
        run_benchmark("mug", "0", "ours", out_dir=tmp_path, episode_module=FAKE)
    with pytest.raises(InputError, match="bad seed list"):
        parse_seeds("4-1")
    assert parse_seeds("0-2,7") == (0, 1, 2, 7)
    run_benchmark(
        "obj_a",
        "0",
        "ours",
        out_dir=tmp_path / "r",
        executor="serial",
        episode_module=FAKE,
        progress=False,
    )
    other = tmp_path / "other.py"
    other.write_text(Path(FAKE).read_text())
    with pytest.raises(InputError, match="holds episodes of episode module"):
        run_benchmark("obj_a", "0", "ours", out_dir=tmp_path / "r", episode_module=str(other))


def test_ray_executor_on_local_two_cpu_cluster(tmp_path, monkeypatch):
    try:
        import ray
    except ImportError:
        pytest.skip("ray is not installed: pip install '.[ray]' to test --executor ray")
    monkeypatch.setenv("FAKE_CHECKPOINT_MISSING", "obj_f")  # the workers inherit it
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        objects = ["obj_a", "obj_c"]
        s = run_benchmark(
            objects,
            "0-1",
            "all",
            out_dir=tmp_path,
            executor="ray",
            episode_module=FAKE,
            progress=False,
        )
        assert s.written == 20
        _, tokens = check_complete(tmp_path, objects, [0, 1])
        assert all(len(t) == 1 for t in tokens.values())
        assert ray.is_initialized()  # a cluster it did not start is left running
        with pytest.raises(CheckpointError, match="checkpoint missing"):
            run_benchmark(
                "obj_f",
                "0",
                "all",
                out_dir=tmp_path / "broken",
                executor="ray",
                episode_module=FAKE,
                progress=False,
            )
    finally:
        ray.shutdown()


@pytest.mark.slow
@pytest.mark.sim
def test_small_real_benchmark_two_objects_one_seed_five_methods(tmp_path):
    """The real pipeline (contacthandover.pipeline) end to end through the benchmark. The
    receiver's take reading is off: nothing here checks it (it took over half of each
    episode: tests/metrics/test_take.py and the ours+take episode test cover it), and the
    run's config is then the one passed, not the default."""
    if importlib.util.find_spec("contacthandover.pipeline") is None:
        pytest.skip("contacthandover.pipeline does not exist yet (the episode function)")
    import dataclasses

    from contacthandover.assets import benchmark_objects
    from contacthandover.config import PipelineConfig

    base = PipelineConfig()
    config = dataclasses.replace(base, take=dataclasses.replace(base.take, enabled=False))
    objects = list(benchmark_objects()[:2])
    s = run_benchmark(
        objects,
        "0",
        "paper,ablation",
        out_dir=tmp_path,
        workers=2,
        progress=False,
        on_finish=write_report,
        config=config,
    )
    records = read_episodes(tmp_path / "episodes.jsonl")
    assert s.written == 10 and len(records) == 10
    keys = {episode_key(r) for r in records}
    assert keys == {(o, 0, m) for o in objects for m in ("ours", "a1", "a2", "a3", "a4")}
    for r in records:
        assert 0.0 <= r["visibility"] <= 1.0 and 0.0 <= r["reachability"] <= 1.0
        assert r["success"] == (r["visibility"] > 0.5 and r["reachability"] > 0.5)
        assert r["failure"] is None or r["visibility"] == 0.0
        assert not str(r["failure"] or "").startswith("error:"), r["failure"]
        assert len(r["config_sha256"]) == 64
        assert r["take"] is None  # the reading is off: the config reached the workers
    assert (tmp_path / "table.md").exists()
    from contacthandover.benchmark import episode_dir_name
    from contacthandover.config import read_config_json

    assert read_config_json(tmp_path / "config.json") == config
    for o in objects:  # one capture definition: scene.json records the fused cameras
        folder = tmp_path / "episodes" / episode_dir_name(o, 0)
        scene = json.loads((folder / "scene.json").read_text())
        capture = json.loads((folder / "capture.json").read_text())
        assert len(capture["cameras"]) == 16
        assert scene["cameras"]["capture"] == capture["cameras"]
        assert read_config_json(folder / "config.json") == config


CONFIG_FAKE = str(Path(__file__).with_name("config_episodes.py"))


def _alpha_config(alpha: float):
    import dataclasses

    from contacthandover.config import PipelineConfig

    base = PipelineConfig()
    return dataclasses.replace(base, position=dataclasses.replace(base.position, alpha=alpha))


def test_workers_receive_the_resolved_config_and_resume_refuses_another(tmp_path):
    from contacthandover.config import config_sha256, config_to_json, read_config_json

    cfg = _alpha_config(0.7)
    run_benchmark(
        "obj_a,obj_b",
        "0",
        "ours,a1,a4",
        out_dir=tmp_path,
        workers=2,
        episode_module=CONFIG_FAKE,
        progress=False,
        config=cfg,
    )
    records = read_episodes(tmp_path / "episodes.jsonl")
    assert len(records) == 6
    assert {r["alpha"] for r in records} == {0.7}  # through the pickled task to the workers
    by = {r["method"]: r for r in records}
    assert by["a1"]["rank_by"] == "score" and by["a4"]["orientation_mode"] == "keep"
    assert by["ours"]["config_sha256"] == config_sha256(cfg)
    assert read_config_json(tmp_path / "config.json") == cfg
    run_doc = json.loads((tmp_path / "run.json").read_text())
    assert run_doc["pipeline"] == config_to_json(cfg) == run_doc["runs"][-1]["pipeline"]
    # the same config resumes (nothing to do); another one is refused, naming the field
    s = run_benchmark(
        "obj_a,obj_b", "0", "ours,a1,a4", out_dir=tmp_path, workers=1,
        episode_module=CONFIG_FAKE, progress=False, config=cfg,
    )  # fmt: skip
    assert s.written == 0 and s.done_before == 6
    with pytest.raises(InputError, match=r"position\.alpha is 0\.7 there, 0\.5 now"):
        run_benchmark(
            "obj_a,obj_b", "0", "ours,a1,a4,a2", out_dir=tmp_path, workers=1,
            episode_module=CONFIG_FAKE, progress=False,
            config=_alpha_config(0.5),
        )  # fmt: skip
    assert len(read_episodes(tmp_path / "episodes.jsonl")) == 6


def test_a_running_benchmark_holds_its_folder(tmp_path):
    import os
    import socket
    import subprocess
    import sys

    from contacthandover.benchmark import LOCK_FILENAME, FolderLock

    lock = tmp_path / LOCK_FILENAME
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        host = socket.gethostname()
        lock.write_text(json.dumps({"pid": holder.pid, "host": host, "since": "now"}))
        with pytest.raises(InputError, match=rf"in use by a running benchmark \(pid {holder.pid}"):
            run_benchmark(
                "obj_a", "0", "ours", out_dir=tmp_path, workers=1, episode_module=FAKE,
                executor="serial", progress=False,
            )  # fmt: skip
        assert not (tmp_path / "episodes.jsonl").exists()  # nothing written twice
    finally:
        holder.kill()
        holder.wait()
    # the holder is gone: the lock is taken over, and released at the end
    s = run_benchmark(
        "obj_a", "0", "ours", out_dir=tmp_path, workers=1, episode_module=FAKE,
        executor="serial", progress=False,
    )  # fmt: skip
    assert s.written == 1 and not lock.exists()
    with FolderLock(tmp_path) as held:
        assert json.loads(lock.read_text())["pid"] == os.getpid() and held.held
    assert not lock.exists()


def test_resume_refuses_episodes_from_another_checkpoint_under_the_same_name(tmp_path):
    from contacthandover.benchmark.tasks import load_episode_module

    module = load_episode_module(CONFIG_FAKE)
    kw = dict(
        out_dir=tmp_path, workers=1, episode_module=CONFIG_FAKE, progress=False,

    )  # fmt: skip
    run_benchmark("obj_a", "0", "ours", **kw)
    on_file = json.loads((tmp_path / "artifacts.json").read_text())
    assert on_file == {"contact_model": {"name": "all", "sha256": "ab" * 32}}
    assert json.loads((tmp_path / "run.json").read_text())["runs"][-1]["artifacts"] == on_file
    run_benchmark("obj_a", "0", "ours", **kw)  # same file: resumes
    old = module.WEIGHTS_SHA256["value"]
    module.WEIGHTS_SHA256["value"] = "cd" * 32
    try:
        with pytest.raises(InputError, match=r"another contact_model: name=all \(sha256 abab"):
            run_benchmark("obj_a", "0,1", "ours", **kw)
    finally:
        module.WEIGHTS_SHA256["value"] = old
    assert len(read_episodes(tmp_path / "episodes.jsonl")) == 1


def test_the_pipeline_names_its_contact_checkpoint_by_content():
    import hashlib

    from contacthandover import pipeline
    from contacthandover.config import PipelineConfig
    from contacthandover.contacts.voxnet import checkpoint_path

    art = pipeline.artifacts(PipelineConfig())
    assert art["contact_model"]["name"] == "all"
    digest = hashlib.sha256(checkpoint_path("all").read_bytes()).hexdigest()
    assert art["contact_model"]["sha256"] == digest
