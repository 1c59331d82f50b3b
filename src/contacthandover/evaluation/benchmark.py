"""The benchmark: every (object, seed, method) episode, resumable, in parallel.

**Episode module** (the extension point): any importable module, or a ``.py`` file, that
defines two functions (see `EpisodeModule`)::

    prepare(object_name: str, seed: int) -> prepared      # perception, contacts, grasps
    run_method(prepared, method: str) -> dict             # one handover, its result.json

``prepare`` runs once per (object, seed) and its result is shared by all the methods of
that pair (it never leaves the worker process, so it need not pickle); ``run_method``
returns the delivery issue's ``result.json`` fields (``visibility``, ``reachability``,
``success``, ``failure``, ``timings_s``, ``contact_source``, ...). Optional module
attributes: ``METHODS`` (the method names it accepts; default `METHODS`), ``OBJECTS``
(the objects ``all`` means; default `contacthandover.assets.benchmark_objects()`), and
``release(prepared)`` (called after the last method, e.g. to disconnect a physics
client). The default module is `contacthandover.pipeline`; ``--episode-module`` swaps in
another pipeline without touching this file.

**Units of work**: a task is one (object, seed) with the list of its methods still to run.
Workers stream each finished episode back to the parent as soon as it is done, and only
the parent appends to ``episodes.jsonl`` (`EpisodeWriter`: one fsync'ed line each), so a
kill loses at most the episodes in flight, and a rerun of the same command skips the keys
already on file. An exception inside ``prepare`` or ``run_method`` becomes a failed
episode (scores 0, ``failure`` = ``"error: ..."``, traceback tail in ``bench``); a worker
that dies records nothing for its task, which the next run re-runs.

A missing asset or checkpoint (`AssetError`, `CheckpointError` from ``prepare``) stops the
run with its one-line message instead: every episode would fail the same way.

**Executors**: ``local`` (default) a process pool started with the ``spawn`` method, one
physics client per process; ``ray`` the same tasks as Ray tasks (``pip install .[ray]``;
``ray.init(address=...)`` or a local cluster of ``workers`` CPUs); ``serial`` everything in
this process (debugging, profiling).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import importlib
import importlib.util
import json
import logging
import multiprocessing as mp
import os
import platform
import queue as queue_mod
import signal
import socket
import subprocess
import sys
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from contacthandover.errors import AssetError, CheckpointError, ContactHandoverError, InputError
from contacthandover.evaluation.episodes import (
    FILENAME,
    EpisodeWriter,
    episode_key,
    failed_episode,
    normalise_episode,
    read_episodes,
)

log = logging.getLogger(__name__)

METHODS = ("ours", "a1", "a2", "a3", "a4")
DEFAULT_EPISODE_MODULE = "contacthandover.pipeline"
EXECUTORS = ("local", "ray", "serial")


@runtime_checkable
class EpisodeModule(Protocol):
    """What the benchmark calls; a module with these two functions satisfies it."""

    def prepare(self, object_name: str, seed: int) -> Any:
        """Everything the methods share for one (object, seed): the scene, perception,
        contact and grasp prediction. Seeded by ``seed``; may hold a physics client."""

    def run_method(self, prepared: Any, method: str) -> dict:
        """One full handover with ``method`` from the shared state; its result.json dict."""


class BenchmarkIncomplete(ContactHandoverError):
    """Some episodes could not be run (a worker died); rerunning resumes them."""


@dataclass(frozen=True)
class Task:
    """One (object, seed) and the methods still to run for it."""

    object_name: str
    seed: int
    methods: tuple[str, ...]
    episode_dir: str | None = None  # per-(object, seed) folder for pictures and arrays


def episode_dir_name(object_name: str, seed: int) -> str:
    """Folder name of one (object, seed) under ``DIR/episodes`` (``ycb:hammer``, 0 ->
    ``ycb-hammer_s0``)."""
    return f"{object_name.replace(':', '-')}_s{int(seed)}"


def _prepare(module, task: Task):
    """``module.prepare``, handing it the task's episode folder when it takes ``out_dir``."""
    import inspect

    if task.episode_dir is not None:
        try:
            accepts = "out_dir" in inspect.signature(module.prepare).parameters
        except (TypeError, ValueError):
            accepts = False
        if accepts:
            return module.prepare(task.object_name, task.seed, out_dir=Path(task.episode_dir))
    return module.prepare(task.object_name, task.seed)


