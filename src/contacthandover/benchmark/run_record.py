"""The run record of a benchmark folder: run.json (every invocation, its settings, git revision
and package versions), config.json (the resolved pipeline config every episode used, checked
on resume) and the lock file that keeps a second benchmark out of a folder in use.
"""

from __future__ import annotations

import json
import logging
import os
import platform
import socket
import subprocess
from datetime import datetime, timezone
from pathlib import Path

from contacthandover.errors import InputError

log = logging.getLogger(__name__)


def git_revision() -> dict:
    """The package checkout's git commit and whether it had uncommitted changes (both None
    for an installed package outside a checkout)."""
    here = Path(__file__).resolve()
    root = next((p for p in here.parents if (p / ".git").exists()), None)
    out: dict = {"commit": None, "dirty": None}
    if root is None:
        return out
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


# ---------------------------------------------------------------- config.json


CONFIG_FILENAME = "config.json"


def _read_on_file(path: Path) -> dict:
    """A run folder's JSON record; `InputError` naming it when unreadable."""
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError(f"{path} is unreadable ({exc}); remove it or use another --out") from exc


def check_or_write_config(out_dir: Path, config_tree: dict | None, has_episodes: bool) -> None:
    """Write ``out_dir/config.json`` (the resolved pipeline config) for a new run; on resume,
    refuse a config that differs from the one on file, naming the first differing field.
    ``config_tree``: the JSON form of the config (None: the episode module takes none)."""
    from contacthandover.config import first_difference, with_legacy_defaults

    path = Path(out_dir) / CONFIG_FILENAME
    if config_tree is None:
        return
    if path.exists():
        on_file = with_legacy_defaults(_read_on_file(path), config_tree)
        field = first_difference(on_file, config_tree)
        if field is not None:
            from contacthandover.config import flatten

            old, new = flatten(on_file).get(field), flatten(config_tree).get(field)
            raise InputError(
                f"{out_dir} was run with a different config: {field} is {old!r} there, "
                f"{new!r} now; use the same settings to resume, or another --out folder"
            )
        return
    if has_episodes:
        log.warning("%s has episodes but no %s; recording this run's config", out_dir, path.name)
    _write_json(path, config_tree)


ARTIFACTS_FILENAME = "artifacts.json"


def check_or_write_artifacts(out_dir: Path, artifacts: dict | None, has_episodes: bool) -> None:
    """As `check_or_write_config` for the episode module's artifacts (files whose content
    shapes the numbers, e.g. ``{"contact_model": {"name": "all", "sha256": ...}}``): written
    for a new run; on resume, a different file under the same entry is refused, naming it."""
    path = Path(out_dir) / ARTIFACTS_FILENAME
    if artifacts is None:
        return
    if path.exists():
        on_file = _read_on_file(path)
        for key in sorted(set(on_file) | set(artifacts)):
            old, new = on_file.get(key), artifacts.get(key)
            if old != new:
                raise InputError(
                    f"{out_dir} was run with another {key}: {_short(old)} there, "
                    f"{_short(new)} now; resume with the same files, or use another --out folder"
                )
        return
    if has_episodes:
        log.warning(
            "%s has episodes but no %s; recording this run's artifacts (the earlier episodes' "
            "files are unknown)",
            out_dir,
            path.name,
        )
    _write_json(path, artifacts)


def _short(entry) -> str:
    if not isinstance(entry, dict):
        return repr(entry)
    sha = entry.get("sha256")
    rest = ", ".join(f"{k}={v}" for k, v in entry.items() if k != "sha256")
    return f"{rest} (sha256 {sha[:12] if sha else None})"


# ---------------------------------------------------------------- the lock


LOCK_FILENAME = "benchmark.lock"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # exists, owned by someone else
    return True


class FolderLock:
    """``out_dir/benchmark.lock`` holding the pid and host of the benchmark that runs in the
    folder. Taken with an exclusive create; a lock whose holder is gone (same host, pid not
    running) is taken over; a live holder makes `acquire` raise `InputError`."""

    def __init__(self, out_dir: Path):
        self.path = Path(out_dir) / LOCK_FILENAME
        self.held = False

    def _holder(self) -> dict | None:
        try:
            return json.loads(self.path.read_text())
        except FileNotFoundError:
            return None
        except (OSError, json.JSONDecodeError):
            return {}  # half-written by a process that died while writing it

    def acquire(self) -> FolderLock:
        me = {"pid": os.getpid(), "host": socket.gethostname(), "since": _now()}
        for _ in range(3):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                holder = self._holder()
                if holder is None:
                    continue  # released meanwhile: try again
                pid, host = holder.get("pid"), holder.get("host")
                if (
                    isinstance(pid, int)
                    and host == me["host"]
                    and pid != me["pid"]
                    and _pid_alive(pid)
                ):
                    raise InputError(
                        f"{self.path.parent} is in use by a running benchmark (pid {pid}, since "
                        f"{holder.get('since')}); wait for it or use another --out folder"
                    ) from None
                if isinstance(pid, int) and host not in (None, me["host"]):
                    raise InputError(
                        f"{self.path.parent} is locked by a benchmark on host {host} (pid "
                        f"{pid}); if it is gone, remove {self.path}"
                    ) from None
                log.warning("taking over %s from a benchmark that is gone (%s)", self.path, holder)
                self.path.unlink(missing_ok=True)
                continue
            with os.fdopen(fd, "w") as f:
                f.write(json.dumps(me) + "\n")
            self.held = True
            return self
        raise InputError(f"could not take {self.path}; remove it if no benchmark runs there")

    def release(self) -> None:
        if self.held:
            holder = self._holder()
            if holder and holder.get("pid") == os.getpid():
                self.path.unlink(missing_ok=True)
            self.held = False

    def __enter__(self) -> FolderLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
