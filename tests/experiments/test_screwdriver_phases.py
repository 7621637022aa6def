"""Experiment 4's loading steer without a simulation: the palm levels the pinch axis."""

from __future__ import annotations

import numpy as np
import pytest

from hom.commands import Observation
from hom.experiments.screwdriver import level_pinch_twist
from hom.spatial import exp_so3, rotation_from_rpy


def _obs(x_M: np.ndarray, R_WP: np.ndarray) -> Observation:
    X_WP = np.eye(4)
    X_WP[:3, :3] = R_WP
    extra = {f"pinch_axis_{c}": float(v) for c, v in zip("xyz", x_M, strict=True)}
    return Observation(t=0.0, t_phase=0.0, distances={}, in_contact={}, object_height=0.1,
                       extra=extra, object_pose=np.eye(4), palm_pose=X_WP)


@pytest.mark.parametrize("slope_deg", [10.0, -16.6, 3.0])
def test_the_palm_turn_lowers_the_pinch_axis_slope(slope_deg):
    """Turning the palm (and the pinch with it) by the commanded body twist for a short time
    reduces the pinch axis's slope, at twice the slope per second (capped)."""
    R_WP = rotation_from_rpy(np.array([0.3, -1.1, 2.0]))
    a = np.deg2rad(slope_deg)
    x_M = np.array([np.cos(a) * np.cos(0.7), np.cos(a) * np.sin(0.7), np.sin(a)])
    V = level_pinch_twist(_obs(x_M, R_WP))
    assert np.allclose(V[3:], 0.0)
    dt = 1e-3
    R_new = R_WP @ exp_so3(V[:3] * dt)  # body twist: the palm (and M with it) turns
    x_new = R_new @ R_WP.T @ x_M
    rate = (np.arcsin(x_new[2]) - a) / dt
    assert rate == pytest.approx(-min(2.0 * a, np.deg2rad(40.0)) if a > 0
                                 else -max(2.0 * a, -np.deg2rad(40.0)), rel=1e-3)
    # The turn is about a horizontal axis normal to x_M: x_M's azimuth does not change.
    az0, az1 = np.arctan2(x_M[1], x_M[0]), np.arctan2(x_new[1], x_new[0])
    assert az1 == pytest.approx(az0, abs=1e-9)


def test_no_pinch_axis_no_turn():
    o = _obs(np.array([1.0, 0.0, 0.0]), np.eye(3))
    o.extra.clear()
    assert np.allclose(level_pinch_twist(o), 0.0)
    assert np.allclose(level_pinch_twist(_obs(np.array([0.0, 0.0, 1.0]), np.eye(3))), 0.0)
