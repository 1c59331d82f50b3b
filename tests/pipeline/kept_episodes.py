"""The real pipeline (`contacthandover.pipeline`) as a benchmark episode module whose
``release`` keeps each prepared (object, seed) open in `KEPT` instead of closing it: a test
runs a serial benchmark through it, then inspects the shared state the episodes left (and
calls `contacthandover.pipeline.release` itself). Everything else is the pipeline's own."""

from __future__ import annotations

from contacthandover.pipeline import Prepared, artifacts, prepare, run_method

__all__ = ["KEPT", "artifacts", "prepare", "release", "run_method"]

KEPT: dict[tuple[str, int], Prepared] = {}


def release(prepared: Prepared) -> None:
    """Keep ``prepared`` for the test (serial executor: the same process)."""
    KEPT[(prepared.object_name, prepared.seed)] = prepared
