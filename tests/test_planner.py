"""hom.planner: the per-finger bounded least-squares motion planner (paper eq. 2).

The compiled kernel itself (numba cache location, agreement with DAQP and scipy to 1e-9) is
tested in test_planner_kernel.py.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.optimize import lsq_linear

import hom.planner as planner_module
from hom.errors import HomError
from hom.gcf import SEP
from hom.planner import (
    FingerPlanner,
    PlannerWeights,
    box_bounds,
    clamp_separation,
    solve_box_qp,
)

DT = 0.002


# ---------------------------------------------------------------- independent references


def cost(u, A, b, v_ref, theta, theta_h, wt: PlannerWeights) -> float:
    """Eq. 2's objective, written out term by term."""
    e = v_ref - (A @ u + b)
    g = wt.kp_healthy * (theta_h - theta)
    return float(np.sum(wt.w * e**2) + wt.damp * u @ u + wt.healthy * (g - u) @ (g - u))


def cost_grad(u, A, b, v_ref, theta, theta_h, wt: PlannerWeights) -> np.ndarray:
    e = v_ref - (A @ u + b)
    g = wt.kp_healthy * (theta_h - theta)
    return -2 * A.T @ (wt.w * e) + 2 * wt.damp * u - 2 * wt.healthy * (g - u)


def naive_box(theta, theta_min, theta_max, u_max, dt):
    lo = np.maximum(-u_max, (theta_min - theta) / dt)
    hi = np.minimum(u_max, (theta_max - theta) / dt)
    bad = lo > hi
    # documented: a joint too far outside its limits moves back at the velocity limit
    lo[bad] = hi[bad] = np.where(theta[bad] > theta_max[bad], -u_max[bad], u_max[bad])
    return lo, hi


def lsq_reference(A, b, v_ref, theta, theta_h, wt, lo, hi) -> np.ndarray:
    """Eq. 2 as a stacked bounded linear least-squares problem, solved by scipy's BVLS."""
    n = A.shape[1]
    sw = np.sqrt(wt.w)
    M = np.vstack((sw[:, None] * A, np.sqrt(wt.damp) * np.eye(n), np.sqrt(wt.healthy) * np.eye(n)))
    y = np.concatenate((sw * (v_ref - b), np.zeros(n),
                        np.sqrt(wt.healthy) * wt.kp_healthy * (theta_h - theta)))
    free = lo < hi
    x = lo.copy()
    if free.any():
        res = lsq_linear(M[:, free], y - M[:, ~free] @ lo[~free], bounds=(lo[free], hi[free]),
                         method="bvls", tol=1e-14)
        x[free] = res.x
    return x


def brute_force_box_qp(H, f, lo, hi) -> np.ndarray:
    """Every pattern of (lower, free, upper); the best feasible stationary point wins."""
    n = len(f)
    best, best_val = None, np.inf
    for pattern in itertools.product((-1, 0, 1), repeat=n):
        p = np.array(pattern)
        x = np.where(p < 0, lo, hi).astype(float)
        free = p == 0
        if free.any():
            x[free] = np.linalg.solve(H[np.ix_(free, free)],
                                      -f[free] - H[np.ix_(free, ~free)] @ x[~free])
        if np.all(x >= lo - 1e-12) and np.all(x <= hi + 1e-12):
            val = 0.5 * x @ H @ x + f @ x
            if val < best_val:
                best, best_val = x, val
    return best


def random_problem(rng: np.random.Generator, n: int, kind: str):
    """A random finger: Jacobian-like A (angular ~1, linear ~0.05 m), references in the
    paper's ranges, and joints placed inside, at, or outside their limits."""
    scale = np.array([1, 1, 1, 0.05, 0.05, 0.05])[:, None]
    A = rng.standard_normal((6, n)) * scale
    b = rng.standard_normal(6) * np.array([0.5, 0.5, 0.5, 0.02, 0.02, 0.02])
    v_ref = rng.standard_normal(6) * np.array([0.7, 0.7, 0.7, 0.02, 0.02, 0.02])
    theta_min = rng.uniform(-1.5, -0.2, n)
    theta_max = rng.uniform(0.2, 1.5, n)
    u_max = rng.uniform(0.5, 3.0, n)
    theta = rng.uniform(theta_min, theta_max)
    if kind == "near_limits":
        at = rng.integers(0, 3, n)  # 0: at min, 1: inside, 2: at max (within a step or two)
        margin = rng.uniform(0, 2 * DT * u_max)
        theta = np.where(at == 0, theta_min + margin, np.where(at == 2, theta_max - margin, theta))
    elif kind == "outside":
        theta = theta + rng.choice([-1, 1], n) * rng.uniform(1.0, 2.0, n)
    elif kind == "big_refs":
        v_ref = v_ref * 20
    theta_h = rng.uniform(theta_min, theta_max)
    return A, b, v_ref, theta, theta_h, theta_min, theta_max, u_max


