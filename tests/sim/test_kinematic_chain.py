"""`robot.kinematics.KinematicChain` built from the Fetch's description (a prismatic torso and
seven revolute joints) agrees with PyBullet's forward kinematics of the loaded Fetch, is the
chain `sim.fetch.BatchIk` computes with, and its IK reaches poses of the Fetch's arm inside the
limits."""

from __future__ import annotations

import numpy as np
import pytest

from contacthandover import assets
from contacthandover.errors import AssetError
from contacthandover.robot.kinematics import KinematicChain
from contacthandover.robot.robots import FETCH

pb = pytest.importorskip("pybullet")
pytestmark = pytest.mark.sim


def test_fetch_chain_matches_pybullet_and_batch_ik():
    try:
        assets.assets_root()
    except AssetError as exc:
        pytest.skip(f"assets not available: {exc}")
    from contacthandover.sim.fetch import Fetch

    chain = KinematicChain.from_urdf(FETCH.urdf_path(), FETCH.arm.joints, FETCH.ee_link)
    assert chain.root_link == "base_link" and chain.prismatic.tolist() == list(FETCH.arm.prismatic)
    c = pb.connect(pb.DIRECT)
    try:
        fetch = Fetch(c, FETCH.urdf_path())
        rng = np.random.default_rng(0)
        q = rng.uniform(FETCH.arm.lower, FETCH.arm.upper, (20, 8))
        T_chain = chain.forward(q)
        batch_chain = fetch.batch_ik.chain
        assert (batch_chain.joints, batch_chain.ee_link) == (FETCH.arm.joints, FETCH.ee_link)
        assert np.array_equal(T_chain, fetch.batch_ik.forward(q))
        for qi, Ti in zip(q, T_chain, strict=True):
            np.testing.assert_allclose(fetch.forward_kinematics(qi), Ti, atol=2e-6)
        # IK back to poses of the arm, from random starts, inside the limits
        lo, hi = FETCH.arm.lower_array, FETCH.arm.upper_array
        qs, e_p, e_r = chain.solve_ik(chain.forward(q[:5]), rng.uniform(lo, hi, (5, 8, 8)), lo, hi)
        best = np.argmin(e_p + e_r, axis=1)
        rows = np.arange(5)
        assert (e_p[rows, best] < 1e-4).all() and (e_r[rows, best] < 1e-3).all()
        assert ((qs >= lo - 1e-12) & (qs <= hi + 1e-12)).all()
    finally:
        pb.disconnect(c)
