"""The episode store: one JSON object per line in ``DIR/episodes.jsonl``.

Each line is the ``result.json`` of one finished handover episode (the delivery issue's
fields: ``object``, ``seed``, ``method``, ``contact_source``, ``grasp``, ``handover``,
``visibility``, ``reachability``, ``success``, ``timings_s``, ``failure``, ...) plus a
``bench`` record written by the benchmark (episode module, wall times, worker pid). The key
of an episode is ``(object, seed, method)``.

Durability: a line is written with one ``write`` call, then flushed and ``fsync``'ed, by
one process only, so lines never interleave and a kill loses at most the line being
written. Reading tolerates a truncated last line (the one a kill interrupted); before
appending, the store cuts such a line off so the next record starts on a fresh line.
"""

from __future__ import annotations

import json
import logging
import math
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from contacthandover.errors import InputError
from contacthandover.metrics import SUCCESS_THRESHOLD, failed_scores

log = logging.getLogger(__name__)

EpisodeKey = tuple[str, int, str]
FILENAME = "episodes.jsonl"


def episode_key(record: dict) -> EpisodeKey:
    """``(object, seed, method)`` of an episode record."""
    try:
        return (str(record["object"]), int(record["seed"]), str(record["method"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"episode record lacks object/seed/method: {exc}") from exc


def to_jsonable(value: Any) -> Any:
    """``value`` with numpy arrays/scalars, tuples, paths and non-finite floats made
    JSON-safe (NaN and inf become null, so every line is strict JSON)."""
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer, int)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        f = float(value)
        return f if math.isfinite(f) else None
    if isinstance(value, Path):
        return str(value)
    if value is None or isinstance(value, str):
        return value
    if hasattr(value, "to_json"):
        return to_jsonable(value.to_json())
    return str(value)


def normalise_episode(result: dict, object_name: str, seed: int, method: str) -> dict:
    """An episode record from what an episode function returned.

    Sets the key fields; a failed episode (``failure`` not null) scores 0 on visibility,
    reachability and success whatever it reported; a finished one must report all three
    (otherwise it becomes a failure saying so), and its success is the rule's (both
    medians > 0.5; a disagreeing reported value is kept as ``success_reported`` with a
    warning). Returns a new, JSON-safe dict.
    """
    if not isinstance(result, dict):
        result = {
            "failure": f"error: episode function returned {type(result).__name__}, not a dict"
        }
    record = dict(to_jsonable(result))
    for field, value in (("object", object_name), ("seed", int(seed)), ("method", method)):
        if field in record and record[field] != value:
            log.warning(
                "episode %s/%s/%s reported %s=%r; overriding",
                object_name,
                seed,
                method,
                field,
                record[field],
            )
        record[field] = value
    record.setdefault("failure", None)
    if record["failure"] is None:
        missing = [k for k in ("visibility", "reachability", "success") if record.get(k) is None]
        if missing:
            record["failure"] = f"error: episode reported no {', '.join(missing)}"
    if record["failure"] is not None:
        record["failure"] = str(record["failure"])
        record.update(failed_scores())
    else:
        v = record["visibility"] = float(record["visibility"])
        r = record["reachability"] = float(record["reachability"])
        success = bool(v > SUCCESS_THRESHOLD and r > SUCCESS_THRESHOLD)
        if bool(record["success"]) != success:
            log.warning(
                "episode %s/%s/%s reported success=%s with visibility %.3f and "
                "reachability %.3f; recording %s",
                object_name,
                seed,
                method,
                record["success"],
                v,
                r,
                success,
            )
            record["success_reported"] = bool(record["success"])
        record["success"] = success
    record.setdefault("timings_s", {})
    return record


def failed_episode(object_name: str, seed: int, method: str, reason: str, **extra) -> dict:
    """The record of an episode that could not run: ``reason`` is one line."""
    record = {
        "object": object_name,
        "seed": int(seed),
        "method": method,
        "failure": reason,
        "timings_s": {},
        **extra,
    }
    return normalise_episode(record, object_name, seed, method)


def read_episodes(path: Path) -> list[dict]:
    """All episode records of a ``episodes.jsonl`` (empty if it does not exist).

    A truncated or unparseable **last** line is skipped with a warning (a kill cut it);
    an unreadable line elsewhere raises `InputError` naming it. If a key occurs twice the
    last record wins (with a warning): each episode counts once.
    """
    path = Path(path)
    if not path.exists():
        return []
    data = path.read_bytes()
    lines = data.split(b"\n")
    records: dict[EpisodeKey, dict] = {}
    last_index = max(i for i, line in enumerate(lines) if line.strip()) if data.strip() else -1
    for i, raw in enumerate(lines):
        if not raw.strip():
            continue
        try:
            record = json.loads(raw)
            key = episode_key(record)
        except (json.JSONDecodeError, UnicodeDecodeError, InputError) as exc:
            if i == last_index:
                log.warning(
                    "%s: ignoring truncated last line %d (%d bytes): %s", path, i + 1, len(raw), exc
                )
                continue
            raise InputError(
                f"{path}: line {i + 1} is not an episode record ({exc}); "
                "remove it or use a fresh --out folder"
            ) from exc
        if key in records:
            log.warning("%s: episode %s appears twice; keeping line %d", path, key, i + 1)
        records[key] = record
    return list(records.values())


class EpisodeWriter:
    """Appends episode records to a ``episodes.jsonl``, one fsync'ed line each.

    Opening repairs a file a kill left without a final newline: a last line that parses
    gets its newline, a truncated one is cut off (it is re-run on resume).
    """

    def __init__(self, path: Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._repair()
        self._file = open(self.path, "ab")  # noqa: SIM115 - closed in close()

    def _repair(self) -> None:
        if not self.path.exists():
            return
        data = self.path.read_bytes()
        if not data or data.endswith(b"\n"):
            return
        cut = data.rfind(b"\n") + 1
        tail = data[cut:]
        try:
            episode_key(json.loads(tail))
            with open(self.path, "ab") as f:
                f.write(b"\n")
                f.flush()
                os.fsync(f.fileno())
            return
        except (json.JSONDecodeError, UnicodeDecodeError, InputError):
            pass
        log.warning("%s: cutting off a truncated last line (%d bytes)", self.path, len(tail))
        with open(self.path, "r+b") as f:
            f.truncate(cut)
            f.flush()
            os.fsync(f.fileno())

    def write(self, record: dict) -> None:
        """Append one record as one line, flushed and fsync'ed before returning."""
        line = json.dumps(to_jsonable(record), separators=(",", ":"), allow_nan=False)
        self._file.write(line.encode() + b"\n")
        self._file.flush()
        os.fsync(self._file.fileno())

    def write_all(self, records: Iterable[dict]) -> None:
        for record in records:
            self.write(record)

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> EpisodeWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