KINDS = ("interior", "near_limits", "outside", "big_refs")
WEIGHTS = {
    "default": PlannerWeights.default(),
    "no_roll": PlannerWeights.default().with_zero("roll"),
    "no_spin": PlannerWeights.default().with_zero("spin"),
    "strong_healthy": PlannerWeights(w=np.ones(6) * 3, damp=0.1, healthy=0.05, kp_healthy=5.0),
    "healthy_kp0": PlannerWeights(w=np.ones(6), damp=1e-3, healthy=1e-2, kp_healthy=0.0),
}


# ---------------------------------------------------------------- weights


def test_default_weights():
    wt = PlannerWeights.default()
    np.testing.assert_allclose(wt.w, [1, 1, 1, 1 / 0.03**2, 1 / 0.03**2, 1 / 0.03**2])
    assert wt.w[3] == pytest.approx(1111.1111, rel=1e-6)
    assert (wt.damp, wt.healthy, wt.kp_healthy) == (1e-3, 1e-5, 2.0)
    assert wt.healthy < 0.1 * wt.damp and wt.damp < 0.1 * wt.w.min()
    # 1 rad/s of spin error and 30 mm/s of sep error cost alike
    assert wt.w[0] * 1.0**2 == pytest.approx(wt.w[3] * 0.03**2)


def test_with_zero_returns_modified_copy():
    wt = PlannerWeights.default()
    no_roll = wt.with_zero("roll")
    np.testing.assert_array_equal(no_roll.w, [1, 0, 0, wt.w[3], wt.w[4], wt.w[5]])
    assert wt.w[1] == 1.0  # original untouched
    assert (no_roll.damp, no_roll.healthy, no_roll.kp_healthy) == (wt.damp, wt.healthy, 2.0)
    np.testing.assert_array_equal(wt.with_zero("spin").w[0], 0.0)
    np.testing.assert_array_equal(wt.with_zero("spin", "slide").w, [0, 1, 1, wt.w[3], 0, 0])
    np.testing.assert_array_equal(wt.with_zero("sep").w[3], 0.0)
    np.testing.assert_array_equal(wt.with_zero("roll_z").w, [1, 1, 0, *wt.w[3:]])
    with pytest.raises(KeyError):
        wt.with_zero("rolling")
    with pytest.raises(ValueError):
        PlannerWeights(w=-np.ones(6))


# ---------------------------------------------------------------- the QP data


def test_qp_matches_eq2_and_box():
    rng = np.random.default_rng(3)
    for n in (1, 3, 5):
        for kind in KINDS:
            A, b, v_ref, th, th_h, th_min, th_max, u_max = random_problem(rng, n, kind)
            for wt in WEIGHTS.values():
                P = FingerPlanner(th_min, th_max, u_max, DT, wt)
                H, f, lo, hi = P.qp(A, b, v_ref, th, th_h)
                # 1/2 u^T H u + f^T u is eq. 2's cost / 2 up to a constant: check the gradient.
                u = rng.standard_normal(n)
                np.testing.assert_allclose(H @ u + f, 0.5 * cost_grad(u, A, b, v_ref, th, th_h,
                                                                      wt), atol=1e-10)
                np.testing.assert_allclose(H, H.T, atol=0)
                lo_ref, hi_ref = naive_box(th, th_min, th_max, u_max, DT)
                np.testing.assert_allclose(lo, lo_ref, atol=1e-12)
                np.testing.assert_allclose(hi, hi_ref, atol=1e-12)
                lo2, hi2 = box_bounds(th, th_min, th_max, u_max, DT)
                np.testing.assert_array_equal(lo, lo2)
                np.testing.assert_array_equal(hi, hi2)


