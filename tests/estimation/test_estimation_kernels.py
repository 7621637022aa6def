"""The compiled contact estimation (hom.estimation.kernels) against the reference path:
libigl's closest points, ComplementaryFilter objects, roll_slide_gdot and the Python tracer."""

from __future__ import annotations

import numpy as np
import pytest

from hom.estimation import kernels as ek
from hom.estimation.surface import Surface, capsule_parts, icosphere, uv_sphere
from hom.sim.surfaces import ContactEstimator
from hom.spatial import exp_so3, make_T


def bumpy(R: float = 0.02, n_lat: int = 16, n_lon: int = 24) -> Surface:
    V, F = uv_sphere(1.0, n_lat, n_lon)
    lat = np.arcsin(np.clip(V[:, 2], -1, 1))
    lon = np.arctan2(V[:, 1], V[:, 0])
    r = R * (1 + 0.15 * np.sin(3 * lon) * np.cos(lat) ** 2 * np.sin(2 * lat + 0.3))
    return Surface(V * r[:, None], F)


SURFACES = {
    "icosphere": lambda: Surface(*icosphere(0.02, 3)),
    "bumpy": bumpy,
    "capsule": lambda: Surface.from_parts(capsule_parts(0.008, 0.03, 24, 6)),
}


@pytest.mark.parametrize("name", sorted(SURFACES))
def test_bvh_closest_point_is_libigls(name):
    s = SURFACES[name]()
    arrs = ek.surface_arrays(s)
    rng = np.random.default_rng(1)
    ext = np.ptp(s.vertices, axis=0).max()
    out = np.empty(3)
    X = np.eye(4)
    for p in rng.uniform(-ext, ext, size=(300, 3)):
        ref = s.closest_point(p)
        ek.closest_world(p, X, *arrs, out)
        assert np.linalg.norm(out - p) == pytest.approx(ref.distance, rel=1e-9, abs=1e-12)
        np.testing.assert_allclose(out, ref.point, atol=1e-9)
    # the brute force agrees too (a posed body: world in, world out)
    X = make_T(exp_so3(np.array([0.3, -0.2, 0.5])), np.array([0.1, -0.05, 0.2]))
    for p in rng.uniform(-ext, ext, size=(20, 3)):
        p_W = X[:3, :3] @ p + X[:3, 3]
        ek.closest_world(p_W, X, *arrs, out)
        bf = s.closest_point_bruteforce(p)
        np.testing.assert_allclose(out, X[:3, :3] @ bf.point + X[:3, 3], atol=1e-9)


def _pose(rng, scale=0.01):
    return make_T(exp_so3(rng.normal(size=3) * 0.3), rng.normal(size=3) * scale)


@pytest.mark.parametrize("finger,obj", [("capsule", "icosphere"), ("icosphere", "bumpy")])
def test_estimator_fast_path_matches_the_reference(finger, obj):
    """A finger rolling and sliding on an object for 200 periods: the same closest points,
    action points and normals from both paths (to rounding, compounded over the run)."""
    sf, so = SURFACES[finger](), SURFACES[obj]()
    est = {fast: ContactEstimator.from_surfaces({1: sf}, so, fast=fast) for fast in (True, False)}
    rng = np.random.default_rng(7)
    X1, X0 = _pose(rng), _pose(rng)
    # points near both surfaces: the object's surface point along some direction
    p = so.closest_point(X0[:3, :3].T @ (np.array([0.0, 0.0, 0.05]) - X0[:3, 3])).point
    p = X0[:3, :3] @ p + X0[:3, 3]
    hint = np.array([0.0, 1.0, 0.0])
    for e in est.values():
        p1, p0 = e.closest_points(1, p, X1, X0)
        e.start(1, p1, p0, X1, X0, hint)
    a = est[True].action_points(1)
    b = est[False].action_points(1)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_allclose(x, y, atol=1e-12)
    dR1 = exp_so3(rng.normal(size=3) * 0.002)
    dR0 = exp_so3(rng.normal(size=3) * 0.002)
    for i in range(200):
        X1 = X1.copy()
        X1[:3, :3] = X1[:3, :3] @ dR1
        X1[:3, 3] += rng.normal(size=3) * 1e-4
        X0 = X0.copy()
        X0[:3, :3] = X0[:3, :3] @ dR0
        q = p + rng.normal(size=3) * 2e-3
        v_roll = rng.normal(size=2) * (0.5 if i % 3 else 0.0)
        v_slide = rng.normal(size=2) * (0.02 if i % 4 else 0.0)
        res = {}
        for fast, e in est.items():
            p1, p0 = e.closest_points(1, q, X1, X0)
            res[fast] = (p1, p0, *e.step(1, v_roll, v_slide, p1, p0, X1, X0, 0.002))
        for x, y in zip(res[True], res[False], strict=True):
            np.testing.assert_allclose(x, y, atol=1e-9)
    for e in est.values():
        e.stop(1)
        assert not e.active(1)


