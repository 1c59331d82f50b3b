"""Files written whole or not at all, and cache files read only when whole.

Writing: an ``.npz`` (`save_npz_atomic`) or a text file (`write_text_atomic`) goes to a
temporary file beside its target, is flushed to disk and replaces the target in one rename,
so a crash or a full disk never leaves a cut file under the target's name (caches and run
folders alike).

Reading a cache: `load_npz_checked` reads every array of an ``.npz`` (so a cut or garbled
member fails its CRC here, not later), checks the keys the reader needs and, optionally,
parses them; a file that fails any of that is reported with one warning line naming it
(`warn_damaged`) and read as None, so that the caller rebuilds the entry and overwrites it.
A damaged cache file is never trusted and never fatal.
"""

from __future__ import annotations

import logging
import os
import zipfile
import zlib
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

log = logging.getLogger(__name__)

T = TypeVar("T")

# what reading a cut, garbled or foreign file can raise (np.load, zipfile, zlib, parsing)
CACHE_READ_ERRORS: tuple[type[BaseException], ...] = (
    zipfile.BadZipFile,
    EOFError,
    OSError,
    ValueError,
    KeyError,
    IndexError,
    TypeError,
    zlib.error,
)


def _fsync(path: Path) -> None:
    with open(path, "rb+") as f:
        f.flush()
        os.fsync(f.fileno())


def save_npz_atomic(path: Path, **arrays) -> Path:
    """Write ``arrays`` compressed to ``path`` (parents created) through a temporary file in
    the same folder, flushed to disk, and an atomic rename; returns ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".tmp{os.getpid()}.npz")
    try:
        np.savez_compressed(tmp, **arrays)
        _fsync(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def write_text_atomic(path: Path, text: str) -> Path:
    """Write ``text`` to ``path`` (parents created) through a per-process temporary file,
    flushed to disk, and an atomic rename, so that concurrent writers of the same entry and a
    crash mid-write never leave a cut file; returns ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.tmp{os.getpid()}")
    try:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def one_line(text: object) -> str:
    """``text`` with every run of whitespace (newlines included) turned into one space."""
    return " ".join(str(text).split())


def warn_damaged(path: Path, reason: object, action: str = "rebuilding it") -> None:
    """The one warning line of a damaged cache file: its path, why, and what happens now."""
    log.warning("damaged cache file %s (%s); %s", path, one_line(reason), action)


def _describe(exc: BaseException) -> str:
    text = one_line(exc)[:200]
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _read_all(path: Path) -> dict[str, Any]:
    """Every array of the ``.npz`` at ``path``, decompressed (so each member's CRC is checked)."""
    with open(path, "rb") as f:  # ours to close, also when np.load fails half way
        loaded = np.load(f, allow_pickle=False)
        if not isinstance(loaded, np.lib.npyio.NpzFile):
            raise ValueError("not an .npz archive")
        with loaded as z:
            return {k: z[k] for k in z.files}


def load_npz_checked(
    path: Path,
    required_keys: Iterable[str] = (),
    parse: Callable[[dict[str, np.ndarray]], T] | None = None,
    action: str = "rebuilding it",
) -> dict[str, np.ndarray] | T | None:
    """The arrays of the cache file ``path`` (``parse`` of them when given), or None when it
    is missing (silently: a first build) or damaged: unreadable, cut short, garbled, missing
    one of ``required_keys``, or refused by ``parse`` (which raises one of
    `CACHE_READ_ERRORS` on inconsistent content). A damaged file gets one warning line naming
    it and what happens now (``action``); the caller rebuilds the entry and overwrites the
    file."""
    path = Path(path)
    if not path.is_file():
        return None
    try:
        arrays = _read_all(path)
        missing = [k for k in required_keys if k not in arrays]
        if missing:
            raise KeyError(f"missing {', '.join(missing)}")
        return parse(arrays) if parse is not None else arrays
    except CACHE_READ_ERRORS as exc:
        warn_damaged(path, _describe(exc), action)
        return None