# ---------------------------------------------------------------- optimality


def assert_kkt(u, H, f, lo, hi, tol=1e-8):
    """Primal feasibility, and stationarity H u + f + mu_hi - mu_lo = 0 with the multipliers
    implied by the active bounds, mu >= 0 and complementary (zero on inactive bounds)."""
    assert np.all(u >= lo) and np.all(u <= hi), (u, lo, hi)
    g = H @ u + f
    scale = tol * (1 + np.abs(H).max() * np.abs(u).max() + np.abs(f).max())
    with np.errstate(invalid="ignore"):  # infinite bounds are never active
        at_lo = u <= lo + 1e-12 * (1 + np.abs(lo))
        at_hi = u >= hi - 1e-12 * (1 + np.abs(hi))
    fixed = at_lo & at_hi  # lo == hi: any multiplier sign
    mu_lo = np.where(at_lo & ~fixed, g, 0.0)
    mu_hi = np.where(at_hi & ~fixed, -g, 0.0)
    free = ~(at_lo | at_hi)
    np.testing.assert_allclose(g[free], 0.0, atol=scale)  # stationarity, free variables
    assert np.all(mu_lo >= -scale) and np.all(mu_hi >= -scale)  # dual feasibility
    residual = g - mu_lo + mu_hi
    np.testing.assert_allclose(residual[~fixed], 0.0, atol=scale)
    # complementarity: each multiplier lives only on its active bound
    assert np.all(mu_lo[~at_lo] == 0) and np.all(mu_hi[~at_hi] == 0)
    return int(np.sum((at_lo | at_hi) & ~fixed))


@pytest.mark.parametrize("n", [3, 4, 5])
def test_kkt_on_random_problems(n):
    rng = np.random.default_rng(10 + n)
    n_active = 0
    n_problems = 0
    for kind in KINDS:
        for wname, wt in WEIGHTS.items():
            for _ in range(20):  # 400 problems per n, 1200 in all
                A, b, v_ref, th, th_h, th_min, th_max, u_max = random_problem(rng, n, kind)
                P = FingerPlanner(th_min, th_max, u_max, DT, wt)
                u = P.solve(A, b, v_ref, th, th_h)
                assert P.last_solver == "active_set" and P.last_status == 1, wname
                H, f, lo, hi = P.qp(A, b, v_ref, th, th_h)
                # exact up to rounding: KKT to 1e-11 of the problem's scale
                n_active += assert_kkt(u, H, f, lo, hi, tol=1e-11) > 0
                n_problems += 1
                # the joint-space consequences of the box
                assert np.all(th_min - 1e-12 <= th + DT * u) or kind == "outside"
                assert np.all(th + DT * u <= th_max + 1e-12) or kind == "outside"
                assert np.all(np.abs(u) <= u_max)
    assert n_active > 0.3 * n_problems  # the test exercises active bounds


@pytest.mark.parametrize("n", [2, 3, 4])
def test_agrees_with_scipy_bvls_and_brute_force(n):
    rng = np.random.default_rng(20 + n)
    for kind in KINDS:
        for wt in WEIGHTS.values():
            for _ in range(5):
                A, b, v_ref, th, th_h, th_min, th_max, u_max = random_problem(rng, n, kind)
                P = FingerPlanner(th_min, th_max, u_max, DT, wt)
                u = P.solve(A, b, v_ref, th, th_h)
                H, f, lo, hi = P.qp(A, b, v_ref, th, th_h)
                u_bf = brute_force_box_qp(H, f, lo, hi)
                u_ls = lsq_reference(A, b, v_ref, th, th_h, wt, lo, hi)
                args = (A, b, v_ref, th, th_h, wt)
                tol = 1e-6 * (1 + np.abs(u_bf).max())
                np.testing.assert_allclose(u, u_bf, atol=tol)
                np.testing.assert_allclose(u, u_ls, atol=tol)
                assert cost(u, *args) <= cost(u_bf, *args) + 1e-10 * (1 + cost(u_bf, *args))


