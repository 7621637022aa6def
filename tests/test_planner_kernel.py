"""hom.planner_kernel: the compiled eq. 2 kernels (exactness, degenerate problems, cache)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import daqp
import numpy as np
import pytest
from test_planner import (
    DT,
    KINDS,
    WEIGHTS,
    assert_kkt,
    brute_force_box_qp,
    lsq_reference,
    random_problem,
)

import hom.planner_kernel as K
from hom.planner import FingerPlanner, PlannerWeights

SRC = Path(K.__file__).resolve().parent


def kernel_solve(A, b, v_ref, th, th_h, th_min, th_max, u_max, wt):
    data = K.planner_data(wt.w, wt.damp, wt.healthy, wt.kp_healthy, DT, th_min, th_max, u_max)
    u = np.full(A.shape[1], np.nan)
    status = K.solve_eq2(A, b, v_ref, th, th_h, data, u)
    H, f, lo, hi, ok = K.build_qp(A, b, v_ref, th, th_h, data)
    assert ok
    return u, status, (H, f, lo, hi)


def rel_err(u, ref) -> float:
    return float(np.max(np.abs(u - ref)) / max(np.max(np.abs(ref)), 1e-300))


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6])
def test_kernel_matches_daqp_scipy_and_brute_force(n):
    """Same solution as DAQP (the former solver) and scipy's BVLS to 1e-9 relative, and as
    the enumeration of every active set (n <= 4) to 1e-12."""
    rng = np.random.default_rng(40 + n)
    worst = {"daqp": 0.0, "bvls": 0.0, "brute": 0.0}
    for kind in KINDS:
        for wt in WEIGHTS.values():
            for _ in range(6):
                A, b, v_ref, th, th_h, th_min, th_max, u_max = random_problem(rng, n, kind)
                u, status, (H, f, lo, hi) = kernel_solve(A, b, v_ref, th, th_h, th_min,
                                                         th_max, u_max, wt)
                assert status == K.STATUS_OPTIMAL
                assert_kkt(u, H, f, lo, hi, tol=1e-11)
                x, _, exitflag, _ = daqp.solve(H, f, np.zeros((0, n)), hi, lo,
                                               np.zeros(n, dtype=np.int32))
                assert exitflag == 1
                worst["daqp"] = max(worst["daqp"], rel_err(u, np.clip(x, lo, hi)))
                u_ls = lsq_reference(A, b, v_ref, th, th_h, wt, lo, hi)
                worst["bvls"] = max(worst["bvls"], rel_err(u, u_ls))
                if n <= 4:
                    worst["brute"] = max(worst["brute"], rel_err(u, brute_force_box_qp(H, f,
                                                                                       lo, hi)))
    assert worst["daqp"] < 1e-9 and worst["bvls"] < 1e-9 and worst["brute"] < 1e-12, worst


def test_kernel_agrees_with_planner_api():
    rng = np.random.default_rng(47)
    for kind in KINDS:
        A, b, v_ref, th, th_h, th_min, th_max, u_max = random_problem(rng, 4, kind)
        wt = PlannerWeights.default()
        u, status, qp = kernel_solve(A, b, v_ref, th, th_h, th_min, th_max, u_max, wt)
        P = FingerPlanner(th_min, th_max, u_max, DT, wt)
        np.testing.assert_array_equal(P.solve(A, b, v_ref, th, th_h), u)
        for got, want in zip(P.qp(A, b, v_ref, th, th_h), qp, strict=True):
            np.testing.assert_array_equal(got, want)


def test_singular_hessian_is_regularized():
    """No damping or healthy pull and zeroed components: H = A^T W A is singular. The
    solution is not unique; the kernel's must reach the optimal cost (scipy's BVLS)."""
    rng = np.random.default_rng(48)
    wt = PlannerWeights(w=np.array([1.0, 0, 0, 1e3, 0, 0]), damp=0.0, healthy=0.0)
    for n in (3, 4, 5):
        for kind in KINDS:
            A, b, v_ref, th, th_h, th_min, th_max, u_max = random_problem(rng, n, kind)
            u, status, (H, f, lo, hi) = kernel_solve(A, b, v_ref, th, th_h, th_min, th_max,
                                                     u_max, wt)
            assert status == K.STATUS_OPTIMAL
            assert np.all(lo <= u) and np.all(u <= hi)
            u_ls = lsq_reference(A, b, v_ref, th, th_h, wt, lo, hi)

            def q(x, H=H, f=f):
                return 0.5 * x @ H @ x + f @ x

            assert q(u) <= q(u_ls) + 1e-9 * (1 + abs(q(u_ls)))


def test_fixed_and_infinite_bounds():
    H = np.array([[2.0, 0.5, 0.0], [0.5, 1.0, 0.2], [0.0, 0.2, 3.0]])
    f = np.array([-4.0, 1.0, 6.0])
    lo = np.array([-np.inf, 0.3, -1.0])
    hi = np.array([np.inf, 0.3, 1.0])
    x, status = K.box_qp(H, f, lo, hi, 100, 1e-12)
    assert status == 1 and x[1] == 0.3 and x[2] == -1.0
    # x0 free: H00 x0 = -f0 - H01 x1
    assert x[0] == pytest.approx((4.0 - 0.5 * 0.3) / 2.0, rel=1e-15)
    # everything fixed
    x, status = K.box_qp(H, f, np.ones(3), np.ones(3), 100, 1e-12)
    assert status == 1 and np.all(x == 1.0)


def test_bad_input_statuses():
    n = 3
    data = K.planner_data(np.ones(6), 1e-3, 1e-5, 2.0, DT, -np.ones(n), np.ones(n), np.ones(n))
    u = np.zeros(n)
    args = [np.zeros((6, n)), np.zeros(6), np.zeros(6), np.zeros(n), np.zeros(n)]
    assert K.solve_eq2(*args, data, u) == K.STATUS_OPTIMAL
    for k, bad in ((0, np.zeros((6, n + 1))), (1, np.zeros(5)), (3, np.zeros(n + 1))):
        wrong = list(args)
        wrong[k] = bad
        assert K.solve_eq2(*wrong, data, u) == K.STATUS_BAD_SHAPE
        assert not K.build_qp(*wrong, data)[4]
    assert K.solve_eq2(*args, data, np.zeros(n + 1)) == K.STATUS_BAD_SHAPE
    assert K.box_qp(np.eye(2), np.zeros(3), np.zeros(3), np.ones(3), 10, 1e-12)[1] == \
        K.STATUS_BAD_SHAPE
    H = np.eye(2)
    H[0, 0] = np.nan
    assert K.box_qp(H, np.ones(2), -np.ones(2), np.ones(2), 10, 1e-12)[1] == K.STATUS_NONCONVEX
    assert K.box_qp(-np.eye(2), np.ones(2), -np.ones(2), np.ones(2), 10, 1e-12)[1] == \
        K.STATUS_NONCONVEX
    with pytest.raises(TypeError):  # the caller converts anything but C float64 arrays
        K.solve_eq2(*args[:4], [0.0] * n, data, u)


# ---------------------------------------------------------------- numba's cache


def _cache_dirs() -> list[Path]:
    return [Path(fn._cache._cache_path) for fn in (K.solve_eq2, K.build_qp, K.box_qp)]


def test_numba_cache_is_outside_the_repository():
    root = Path(os.environ["NUMBA_CACHE_DIR"]).resolve()
    for d in _cache_dirs():
        assert d.resolve().is_relative_to(root)
        assert not d.resolve().is_relative_to(SRC)
    assert list(SRC.rglob("*.nbi")) == [] and list(SRC.rglob("*.nbc")) == []


@pytest.mark.parametrize("numba_first", [False, True])
def test_numba_cache_dir_defaults_to_hom_cache(tmp_path, numba_first):
    """Without NUMBA_CACHE_DIR the kernels cache under <hom cache>/numba, also when numba was
    imported before hom. (The compiled kernels are copied in, so nothing is recompiled.)"""
    hom_cache = tmp_path / "hom"
    for d in _cache_dirs():
        rel = d.resolve().relative_to(Path(os.environ["NUMBA_CACHE_DIR"]).resolve())
        shutil.copytree(d, hom_cache / "numba" / rel, dirs_exist_ok=True)
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["HOM_CACHE_DIR"] = str(hom_cache)
    code = ("import numba; " if numba_first else "") + (
        "import os, numba.core.config as c, hom.planner_kernel as K; "
        "print(os.environ['NUMBA_CACHE_DIR']); print(c.CACHE_DIR); "
        "print(K.solve_eq2._cache._cache_path)")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True, timeout=120).stdout.split("\n")
    expected = str(hom_cache / "numba")
    assert out[0] == expected and out[1] == expected
    assert Path(out[2]).is_relative_to(hom_cache / "numba")
