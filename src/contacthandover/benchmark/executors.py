"""Executors of the benchmark: where tasks run (``serial`` in this process, ``local`` a spawn
process pool, ``ray`` Ray tasks) and the loop that streams their episodes into the store.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing as mp
import os
import queue as queue_mod
import threading
import time
from typing import TYPE_CHECKING, Any

from contacthandover.benchmark.episodes import EpisodeWriter, episode_key
from contacthandover.benchmark.tasks import (
    Task,
    _one_line,
    _raise_if_setup_error,
    run_task,
)
from contacthandover.errors import InputError

if TYPE_CHECKING:
    from contacthandover.benchmark.summary import BenchmarkSummary

log = logging.getLogger(__name__)

EXECUTORS = ("local", "ray", "serial")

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


def check_executor(executor: str) -> None:
    """One-line `InputError` for an executor name that is not in `EXECUTORS`."""
    if executor not in EXECUTORS:
        raise InputError(f"unknown executor '{executor}'; choose from {', '.join(EXECUTORS)}")


def make_backend(executor: str, spec: str, workers: int, n_tasks: int, ray_address: str | None):
    """The backend of ``executor`` for ``n_tasks`` tasks."""
    check_executor(executor)
    return {
        "serial": lambda: _SerialBackend(spec),
        "local": lambda: _LocalBackend(spec, min(workers, n_tasks)),
        "ray": lambda: _RayBackend(spec, workers, ray_address),
    }[executor]()


def is_error(record: dict) -> bool:
    """Whether an episode ended in an exception rather than an honest method failure."""
    return str(record.get("failure") or "").startswith("error:")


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