def test_feasible_reference_is_tracked_exactly():
    rng = np.random.default_rng(4)
    for n in (3, 4, 5):
        for _ in range(20):
            wt = PlannerWeights(w=rng.uniform(0.5, 2000, 6), damp=0.0, healthy=0.0)
            A = rng.standard_normal((6, n)) * np.array([1, 1, 1, 0.05, 0.05, 0.05])[:, None]
            b = rng.standard_normal(6) * 0.1
            u_star = rng.uniform(-0.5, 0.5, n)
            P = FingerPlanner(-np.ones(n), np.ones(n), 2.0, DT, wt)
            u = P.solve(A, b, A @ u_star + b, np.zeros(n), rng.uniform(-1, 1, n))
            np.testing.assert_allclose(u, u_star, atol=1e-8)


def test_single_joint_closed_form():
    """n = 1: u = clip(a^T W r + w_h k_p (theta_h - theta)) / (a^T W a + w_d + w_h))."""
    rng = np.random.default_rng(5)
    wt = PlannerWeights(w=rng.uniform(0.1, 2, 6), damp=0.01, healthy=0.003, kp_healthy=3.0)
    for _ in range(30):
        a = rng.standard_normal(6)
        b, v_ref = rng.standard_normal(6), rng.standard_normal(6)
        th, th_h = rng.uniform(-1, 1), rng.uniform(-1, 1)
        P = FingerPlanner([-1.0], [1.0], 1.5, DT, wt)
        u = P.solve(a[:, None], b, v_ref, [th], [th_h])
        lo, hi = max(-1.5, (-1 - th) / DT), min(1.5, (1 - th) / DT)
        num = a @ (wt.w * (v_ref - b)) + wt.healthy * wt.kp_healthy * (th_h - th)
        u_cf = np.clip(num / (a @ (wt.w * a) + wt.damp + wt.healthy), lo, hi)
        np.testing.assert_allclose(u, [u_cf], atol=1e-12)


def test_healthy_pull_without_task():
    """A = 0: only damping and the healthy pull act, u = w_h k_p (theta_h - theta)/(w_d + w_h)."""
    wt = PlannerWeights.default()
    n = 4
    th = np.array([0.1, -0.2, 0.3, 0.0])
    th_h = np.array([0.2, 0.2, -0.1, 0.0])
    P = FingerPlanner(-np.ones(n), np.ones(n), 2.0, DT, wt)
    u = P.solve(np.zeros((6, n)), np.zeros(6), np.zeros(6), th, th_h)
    expected = wt.healthy * wt.kp_healthy * (th_h - th) / (wt.damp + wt.healthy)
    np.testing.assert_allclose(u, expected, atol=1e-13)
    assert np.all(np.sign(u[:3]) == np.sign(th_h - th)[:3])


def test_weights_override_and_zeroed_components():
    rng = np.random.default_rng(6)
    A, b, v_ref, th, th_h, th_min, th_max, u_max = random_problem(rng, 4, "interior")
    P = FingerPlanner(th_min, th_max, u_max, DT, PlannerWeights.default())
    other = WEIGHTS["strong_healthy"]
    u_override = P.solve(A, b, v_ref, th, th_h, weights=other)
    u_other = FingerPlanner(th_min, th_max, u_max, DT, other).solve(A, b, v_ref, th, th_h)
    np.testing.assert_allclose(u_override, u_other, atol=1e-12)
    # back to the planner's own weights (the cache must not stick)
    u_default = P.solve(A, b, v_ref, th, th_h)
    u_fresh = FingerPlanner(th_min, th_max, u_max, DT, PlannerWeights.default()).solve(
        A, b, v_ref, th, th_h)
    np.testing.assert_allclose(u_default, u_fresh, atol=1e-12)
    # from a healthy pull to none (kp = 0): the cached healthy column must be cleared
    kp0 = WEIGHTS["healthy_kp0"]
    u_kp0 = P.solve(A, b, v_ref, th, th_h, weights=kp0)
    u_kp0_fresh = FingerPlanner(th_min, th_max, u_max, DT, kp0).solve(A, b, v_ref, th, th_h)
    np.testing.assert_allclose(u_kp0, u_kp0_fresh, atol=1e-12)
    np.testing.assert_allclose(u_kp0, P.solve(A, b, v_ref, th, th + 1.0, weights=kp0),
                               atol=1e-12)  # theta_healthy has no effect with kp = 0
    # a zeroed component's reference has no effect on the solution
    no_roll = PlannerWeights.default().with_zero("roll")
    v2 = v_ref.copy()
    v2[[1, 2]] += [5.0, -3.0]
    np.testing.assert_allclose(P.solve(A, b, v_ref, th, th_h, no_roll),
                               P.solve(A, b, v2, th, th_h, no_roll), atol=1e-12)