@dataclass
class BenchmarkSummary:
    """What a `run_benchmark` call did."""

    out_dir: Path
    episodes_total: int
    done_before: int
    written: int = 0
    failures: int = 0
    not_run: int = 0
    errors_recorded: int = 0
    wall_s: float = 0.0
    errors: list[str] = field(default_factory=list)


# ---------------------------------------------------------------- episode modules


def _is_file_spec(spec: str) -> bool:
    return spec.endswith(".py") or os.sep in spec


def resolve_spec(spec: str) -> str:
    """A module spec workers can load: a dotted module name, or an absolute ``.py`` path."""
    if _is_file_spec(spec):
        path = Path(spec).expanduser().resolve()
        if not path.is_file():
            raise InputError(f"episode module file {spec} does not exist")
        return str(path)
    return spec


def load_episode_module(spec: str):
    """Import the episode module named by ``spec`` (dotted name or ``.py`` path) and check
    it defines ``prepare`` and ``run_method``. Raises `InputError` with the fix."""
    spec = resolve_spec(spec)
    if _is_file_spec(spec):
        name = "_episodes_" + Path(spec).stem + "_" + hashlib.sha1(spec.encode()).hexdigest()[:8]
        module = sys.modules.get(name)
        if module is None:
            file_spec = importlib.util.spec_from_file_location(name, spec)
            if file_spec is None or file_spec.loader is None:
                raise InputError(f"cannot load episode module file {spec}")
            module = importlib.util.module_from_spec(file_spec)
            sys.modules[name] = module
            try:
                file_spec.loader.exec_module(module)
            except BaseException:
                del sys.modules[name]
                raise
    else:
        try:
            module = importlib.import_module(spec)
        except ModuleNotFoundError as exc:
            if exc.name and (spec == exc.name or spec.startswith(exc.name + ".")):
                hint = (
                    "the episode pipeline is not part of this installation yet"
                    if spec == DEFAULT_EPISODE_MODULE
                    else "check the name or put it on PYTHONPATH"
                )
                raise InputError(
                    f"episode module '{spec}' cannot be imported ({hint}); pass "
                    "--episode-module with a module or .py file defining prepare() and "
                    "run_method()"
                ) from exc
            raise InputError(
                f"importing episode module '{spec}' failed: missing module '{exc.name}'"
            ) from exc
    missing = [f for f in ("prepare", "run_method") if not callable(getattr(module, f, None))]
    if missing:
        raise InputError(
            f"episode module '{spec}' lacks {' and '.join(missing)}(); see "
            "contacthandover.evaluation.benchmark.EpisodeModule"
        )
    return module


_MODULES: dict[str, Any] = {}

# Raised by prepare, these mean the installation is broken (a missing asset or
# checkpoint): the run stops with the one-line message instead of recording every
# episode as failed.
SETUP_ERRORS = (AssetError, CheckpointError)


def _raise_if_setup_error(exc: BaseException | None) -> None:
    if isinstance(exc, SETUP_ERRORS):
        raise type(exc)(str(exc)) from None


def _cached_module(spec: str):
    if spec not in _MODULES:
        _MODULES[spec] = load_episode_module(spec)
    return _MODULES[spec]


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".strip()


def _tb_tail(limit: int = 6) -> str:
    return "".join(traceback.format_exc(limit=-limit))[-2000:]


