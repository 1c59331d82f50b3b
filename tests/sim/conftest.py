"""Shared PyBullet worlds for the sim tests (built once per module)."""

from __future__ import annotations

import pytest

from contacthandover import assets
from contacthandover.errors import AssetError


def _require_assets() -> None:
    try:
        assets.assets_root()
    except AssetError as exc:
        pytest.skip(f"assets not available: {exc}")


@pytest.fixture(scope="module")
def sim_assets() -> None:
    """Skips the module's tests when the project's assets are not available."""
    _require_assets()


@pytest.fixture(scope="module")
def world():
    """The handover world with the ContactDB hammer (a fast decomposition), seed 0."""
    _require_assets()
    from contacthandover.sim.world import HandoverWorld

    with HandoverWorld("hammer", seed=0) as w:
        yield w


@pytest.fixture(scope="module")
def grasped_mug():
    """The mug world (seed 0) after a successful top-down grasp (lifted and carried), its
    saved PyBullet state and the grasp record."""
    _require_assets()
    import numpy as np
    import pybullet as pb

    from contacthandover.sim.grasp_execution import execute_ranked_grasps, top_down_grasp
    from contacthandover.sim.world import HandoverWorld

    with HandoverWorld("mug", seed=0) as w:
        T, width = top_down_grasp(w, depth_m=0.035)
        res = execute_ranked_grasps(w, T[None], np.array([width]))
        assert res.success, res.attempts
        yield w, pb.saveState(physicsClientId=w.client), res