# ---------------------------------------------------------------- limits


def test_joint_position_limits_through_theta_plus_dt_u():
    n = 3
    wt = PlannerWeights.default()
    th_min, th_max = -np.ones(n), np.ones(n)
    P = FingerPlanner(th_min, th_max, 2.0, DT, wt)
    A = np.zeros((6, n))
    A[3, :] = [0.05, 0.03, 0.02]  # every joint moves the finger along the normal
    v_ref = np.array([0, 0, 0, 1.0, 0, 0])  # far more than the joints can do: push to limits
    th = np.array([1.0 - 0.001, 0.2, 1.0])  # joint 0 a little under its limit, joint 2 at it
    u = P.solve(A, np.zeros(6), v_ref, th, th)
    assert th[0] + DT * u[0] == pytest.approx(1.0, abs=1e-12)  # stops exactly at theta_max
    assert u[1] == pytest.approx(2.0)  # velocity limit
    assert u[2] == 0.0
    assert np.all(th + DT * u <= th_max + 1e-15)
    # pushing the other way, joint 0 may move freely back
    u = P.solve(A, np.zeros(6), -v_ref, th, th)
    np.testing.assert_allclose(u, [-2.0, -2.0, -2.0])


def test_joints_outside_limits_move_back():
    n = 2
    P = FingerPlanner(-np.ones(n), np.ones(n), 2.0, DT, PlannerWeights.default())
    A = np.zeros((6, n))
    A[3] = [0.05, 0.05]
    # far outside (1 rad): lo > hi, so the velocity limit wins, back toward the limit
    th = np.array([2.0, -2.0])
    u = P.solve(A, np.zeros(6), np.array([0, 0, 0, 1.0, 0, 0]), th, np.zeros(n))
    np.testing.assert_allclose(u, [-2.0, 2.0])
    # barely outside: back inside within one step, whatever the reference says
    th = np.array([1.0 + 1e-3, -1.0 - 1e-3])
    for s in (-1.0, 1.0):
        u = P.solve(A, np.zeros(6), np.array([0, 0, 0, s, 0, 0]), th, np.zeros(n))
        assert -1.0 - 1e-12 <= th[0] + DT * u[0] <= 1.0 + 1e-12
        assert -1.0 - 1e-12 <= th[1] + DT * u[1] <= 1.0 + 1e-12


def test_invalid_limits_rejected():
    with pytest.raises(ValueError):
        FingerPlanner([0.0, 1.0], [1.0, 0.5], 1.0, DT, PlannerWeights.default())
    with pytest.raises(ValueError):
        FingerPlanner([0.0], [1.0], -1.0, DT, PlannerWeights.default())
    with pytest.raises(ValueError):
        FingerPlanner([0.0], [1.0], 1.0, 0.0, PlannerWeights.default())


# ---------------------------------------------------------------- the numpy fallback


@pytest.mark.parametrize("n", [1, 3, 5])
def test_active_set_fallback_matches_brute_force(n):
    rng = np.random.default_rng(30 + n)
    for kind in KINDS:
        for wt in WEIGHTS.values():
            for _ in range(3):
                A, b, v_ref, th, th_h, th_min, th_max, u_max = random_problem(rng, n, kind)
                H, f, lo, hi = FingerPlanner(th_min, th_max, u_max, DT, wt).qp(
                    A, b, v_ref, th, th_h)
                x, status = solve_box_qp(H, f, lo, hi)
                assert status == 1
                assert_kkt(x, H, f, lo, hi)
                u_bf = brute_force_box_qp(H, f, lo, hi)
                np.testing.assert_allclose(x, u_bf, atol=1e-7 * (1 + np.abs(u_bf).max()))


def test_active_set_empty_problem():
    x, status = solve_box_qp(np.zeros((0, 0)), np.zeros(0), np.zeros(0), np.zeros(0))
    assert x.shape == (0,) and status == 1