def run_task(spec: str, task: Task, emit: Callable[[dict], None]) -> int:
    """Run one task in this process: ``prepare`` once, then ``run_method`` per method,
    calling ``emit(record)`` as each episode finishes. Returns the number emitted (always
    ``len(task.methods)``: exceptions become failed episodes)."""
    module = _cached_module(spec)
    bench = {"episode_module": spec, "worker_pid": os.getpid(), "host": socket.gethostname()}
    t0 = time.perf_counter()
    try:
        prepared = _prepare(module, task)
    except SETUP_ERRORS:
        raise  # a broken installation: every episode would fail alike, so stop the run
    except Exception as exc:  # noqa: BLE001 - recorded as the episodes' failure
        prepare_s = time.perf_counter() - t0
        reason = f"error: prepare: {_one_line(exc)}"
        tb = _tb_tail()
        for method in task.methods:
            emit(
                failed_episode(
                    task.object_name,
                    task.seed,
                    method,
                    reason,
                    bench={**bench, "prepare_s": prepare_s, "run_s": 0.0, "traceback": tb},
                )
            )
        return len(task.methods)
    prepare_s = time.perf_counter() - t0
    try:
        for method in task.methods:
            t1 = time.perf_counter()
            extra: dict = {}
            try:
                result = module.run_method(prepared, method)
                record = normalise_episode(result, task.object_name, task.seed, method)
            except Exception as exc:  # noqa: BLE001 - recorded as the episode's failure
                extra["traceback"] = _tb_tail()
                record = failed_episode(
                    task.object_name, task.seed, method, f"error: run_method: {_one_line(exc)}"
                )
            record["bench"] = {
                **bench,
                "prepare_s": prepare_s,
                "run_s": time.perf_counter() - t1,
                **extra,
            }
            emit(record)
    finally:
        release = getattr(module, "release", None)
        if callable(release):
            try:
                release(prepared)
            except Exception as exc:  # noqa: BLE001 - cleanup only
                log.warning("release(%s, %s) failed: %s", task.object_name, task.seed, exc)
    return len(task.methods)


# ---------------------------------------------------------------- executors

_WORKER_QUEUE = None


def _watch_parent(parent_pid: int) -> None:
    while True:
        time.sleep(1.0)
        if os.getppid() != parent_pid:
            os._exit(3)  # the benchmark process is gone: do not linger as an orphan


def _init_worker(result_queue, parent_pid: int, threads: int = 1) -> None:
    global _WORKER_QUEUE
    _WORKER_QUEUE = result_queue
    try:  # one pool of workers shares the cores: spinning OpenMP threads would fight
        import torch

        torch.set_num_threads(max(1, int(threads)))
    except ImportError:  # pragma: no cover - torch is a dependency
        pass
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True).start()


def _pool_task(spec: str, task_id: int, task: Task) -> int:
    return run_task(spec, task, lambda record: _WORKER_QUEUE.put((task_id, record)))


def _ray_task(spec: str, task_id: int, task: Task, result_queue) -> int:
    return run_task(spec, task, lambda record: result_queue.put((task_id, record)))


class _SerialBackend:
    def __init__(self, spec: str):
        self.spec = spec
        self.pending: list[tuple[int, Task]] = []
        self.finished_ids: list[tuple[int, str | None]] = []

    def submit(self, task_id: int, task: Task) -> None:
        self.pending.append((task_id, task))

    def poll(self, timeout: float) -> list[tuple[int, dict]]:
        if not self.pending:
            return []
        task_id, task = self.pending.pop(0)
        out: list[tuple[int, dict]] = []
        run_task(self.spec, task, lambda record: out.append((task_id, record)))
        self.finished_ids.append((task_id, None))
        return out

    def finished(self) -> list[tuple[int, str | None]]:
        done, self.finished_ids = self.finished_ids, []
        return done

    def close(self, abort: bool) -> None:
        pass


