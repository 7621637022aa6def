"""Complementary filter (paper eqs. 4-6): gain schedule, convergence, tracking."""

from __future__ import annotations

import numpy as np
import pytest

from hom.estimation.filter import ComplementaryFilter, filter_gain
from hom.estimation.surface import Surface, capped_cylinder, icosphere

R = 0.02
K_MIN, K_MAX, ALPHA = 5.0, 50.0, 0.01
DT = 0.002


@pytest.fixture(scope="module")
def sphere() -> Surface:
    return Surface(*icosphere(R, 3))


@pytest.fixture(scope="module")
def cylinder() -> Surface:
    return Surface(*capped_cylinder(0.01, 0.06, n_around=32))


def test_gain_schedule():
    assert filter_gain(0.0, K_MIN, K_MAX, ALPHA) == K_MIN
    k_alpha = filter_gain(ALPHA, K_MIN, K_MAX, ALPHA)
    assert k_alpha == pytest.approx(K_MIN + (1 - np.exp(-3)) * (K_MAX - K_MIN))
    assert k_alpha == pytest.approx(K_MIN + 0.95 * (K_MAX - K_MIN), rel=2e-3)
    assert filter_gain(100 * ALPHA, K_MIN, K_MAX, ALPHA) == pytest.approx(K_MAX)
    speeds = np.linspace(0, 3 * ALPHA, 20)
    assert np.all(np.diff([filter_gain(s, K_MIN, K_MAX, ALPHA) for s in speeds]) > 0)
    with pytest.raises(ValueError):
        ComplementaryFilter(Surface(*icosphere(1.0, 1)), 2.0, 1.0, ALPHA)


def test_reset_snaps_to_the_surface_with_hinted_tangent(sphere):
    f = ComplementaryFilter(sphere, K_MIN, K_MAX, ALPHA)
    p = f.reset([0.0, 0.0, 0.05], y_hint=[1.0, 0.2, 0.0])
    assert np.linalg.norm(p) == pytest.approx(R, rel=5e-3)
    assert f.frame[2, 0] > 0.99  # outward normal
    assert f.frame[0, 1] > 0.98  # y along the hint's tangent part
    assert np.allclose(f.frame.T @ f.frame, np.eye(3))
    assert np.allclose(f.T_BC[:3, 3], p)
    assert np.allclose(f.curvature_tensor(), np.eye(2) / R, atol=0.04 / R)


def test_converges_to_a_fixed_measurement_at_rate_k_min(sphere):
    f = ComplementaryFilter(sphere, K_MIN, K_MAX, ALPHA)
    target = sphere.closest_point([1.0, 0.0, 0.0]).point
    f.reset([1.0, 0.0, 0.1])  # about 2 mm away along the surface
    d = []
    for _ in range(200):  # 0.4 s = 2 time constants
        f.step([0.0, 0.0], target, DT)
        d.append(np.linalg.norm(f.p_BC - target))
    d = np.array(d)
    t = DT * np.arange(1, 201)
    assert np.all(np.diff(d) < 0)
    rate = -np.polyfit(t[20:], np.log(d[20:]), 1)[0]
    # discrete rate -log(1 - k dt)/dt = 1.005 k; the chord-vs-arc and the mesh add a little
    assert rate == pytest.approx(K_MIN, rel=0.05)
    assert f.gain == K_MIN


def test_tracks_a_point_moving_at_the_reference_speed(cylinder):
    """A measured contact sliding along the cylinder's axis at v: with the matching reference
    the estimate is one step ahead (step() returns p_BC[t+1], eq. 4, from the measurement at
    t); with no reference it lags by v / k_min, the filter's smoothing."""
    v = 0.02
    start = np.array([0.01, 0.0, -0.02])
    for g_speed, max_lag in ((v, 1.001 * v * DT), (0.0, None)):
        f = ComplementaryFilter(cylinder, K_MIN, K_MAX, ALPHA, p0=start, y_hint=[0, 0, 1])
        lags = []
        for i in range(1, 501):  # 1 s, 20 mm
            measured = start + [0.0, 0.0, v * i * DT]
            g_ref = f.frame[:, 1:].T @ np.array([0.0, 0.0, g_speed])
            f.step(g_ref, measured, DT)
            lags.append(measured[2] - f.p_BC[2])
            assert abs(f.p_BC[1]) < 1e-9 and np.hypot(*f.p_BC[:2]) == pytest.approx(0.01)
        if max_lag is not None:
            assert max(np.abs(lags)) < max_lag
            assert f.gain == pytest.approx(filter_gain(v, K_MIN, K_MAX, ALPHA))
        else:
            # discrete steady state: lag = v dt / (1 - (1 - k dt)) = v / k
            assert lags[-1] == pytest.approx(v / K_MIN, rel=0.02)
            assert max(lags) <= v / K_MIN * 1.001
