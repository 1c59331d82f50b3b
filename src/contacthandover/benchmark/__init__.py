"""The benchmark: every (object, seed, method) episode, resumable, in parallel.

**Episode module** (the extension point): any importable module, or a ``.py`` file, that
defines two functions (see `EpisodeModule`)::

    prepare(object_name: str, seed: int) -> prepared      # perception, contacts, grasps
    run_method(prepared, method: str) -> dict             # one handover, its result.json

``prepare`` may also take ``config`` (the resolved pipeline config, pickled to the workers)
and ``out_dir`` (the episode folder); ``run_method`` may return an object with ``to_json()``
(the pipeline's `EpisodeResult`).

``prepare`` runs once per (object, seed) and its result is shared by all the methods of
that pair (it never leaves the worker process, so it need not pickle); ``run_method``
returns the delivery issue's ``result.json`` fields (``visibility``, ``reachability``,
``success``, ``failure``, ``timings_s``, ``contact_source``, ...). Optional module
attributes: ``METHODS`` (the method names it accepts; default: the registry,
`contacthandover.methods`), ``default_config()``, ``OBJECTS``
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

Modules: `tasks` (episode modules, `Task`, planning, `run_task`), `executors` (serial /
local / ray backends and the streaming loop), `run_record` (run.json, config.json, the
folder lock), `run` (`run_benchmark`). Everything public is re-exported here.
"""

from __future__ import annotations

from contacthandover.benchmark.executors import EXECUTORS, is_error
from contacthandover.benchmark.run import (
    BenchmarkIncomplete,
    drop_error_episodes,
    resolve_config,
    resolve_methods,
    run_benchmark,
)
from contacthandover.benchmark.run_record import (
    CONFIG_FILENAME,
    LOCK_FILENAME,
    FolderLock,
    check_or_write_config,
    git_revision,
    package_versions,
)
from contacthandover.benchmark.summary import BenchmarkSummary, summary_json
from contacthandover.benchmark.tasks import (
    DEFAULT_EPISODE_MODULE,
    SETUP_ERRORS,
    EpisodeModule,
    Task,
    episode_dir_name,
    load_episode_module,
    parse_names,
    parse_seeds,
    plan_tasks,
    resolve_objects,
    resolve_spec,
    run_task,
)

__all__ = [
    "CONFIG_FILENAME",
    "DEFAULT_EPISODE_MODULE",
    "EXECUTORS",
    "LOCK_FILENAME",
    "SETUP_ERRORS",
    "BenchmarkIncomplete",
    "BenchmarkSummary",
    "EpisodeModule",
    "FolderLock",
    "Task",
    "check_or_write_config",
    "drop_error_episodes",
    "episode_dir_name",
    "git_revision",
    "is_error",
    "load_episode_module",
    "package_versions",
    "parse_names",
    "parse_seeds",
    "plan_tasks",
    "resolve_config",
    "resolve_methods",
    "resolve_objects",
    "resolve_spec",
    "run_benchmark",
    "run_task",
    "summary_json",
]
