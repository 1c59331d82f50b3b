"""Shared fixtures: small analytic meshes and grids."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh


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
