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
def world():
    """The handover world with the ContactDB hammer (a fast decomposition), seed 0."""
    _require_assets()
    from contacthandover.sim.world import HandoverWorld

    with HandoverWorld("hammer", seed=0) as w:
        yield w