class _LocalBackend:
    def __init__(self, spec: str, workers: int):
        from concurrent.futures import ProcessPoolExecutor

        self.spec = spec
        ctx = mp.get_context("spawn")
        self.queue = ctx.Queue()
        self.pool = ProcessPoolExecutor(
            max_workers=workers,
            mp_context=ctx,
            initializer=_init_worker,
            initargs=(self.queue, os.getpid(), max(1, (os.cpu_count() or 1) // workers)),
        )
        self.futures: dict[Any, int] = {}

    def submit(self, task_id: int, task: Task) -> None:
        self.futures[self.pool.submit(_pool_task, self.spec, task_id, task)] = task_id

    def poll(self, timeout: float) -> list[tuple[int, dict]]:
        out = []
        try:
            out.append(self.queue.get(timeout=timeout))
            while True:
                out.append(self.queue.get_nowait())
        except queue_mod.Empty:
            pass
        return out

    def finished(self) -> list[tuple[int, str | None]]:
        done = []
        for fut in [f for f in self.futures if f.done()]:
            task_id = self.futures.pop(fut)
            exc = fut.exception()
            _raise_if_setup_error(exc)
            done.append((task_id, None if exc is None else _one_line(exc)))
        return done

    def close(self, abort: bool) -> None:
        if abort:
            processes = list(getattr(self.pool, "_processes", {}).values())
            self.pool.shutdown(wait=False, cancel_futures=True)
            for p in processes:  # stop the episodes in flight now, not after they finish
                with contextlib.suppress(Exception):
                    p.terminate()
        else:
            self.pool.shutdown(wait=True)
        self.queue.close()


class _RayBackend:
    def __init__(self, spec: str, workers: int, address: str | None):
        try:
            import ray
            from ray.util.queue import Queue
        except ImportError as exc:
            raise InputError(
                "--executor ray needs Ray: pip install '.[ray]' (or ray>=2.30,<3)"
            ) from exc
        self.ray = ray
        self.owns = not ray.is_initialized()
        if self.owns:
            if address:
                ray.init(address=address, log_to_driver=True)
            else:
                ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=True)
        self.spec = spec
        self.queue = Queue(actor_options={"num_cpus": 0})
        self.remote = ray.remote(num_cpus=1, max_retries=0)(_ray_task)
        self.refs: dict[Any, int] = {}

    def submit(self, task_id: int, task: Task) -> None:
        self.refs[self.remote.remote(self.spec, task_id, task, self.queue)] = task_id

    def poll(self, timeout: float) -> list[tuple[int, dict]]:
        from ray.util.queue import Empty

        out = []
        try:
            out.append(self.queue.get(timeout=timeout))
            n = self.queue.size()
            if n:
                out.extend(self.queue.get_nowait_batch(n))
        except Empty:
            pass
        return out

    def finished(self) -> list[tuple[int, str | None]]:
        if not self.refs:
            return []
        ready, _ = self.ray.wait(list(self.refs), num_returns=len(self.refs), timeout=0)
        done = []
        for ref in ready:
            task_id = self.refs.pop(ref)
            try:
                self.ray.get(ref)
                done.append((task_id, None))
            except Exception as exc:  # noqa: BLE001 - reported as episodes not run
                _raise_if_setup_error(getattr(exc, "cause", None) or exc)
                done.append((task_id, _one_line(exc)))
        return done

    def close(self, abort: bool) -> None:
        if abort:
            for ref in list(self.refs):
                with contextlib.suppress(Exception):
                    self.ray.cancel(ref, force=True)
        with contextlib.suppress(Exception):
            self.queue.shutdown()
        if self.owns:
            self.ray.shutdown()


# ---------------------------------------------------------------- planning


def parse_seeds(text: str) -> tuple[int, ...]:
    """``"0-4"`` -> (0, 1, 2, 3, 4); ``"0,2,7"``; ``"3"``; ranges and lists mix."""
    seeds: list[int] = []
    for part in str(text).split(","):
        part = part.strip()
        if not part:
            continue
        try:
            if "-" in part[1:]:
                lo, hi = part.split("-", 1) if not part.startswith("-") else ("", part)
                a, b = int(lo), int(hi)
                if b < a:
                    raise ValueError
                seeds.extend(range(a, b + 1))
            else:
                seeds.append(int(part))
        except ValueError as exc:
            raise InputError(f"bad seed list '{text}': use e.g. 0-4 or 0,1,5") from exc
    if not seeds:
        raise InputError(f"bad seed list '{text}': no seeds")
    return tuple(dict.fromkeys(seeds))


def parse_names(text: str | Sequence[str], known: Sequence[str], what: str) -> tuple[str, ...]:
    """``"all"`` -> ``known``; ``"a,b"`` -> ("a", "b"), each checked against ``known``."""
    items = [s.strip() for s in text.split(",")] if isinstance(text, str) else list(text)
    items = [s for s in items if s]
    if items == ["all"]:
        return tuple(known)
    unknown = [s for s in items if s not in known]
    if unknown:
        raise InputError(f"unknown {what} {', '.join(unknown)}; choose from {', '.join(known)}")
    if not items:
        raise InputError(f"no {what} given")
    return tuple(dict.fromkeys(items))


def resolve_objects(text: str | Sequence[str], module) -> tuple[str, ...]:
    """The objects to run: the module's ``OBJECTS`` (if it defines them) or the benchmark's
    simulatable objects; names outside the catalogue raise with the choices."""
    known = getattr(module, "OBJECTS", None)
    if known is None:
        from contacthandover import assets

        if (isinstance(text, str) and text.strip() == "all") or list(text) == ["all"]:
            return assets.benchmark_objects()
        items = [s.strip() for s in text.split(",")] if isinstance(text, str) else list(text)
        for name in items:
            assets.resolve_object(name)  # raises UnknownObjectError with the choices
        return tuple(dict.fromkeys(s for s in items if s))
    return parse_names(text, tuple(known), "objects")


def plan_tasks(
    objects: Sequence[str], seeds: Sequence[int], methods: Sequence[str], done: set
) -> list[Task]:
    """Seed-major list of the (object, seed) tasks with at least one method not in
    ``done`` (a set of (object, seed, method) keys)."""
    tasks = []
    for seed in seeds:
        for obj in objects:
            todo = tuple(m for m in methods if (obj, int(seed), m) not in done)
            if todo:
                tasks.append(Task(obj, int(seed), todo))
    return tasks


# ---------------------------------------------------------------- run record


def git_revision() -> dict:
    """The package checkout's git commit and whether it had uncommitted changes."""
    root = Path(__file__).resolve().parents[3]
    out: dict = {"commit": None, "dirty": None}
    try:
        out["commit"] = (
            subprocess.run(
                ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10
            ).stdout.strip()
            or None
        )
        status = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=10,
        )
        out["dirty"] = bool(status.stdout.strip()) if status.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        pass
    return out


