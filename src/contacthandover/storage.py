"""Files written whole or not at all: an ``.npz`` goes to a temporary file beside its target
and replaces it in one rename, so a crash or a full disk never leaves a cut file under the
target's name (caches and run folders alike)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np


def save_npz_atomic(path: Path, **arrays) -> Path:
    """Write ``arrays`` compressed to ``path`` (parents created) through a temporary file in
    the same folder and an atomic rename; returns ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".tmp{os.getpid()}.npz")
    try:
        np.savez_compressed(tmp, **arrays)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path