def test_active_set_handles_fixed_and_infinite_bounds():
    H = np.array([[2.0, 0.5, 0.0], [0.5, 1.0, 0.2], [0.0, 0.2, 3.0]])
    f = np.array([-4.0, 1.0, 6.0])
    lo = np.array([-np.inf, 0.3, -1.0])
    hi = np.array([np.inf, 0.3, 1.0])
    x, status = solve_box_qp(H, f, lo, hi)
    assert status == 1 and x[1] == 0.3
    assert_kkt(x, H, f, lo, hi)
    np.testing.assert_allclose(x, brute_force_box_qp(H, f, np.where(np.isinf(lo), -1e9, lo),
                                                     np.where(np.isinf(hi), 1e9, hi)), atol=1e-9)


def test_iteration_limit_is_reported():
    """The active set's iteration cap is real: with none allowed beyond the clipped start, a
    problem whose start clips a variable ends at the limit (-4), often away from the answer;
    an unclipped start is the answer (1). With the default cap every problem is solved."""
    rng = np.random.default_rng(9)
    hit = wrong = 0
    for _ in range(50):
        A, b, v_ref, th, th_h, th_min, th_max, u_max = random_problem(rng, 4, "big_refs")
        H, f, lo, hi = FingerPlanner(th_min, th_max, u_max, DT, PlannerWeights.default()).qp(
            A, b, v_ref, th, th_h)
        x0, status0 = solve_box_qp(H, f, lo, hi, max_iter=0)
        x, status = solve_box_qp(H, f, lo, hi)
        assert status == 1
        assert np.all(lo <= x0) and np.all(x0 <= hi)
        x_unc = np.linalg.solve(H, -f)
        clipped = np.any((x_unc <= lo) | (x_unc >= hi))
        assert status0 == (-4 if clipped else 1)
        if status0 == 1:
            np.testing.assert_array_equal(x0, x)
        hit += status0 == -4
        wrong += not np.allclose(x0, x, atol=1e-6)
    assert hit > 10 and wrong > 5


def _kernel_then(status: int, real_kernel):
    """A stand-in for the compiled kernel: solves, then reports ``status`` (e.g. the limit)."""
    def kernel(*args):
        real_kernel(*args)
        return status
    return kernel


def test_planner_falls_back_to_daqp(monkeypatch):
    rng = np.random.default_rng(8)
    for _ in range(20):
        A, b, v_ref, th, th_h, th_min, th_max, u_max = random_problem(rng, 4, "near_limits")
        P = FingerPlanner(th_min, th_max, u_max, DT, PlannerWeights.default())
        u_kernel = P.solve(A, b, v_ref, th, th_h)
        assert (P.last_solver, P.last_status) == ("active_set", 1)
        P._solve_eq2 = _kernel_then(-4, P._solve_eq2)  # as if the iteration limit was hit
        u_daqp = P.solve(A, b, v_ref, th, th_h)
        assert (P.last_solver, P.last_status) == ("daqp", 1)
        H, f, lo, hi = P.qp(A, b, v_ref, th, th_h)
        assert_kkt(u_daqp, H, f, lo, hi)
        np.testing.assert_allclose(u_daqp, u_kernel, atol=1e-9 * (1 + np.abs(u_kernel).max()))


def test_planner_when_both_solvers_fail(monkeypatch):
    rng = np.random.default_rng(8)
    A, b, v_ref, th, th_h, th_min, th_max, u_max = random_problem(rng, 4, "big_refs")
    P = FingerPlanner(th_min, th_max, u_max, DT, PlannerWeights.default())
    P._solve_eq2 = _kernel_then(-4, P._solve_eq2)

    def failing_solve(*args, **kwargs):
        return np.full(4, np.nan), np.nan, -2, {}

    monkeypatch.setattr(planner_module.daqp, "solve", failing_solve)
    u = P.solve(A, b, v_ref, th, th_h)
    # the active set's last iterate, in the box, with its status
    assert (P.last_solver, P.last_status) == ("active_set", -4)
    _, _, lo, hi = P.qp(A, b, v_ref, th, th_h)
    assert np.all(np.isfinite(u)) and np.all(lo <= u) and np.all(u <= hi)


# ---------------------------------------------------------------- inputs


