"""hom.sim.finger_chains: the fingers' poses and palm-relative body Jacobians against Drake."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.multibody.tree import JacobianWrtVariable

from hom.experiments import free_motion
from hom.hands.search import load_hand
from hom.sim.finger_chains import FingerChains
from hom.sim.runner import build_run


@pytest.mark.parametrize("hand", ["custom_a", "custom_b"])
def test_chains_match_drake_at_random_configurations(hand):
    r = build_run(load_hand(hand), free_motion.timeline())
    try:
        plant, palm = r.sim.plant, r.sim.palm_body
        bodies = [f.body for f in r.controller.fingers]
        # The object hangs from the world by a free joint: not a chain from the palm.
        chains = FingerChains(plant, palm, [*bodies, r.sim.object_body])
        assert chains.exact.tolist() == [True] * len(bodies) + [False]
        ctx = plant.CreateDefaultContext()
        rng = np.random.default_rng(1)
        lo, hi = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
        hand_q = r.sim.hand_q_idx
        for _ in range(5):
            q = plant.GetPositions(ctx)
            q[hand_q] = rng.uniform(lo[hand_q], hi[hand_q])
            q[r.sim.palm_q_idx] = rng.uniform(-0.3, 0.3, 6)  # the palm moved and turned
            plant.SetPositions(ctx, q)
            X_WP = plant.EvalBodyPoseInWorld(ctx, palm).GetAsMatrix4()
            X, J = chains.compute(X_WP, np.ascontiguousarray(plant.GetPositions(ctx)))
            for k, body in enumerate(bodies):
                X_ref = plant.EvalBodyPoseInWorld(ctx, body).GetAsMatrix4()
                J_ref = plant.CalcJacobianSpatialVelocity(
                    ctx, JacobianWrtVariable.kV, body.body_frame(), np.zeros(3),
                    palm.body_frame(), body.body_frame())
                np.testing.assert_allclose(X[k], X_ref, atol=1e-13)
                np.testing.assert_allclose(J[k], J_ref, atol=1e-13)
            # Only the requested fingers are computed.
            which = np.zeros(len(chains.exact), bool)
            which[1] = True
            X1, J1 = chains.compute(X_WP, np.ascontiguousarray(plant.GetPositions(ctx)), which)
            np.testing.assert_array_equal(X1[1], X[1])
            np.testing.assert_array_equal(J1[1], J[1])
    finally:
        r.close()
