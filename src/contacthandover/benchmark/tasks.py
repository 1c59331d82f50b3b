"""Tasks of the benchmark: episode modules (the extension point), the unit of work (one
(object, seed) with its methods still to run), planning them, and running one in a worker.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import logging
import os
import socket
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from contacthandover.benchmark.episodes import failed_episode, normalise_episode
from contacthandover.errors import AssetError, CheckpointError, InputError

log = logging.getLogger(__name__)

DEFAULT_EPISODE_MODULE = "contacthandover.pipeline"


@runtime_checkable
class EpisodeModule(Protocol):
    """What the benchmark calls; a module with these two functions satisfies it."""

    def prepare(self, object_name: str, seed: int) -> Any:
        """Everything the methods share for one (object, seed): the scene, perception,
        contact and grasp prediction. Seeded by ``seed``; may hold a physics client."""

    def run_method(self, prepared: Any, method: str) -> dict:
        """One full handover with ``method`` from the shared state; its result.json dict."""


@dataclass(frozen=True)
class Task:
    """One (object, seed), the methods still to run for it, the folder for its pictures and
    arrays, and the resolved pipeline config (pickled to the worker; None for an episode
    module whose ``prepare`` takes no config)."""

    object_name: str
    seed: int
    methods: tuple[str, ...]
    episode_dir: str | None = None  # per-(object, seed) folder for pictures and arrays
    config: Any = None


def episode_dir_name(object_name: str, seed: int) -> str:
    """Folder name of one (object, seed) under ``DIR/episodes`` (``ycb:hammer``, 0 ->
    ``ycb-hammer_s0``)."""
    return f"{object_name.replace(':', '-')}_s{int(seed)}"


def _accepts(function, name: str) -> bool:
    import inspect

    try:
        return name in inspect.signature(function).parameters
    except (TypeError, ValueError):
        return False


def _prepare(module, task: Task):
    """``module.prepare``, handing it the task's config and episode folder when it takes
    ``config`` / ``out_dir``."""
    kwargs: dict[str, Any] = {}
    if task.config is not None and _accepts(module.prepare, "config"):
        kwargs["config"] = task.config
    if task.episode_dir is not None and _accepts(module.prepare, "out_dir"):
        kwargs["out_dir"] = Path(task.episode_dir)
    return module.prepare(task.object_name, task.seed, **kwargs)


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
            "contacthandover.benchmark.EpisodeModule"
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
    # an episode that could not run still says which robot it was for (the config's)
    robot = getattr(task.config, "robot", None)
    who = {"robot": robot} if isinstance(robot, str) else {}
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
                    **who,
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
                if not isinstance(result, dict) and callable(getattr(result, "to_json", None)):
                    result = result.to_json()  # e.g. the pipeline's EpisodeResult
                record = normalise_episode(result, task.object_name, task.seed, method)
            except Exception as exc:  # noqa: BLE001 - recorded as the episode's failure
                extra["traceback"] = _tb_tail()
                record = failed_episode(
                    task.object_name,
                    task.seed,
                    method,
                    f"error: run_method: {_one_line(exc)}",
                    **who,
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
    if min(seeds) < 0:
        raise InputError(f"bad seed list '{text}': seeds are integers >= 0 (e.g. 0-4)")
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
