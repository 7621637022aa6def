"""The pin-pusher pregrasp: pinch at clearance, finger 3 below the pinch facing the push
direction, finger clearances, the reach check, the cache."""

from __future__ import annotations

import time

import numpy as np
import pytest

from hom.errors import HomError
from hom.hands.pusher_pregrasp import PusherPinchRequest, pusher_pregrasp, solve_pusher_pregrasp
from hom.hands.search import load_hand


@pytest.fixture(scope="module")
def solved():
    cfg = load_hand("custom_b")
    return cfg, solve_pusher_pregrasp(cfg)


def test_pinch_and_pusher_where_requested(solved):
    cfg, res = solved
    req = PusherPinchRequest()
    d1, d2, d3 = res.distances
    assert abs(d1 - req.clearance) < 0.001 and abs(d2 - req.clearance) < 0.001, res.distances
    assert abs(d3 - req.pusher_clearance) < 0.001
    assert res.antipodal < -0.95
    # Finger 3's normal along the push direction (across the pinch axis, away from the palm),
    # with its lever arm under the pinch line.
    assert res.push_alignment > 0.95
    assert abs(res.below - req.below) < 0.003
    assert res.finger_clearance > 0.5 * req.finger_clearance
    # Finger 3 can press the cylinder below the pinch, facing the push direction; the check
    # above the pinch reports a place and a facing (a local solve: no claim it gets there).
    dist, lever, align = res.reach[0]
    assert dist < 0.0 and abs(lever - req.below) < 0.008 and align > 0.95
    assert len(res.reach) == 2 and all(np.isfinite(res.reach[1]))
    moved = {n for n, v in res.pregrasp.joints.items()
             if abs(v - {**cfg.healthy, **cfg.pregrasp.joints}.get(n, 0.0)) > 1e-6}
    assert moved <= set(cfg.fingers[0].joints) | set(cfg.fingers[1].joints) \
        | set(cfg.fingers[2].joints)


def test_cached_by_content(solved):
    cfg, res = solved
    first = pusher_pregrasp(cfg)  # solves and stores (or finds an earlier run's entry)
    t0 = time.perf_counter()
    again = pusher_pregrasp(cfg)
    assert time.perf_counter() - t0 < 0.5
    assert again.pregrasp.joints == first.pregrasp.joints
    assert np.allclose(again.pregrasp.palm_xyz, first.pregrasp.palm_xyz)
    assert again.reach == first.reach and len(again.reach) == 2
    np.testing.assert_allclose(first.distances, res.distances, atol=1e-4)


def test_missing_finger_is_a_clear_error():
    cfg = load_hand("custom_a")
    with pytest.raises(HomError, match="finger 4"):
        solve_pusher_pregrasp(cfg, request=PusherPinchRequest(pusher=4))


def test_pinch_first_where_finger_3_would_cost_the_pinch():
    """custom_a: the joint solve's compromise with finger 3 leaves its pinch less than
    antipodal (n1 . n2 = -0.935); finger 3's terms are weighed down until the pinch is kept,
    and finger 3 starts where that solve put it (clear of the cylinder, not pressing)."""
    req = PusherPinchRequest()
    res = solve_pusher_pregrasp(load_hand("custom_a"))
    assert res.pinch_first
    d1, d2, d3 = res.distances
    assert max(abs(d1 - req.clearance), abs(d2 - req.clearance)) <= req.pinch_tol
    assert res.antipodal <= -req.antipodal_min
    assert d3 > 0.0


def test_no_pinch_first_where_the_pinch_is_kept(solved):
    assert not solved[1].pinch_first