def test_array_likes_are_converted():
    """Lists, read-only, non-contiguous, float32 and integer inputs take the slow path and give
    the solution of the same problem in float64."""
    rng = np.random.default_rng(11)
    A, b, v_ref, th, th_h, th_min, th_max, u_max = random_problem(rng, 3, "near_limits")
    P = FingerPlanner(th_min, th_max, u_max, DT, PlannerWeights.default())
    u = P.solve(A, b, v_ref, th, th_h)
    H, f, lo, hi = P.qp(A, b, v_ref, th, th_h)
    A_F = np.asfortranarray(A)
    ro = [x.copy() for x in (A, b, v_ref, th, th_h)]
    for x in ro:
        x.setflags(write=False)
    b_strided = np.repeat(b, 2)[::2]
    for args in ([x.tolist() for x in (A, b, v_ref, th, th_h)], ro,
                 (A_F, b_strided, v_ref, th, th_h)):
        np.testing.assert_array_equal(P.solve(*args), u)
        for got, want in zip(P.qp(*args), (H, f, lo, hi), strict=True):
            np.testing.assert_array_equal(got, want)
        assert P.last_solver == "active_set"
    A32 = A.astype(np.float32)
    np.testing.assert_array_equal(P.solve(A32, b, v_ref, th, th_h),
                                  P.solve(A32.astype(float), b, v_ref, th, th_h))
    # integer input, n = 1 with scalars for theta
    P1 = FingerPlanner([-1.0], [1.0], 2.0, DT, PlannerWeights.default())
    a = np.array([[1], [0], [0], [0], [0], [0]])
    np.testing.assert_array_equal(P1.solve(a, np.zeros(6, int), [1, 0, 0, 0, 0, 0], 0, 0),
                                  P1.solve(a.astype(float), np.zeros(6), np.eye(6)[0],
                                           np.zeros(1), np.zeros(1)))


def test_wrong_shapes_raise():
    P = FingerPlanner(-np.ones(3), np.ones(3), 2.0, DT, PlannerWeights.default())
    good = (np.zeros((6, 3)), np.zeros(6), np.zeros(6), np.zeros(3), np.zeros(3))
    P.solve(*good)
    for k, bad in ((0, np.zeros((6, 4))), (0, np.zeros((3, 6))), (1, np.zeros(5)),
                   (2, np.zeros(7)), (3, np.zeros(2)), (4, np.zeros(4)), (0, np.zeros(18))):
        args = list(good)
        args[k] = bad
        with pytest.raises(HomError, match="A must be"):
            P.solve(*args)
        with pytest.raises(HomError, match="A must be"):
            P.qp(*args)
    with pytest.raises(HomError, match="solve_box_qp"):
        solve_box_qp(np.eye(2), np.zeros(3), np.zeros(3), np.ones(3))


def test_reassigned_weights_take_effect():
    rng = np.random.default_rng(12)
    A, b, v_ref, th, th_h, th_min, th_max, u_max = random_problem(rng, 4, "interior")
    P = FingerPlanner(th_min, th_max, u_max, DT, PlannerWeights.default())
    u0 = P.solve(A, b, v_ref, th, th_h)
    P.weights = WEIGHTS["strong_healthy"]
    u1 = P.solve(A, b, v_ref, th, th_h)
    u_ref = FingerPlanner(th_min, th_max, u_max, DT, WEIGHTS["strong_healthy"]).solve(
        A, b, v_ref, th, th_h)
    np.testing.assert_array_equal(u1, u_ref)
    assert not np.allclose(u0, u1)


# ---------------------------------------------------------------- anti-windup


def test_clamp_separation():
    v = np.array([0.1, 0.2, 0.3, 0.02, 0.01, -0.01])
    out = clamp_separation(v, signed_distance=0.001, threshold=0.002)
    assert out[SEP] == 0.0
    np.testing.assert_array_equal(np.delete(out, SEP), np.delete(v, SEP))
    assert v[SEP] == 0.02  # a copy
    # far away: untouched (and still a copy)
    out = clamp_separation(v, 0.01, 0.002)
    np.testing.assert_array_equal(out, v)
    assert out is not v
    # retreating is always allowed, also in penetration
    r = v.copy()
    r[SEP] = -0.02
    np.testing.assert_array_equal(clamp_separation(r, -0.001, 0.002), r)
    # penetration with an approach command: clamped
    assert clamp_separation(v, -0.003, 0.002)[SEP] == 0.0