def test_filter_state_layout_round_trips():
    s = SURFACES["icosphere"]()
    arrs = ek.surface_arrays(s)
    st = np.empty(ek.STATE_SIZE)
    ek.filter_reset(st, np.array([0.0, 0.0, 0.03]), np.array([1.0, 0.0, 0.0]), True, *arrs, 40.0)
    frame = st[3:12].reshape(3, 3)
    np.testing.assert_allclose(frame.T @ frame, np.eye(3), atol=1e-12)
    assert st[13] == 40.0
    assert s.closest_point(st[:3]).distance < 1e-12


def _contact_frame_numpy(est: ContactEstimator, k, cop, nrm, X1, X0):
    """The controller's former arithmetic: closest points, then the normal in numpy."""
    p1, p0 = est.closest_points(k, cop, X1, X0)
    d1 = p1 - cop
    n1 = d1 / np.linalg.norm(d1) if np.linalg.norm(d1) > 1e-5 else -nrm
    if n1 @ -nrm < 0.0:
        n1 = -nrm
    return p1, p0, n1


@pytest.mark.parametrize("finger,obj", [("capsule", "icosphere"), ("icosphere", "bumpy")])
def test_contact_frame_is_the_closest_points_and_normal(finger, obj):
    """One compiled call equals closest points + the normal in numpy to the bit (fast path)
    and to rounding (the reference path), including the zero-penetration and the
    against-the-surface-normal cases."""
    sf, so = SURFACES[finger](), SURFACES[obj]()
    est = {fast: ContactEstimator.from_surfaces({1: sf}, so, fast=fast) for fast in (True, False)}
    rng = np.random.default_rng(3)
    cases = {"offset": 0, "on the finger": 0, "against": 0}
    for i in range(300):
        X1, X0 = _pose(rng), _pose(rng)
        cop = rng.normal(size=3) * 0.02
        nrm = rng.normal(size=3)
        nrm /= np.linalg.norm(nrm)
        if i % 10 == 0:  # the CoP on the finger's surface: its point, the surface normal
            cop = est[True].closest_points(1, cop, X1, X0)[0]
        ref = _contact_frame_numpy(est[True], 1, cop, nrm, X1, X0)
        got = est[True].contact_frame(1, cop, nrm, X1, X0)
        for x, y in zip(got, ref, strict=True):
            np.testing.assert_array_equal(x, y)
        slow = est[False].contact_frame(1, cop, nrm, X1, X0)
        for x, y in zip(slow, got, strict=True):
            np.testing.assert_allclose(x, y, atol=1e-9)
        d = np.linalg.norm(got[0] - cop)
        if d <= ek.MIN_NORMAL_OFFSET:
            cases["on the finger"] += 1
        elif np.array_equal(got[2], -nrm):
            cases["against"] += 1
        else:
            cases["offset"] += 1
    assert all(cases.values()), cases


@pytest.mark.parametrize("fast", [True, False])
def test_contact_step_is_contact_frame_then_step(fast):
    """One call for a finger whose filters run equals contact_frame, then step on its
    points: to the bit, over 100 periods (the filters' states too)."""
    sf, so = SURFACES["capsule"](), SURFACES["icosphere"]()
    a, b = (ContactEstimator.from_surfaces({1: sf}, so, fast=fast) for _ in range(2))
    rng = np.random.default_rng(11)
    X1, X0 = _pose(rng), _pose(rng)
    cop = so.closest_point(X0[:3, :3].T @ (np.array([0.0, 0.0, 0.05]) - X0[:3, 3])).point
    cop = X0[:3, :3] @ cop + X0[:3, 3]
    nrm = np.array([0.0, 0.0, 1.0])
    for e in (a, b):
        p1, p0, _ = e.contact_frame(1, cop, nrm, X1, X0)
        e.start(1, p1, p0, X1, X0, np.array([0.0, 1.0, 0.0]))
    for i in range(100):
        X1 = X1.copy()
        X1[:3, 3] += rng.normal(size=3) * 1e-4
        q = cop + rng.normal(size=3) * 2e-3
        v_roll = rng.normal(size=2) * (0.5 if i % 3 else 0.0)
        v_slide = rng.normal(size=2) * 0.02
        got = a.contact_step(1, q, nrm, v_roll, v_slide, X1, X0, 0.002)
        p1, p0, n1 = b.contact_frame(1, q, nrm, X1, X0)
        ref = (p1, p0, n1, *b.step(1, v_roll, v_slide, p1, p0, X1, X0, 0.002)[:2])
        for x, y in zip(got, ref, strict=True):
            np.testing.assert_array_equal(x, y)
    for x, y in zip(a.action_points(1), b.action_points(1), strict=True):
        np.testing.assert_array_equal(x, y)