def package_versions() -> dict:
    """Versions of python and the packages whose behaviour shapes the numbers."""
    from importlib import metadata

    out = {"python": platform.python_version(), "platform": platform.platform()}
    for name in (
        "contacthandover",
        "numpy",
        "scipy",
        "torch",
        "pybullet",
        "trimesh",
        "scikit-learn",
        "ray",
    ):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def _write_json(path: Path, data: dict) -> None:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n")
    os.replace(tmp, path)


# ---------------------------------------------------------------- the run


def run_benchmark(
    objects: str | Sequence[str] = "all",
    seeds: str | Sequence[int] = "0-4",
    methods: str | Sequence[str] = "all",
    *,
    out_dir: Path,
    workers: int = 0,
    executor: str = "local",
    episode_module: str = DEFAULT_EPISODE_MODULE,
    ray_address: str | None = None,
    progress: bool = True,
    write_report: bool = True,
    retry_errors: bool = False,
) -> BenchmarkSummary:
    """Run (or resume) every (object, seed, method) episode into ``out_dir``.

    The local executor starts its workers with ``spawn``, so a script calling this must
    guard its entry point with ``if __name__ == "__main__":`` (as for any spawn pool).

    ``retry_errors``: first drop the stored episodes whose failure is an exception
    (``"error: ..."``, e.g. a bug fixed since) so they run again; honest method failures
    (no grasp, dropped object, ...) are kept.

    Appends to ``out_dir/episodes.jsonl``, records the invocation in ``out_dir/run.json``,
    and (``write_report``) redraws the tables and plots from the episodes. ``workers``: 0
    means one per CPU. Raises `BenchmarkIncomplete` (after saving everything) if workers
    died; a second call resumes.
    """
    if executor not in EXECUTORS:
        raise InputError(f"unknown executor '{executor}'; choose from {', '.join(EXECUTORS)}")
    workers = int(workers) or (os.cpu_count() or 1)
    if workers < 0:
        raise InputError(f"workers must be >= 0, got {workers}")
    spec = resolve_spec(episode_module)
    module = load_episode_module(spec)
    object_names = resolve_objects(objects, module)
    method_names = parse_names(methods, tuple(getattr(module, "METHODS", METHODS)), "methods")
    seed_list = parse_seeds(seeds) if isinstance(seeds, str) else tuple(int(s) for s in seeds)

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    store = out_dir / FILENAME
    existing = read_episodes(store)
    other = {r.get("bench", {}).get("episode_module") for r in existing} - {spec, None}
    if other:
        raise InputError(
            f"{store} holds episodes of episode module {', '.join(sorted(other))}, not {spec}; "
            "use another --out folder or the same --episode-module"
        )
    if retry_errors:
        existing = drop_error_episodes(store, existing)
    done = {episode_key(r) for r in existing}
    wanted = {(o, s, m) for o in object_names for s in seed_list for m in method_names}
    tasks = [
        dataclasses.replace(
            t, episode_dir=str(out_dir / "episodes" / episode_dir_name(t.object_name, t.seed))
        )
        for t in plan_tasks(object_names, seed_list, method_names, done)
    ]
    summary = BenchmarkSummary(out_dir, len(wanted), len(wanted & done))

    config = {
        "objects": list(object_names),
        "seeds": list(seed_list),
        "methods": list(method_names),
        "workers": workers,
        "executor": executor,
        "episode_module": spec,
        "ray_address": ray_address,
    }
    run_path = out_dir / "run.json"
    run_doc = json.loads(run_path.read_text()) if run_path.exists() else {"runs": []}
    this_run = {
        "config": config,
        "start": _now(),
        "end": None,
        "wall_s": None,
        "status": "running",
        "argv": sys.argv,
        "git": git_revision(),
        "versions": package_versions(),
        "host": socket.gethostname(),
        "cpus": os.cpu_count(),
        "episodes_before": summary.done_before,
        "episodes_planned": summary.episodes_total,
    }
    run_doc["config"] = config
    run_doc["runs"].append(this_run)
    _write_json(run_path, run_doc)
    log.info(
        "benchmark: %d episodes wanted, %d on file, %d tasks to run (%s, %d workers)",
        summary.episodes_total,
        summary.done_before,
        len(tasks),
        executor,
        workers,
    )

    t_start = time.perf_counter()
    status = "interrupted"
    bar = None
    backend = None
    writer = EpisodeWriter(store)
    previous_sigterm = _raise_on_sigterm()
    try:
        if tasks:
            backend = {
                "serial": lambda: _SerialBackend(spec),
                "local": lambda: _LocalBackend(spec, min(workers, len(tasks))),
                "ray": lambda: _RayBackend(spec, workers, ray_address),
            }[executor]()
            if progress:
                from tqdm import tqdm

                bar = tqdm(
                    total=summary.episodes_total,
                    initial=summary.done_before,
                    unit="ep",
                    desc="episodes",
                    dynamic_ncols=True,
                    smoothing=0.1,
                )
                bar.set_postfix(failed=0)
            try:
                _drive(backend, tasks, writer, summary, bar, wanted)
            except SETUP_ERRORS as exc:
                status = f"aborted: {exc}"
                raise
        status = "complete" if not summary.not_run else "incomplete"
    finally:
        if previous_sigterm is not None:
            signal.signal(signal.SIGTERM, previous_sigterm)
        aborted = status != "complete" and status != "incomplete"
        if backend is not None:
            backend.close(abort=aborted)
        writer.close()
        if bar is not None:
            bar.close()
        summary.wall_s = time.perf_counter() - t_start
        this_run.update(
            {
                "end": _now(),
                "wall_s": summary.wall_s,
                "status": status,
                "episodes_written": summary.written,
                "failures": summary.failures,
                "not_run": summary.not_run,
                "errors": summary.errors[:20],
            }
        )
        _write_json(run_path, run_doc)
    if write_report:
        from contacthandover.evaluation import report

        report.write_report(out_dir)
    if summary.not_run:
        raise BenchmarkIncomplete(
            f"{summary.not_run} episodes were not run ({summary.errors[0]}); the others are "
            f"saved in {store}: rerun the same command to resume"
        )
    return summary


