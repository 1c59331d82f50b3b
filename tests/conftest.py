"""Shared fixtures: small analytic meshes and grids; one math thread per xdist worker."""

from __future__ import annotations

import os

if os.environ.get("PYTEST_XDIST_WORKER"):
    # `make test` runs one worker per core: a worker's OpenBLAS, OpenMP or torch threads
    # would only fight the other workers for the cores (OpenBLAS's spinning threads made
    # the ICP of the real maps' refusal test several times slower under load). Set before
    # numpy is imported here, inherited by the CLI subprocesses the tests start.
    for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_name, "1")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import trimesh  # noqa: E402

if os.environ.get("PYTEST_XDIST_WORKER"):
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)  # numpy may have been imported (with its threads) before this file
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover - torch is a dependency
        pass


@pytest.fixture
def box_mesh() -> trimesh.Trimesh:
    """A 0.10 x 0.06 x 0.04 m box centred at the origin."""
    return trimesh.creation.box(extents=(0.10, 0.06, 0.04))


@pytest.fixture
def sphere_mesh() -> trimesh.Trimesh:
    """A sphere of radius 0.05 m centred at the origin."""
    return trimesh.creation.icosphere(subdivisions=4, radius=0.05)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)


def pytest_collection_modifyitems(config, items) -> None:
    """Tests that share a module-scoped fixture run on one xdist worker (``make test`` runs
    ``--dist loadgroup``): spread over two workers, such a fixture (a prepared scene, a small
    benchmark) would be built once on each."""
    for item in items:
        info = getattr(item, "_fixtureinfo", None)
        if info is None:
            continue
        for name in item.fixturenames:
            defs = info.name2fixturedefs.get(name) or ()
            if defs and defs[-1].scope == "module":
                item.add_marker(pytest.mark.xdist_group(item.module.__name__))
                break
