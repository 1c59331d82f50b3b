"""Process-wide set-up: seeding and logging."""

from __future__ import annotations

import logging
import os
import random

import numpy as np

LOG_FORMAT = "%(asctime)s %(levelname)-7s %(name)s: %(message)s"


def seed_everything(seed: int) -> np.random.Generator:
    """Seed python, numpy and torch (if importable); return a numpy Generator for `seed`."""
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool):
        from contacthandover.errors import InputError

        raise InputError(f"seed must be an integer, got {seed!r}")
    seed = int(seed)
    random.seed(seed)
    np.random.seed(seed % (2**32))  # noqa: NPY002 - seeding the legacy global RNG is the point
    os.environ.setdefault("PYTHONHASHSEED", str(seed))
    try:
        import torch

        torch.manual_seed(seed)
    except ImportError:  # pragma: no cover - torch is a hard dependency
        pass
    return np.random.default_rng(seed)


def setup_logging(level: str | int = "INFO") -> None:
    """Configure the root logger once (idempotent)."""
    if isinstance(level, str):
        level = getattr(logging, level.upper(), logging.INFO)
    root = logging.getLogger()
    if not root.handlers:
        logging.basicConfig(level=level, format=LOG_FORMAT)
    root.setLevel(level)