def is_error(record: dict) -> bool:
    """Whether an episode ended in an exception rather than an honest method failure."""
    return str(record.get("failure") or "").startswith("error:")


def drop_error_episodes(store: Path, records: list[dict]) -> list[dict]:
    """Rewrite ``store`` without the episodes that ended in an exception (atomically: a
    temporary file replaces it), so a rerun redoes them without duplicating keys."""
    keep = [r for r in records if not is_error(r)]
    if len(keep) == len(records):
        return records
    tmp = store.with_suffix(".jsonl.tmp")
    tmp.unlink(missing_ok=True)  # a leftover of an interrupted rewrite
    with EpisodeWriter(tmp) as writer:
        writer.write_all(keep)
    os.replace(tmp, store)
    log.info("retrying %d episodes that ended in an error", len(records) - len(keep))
    return keep


def _raise_on_sigterm():
    """Make SIGTERM (a scheduler's or `kill`'s stop) interrupt like Ctrl-C, so the workers
    are stopped and run.json is closed; returns the previous handler (None off the main
    thread, where signals cannot be set)."""
    if threading.current_thread() is not threading.main_thread():
        return None

    def handler(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    return signal.signal(signal.SIGTERM, handler)


def _drive(
    backend,
    tasks: list[Task],
    writer: EpisodeWriter,
    summary: BenchmarkSummary,
    bar,
    wanted: set,
    drain_timeout_s: float = 60.0,
) -> None:
    """Submit the tasks, write each episode as it arrives, until every task is accounted
    for (all its episodes written, or its worker reported dead)."""
    expected = {i: len(t.methods) for i, t in enumerate(tasks)}
    received = dict.fromkeys(expected, 0)
    finished_at: dict[int, float] = {}
    for i, task in enumerate(tasks):
        backend.submit(i, task)
    open_ids = set(expected)
    while open_ids:
        for task_id, record in backend.poll(timeout=0.2):
            key = episode_key(record)
            if key not in wanted or received[task_id] >= expected[task_id]:
                log.warning("ignoring unexpected episode %s from task %d", key, task_id)
                continue
            writer.write(record)
            received[task_id] += 1
            summary.written += 1
            summary.failures += record.get("failure") is not None
            summary.errors_recorded += is_error(record)
            if bar is not None:
                bar.update(1)
                bar.set_postfix(failed=summary.failures, refresh=False)
        for task_id, error in backend.finished():
            if error is not None:
                lost = expected[task_id] - received[task_id]
                log.error("task %s died (%s); %d episodes not run", tasks[task_id], error, lost)
                summary.not_run += lost
                summary.errors.append(
                    f"{tasks[task_id].object_name}/{tasks[task_id].seed}: {error}"
                )
                expected[task_id] = received[task_id]
            finished_at[task_id] = time.monotonic()
        now = time.monotonic()
        for task_id in list(open_ids):
            if received[task_id] >= expected[task_id] and task_id in finished_at:
                open_ids.discard(task_id)
            elif task_id in finished_at and now - finished_at[task_id] > drain_timeout_s:
                lost = expected[task_id] - received[task_id]
                summary.not_run += lost
                summary.errors.append(
                    f"{tasks[task_id].object_name}/{tasks[task_id].seed}: "
                    f"{lost} episodes never arrived"
                )
                open_ids.discard(task_id)


def summary_json(summary: BenchmarkSummary) -> dict:
    out = asdict(summary)
    out["out_dir"] = str(summary.out_dir)
    return out
