"""hom.sim.controller_kernels against the numpy formulas they replace (eqs. 1-2, Methods B)."""

from __future__ import annotations

import numpy as np
import pytest

from hom.gcf import gcf_from_witness
from hom.planner import FingerPlanner, PlannerWeights
from hom.sim import controller_kernels as K
from hom.spatial import adjoint, exp_twist, inv_T

RNG = np.random.default_rng(7)
NV = 24


def _pose() -> np.ndarray:
    """A random pose, Fortran-ordered as pydrake returns them."""
    T = exp_twist(RNG.uniform(-2.0, 2.0, 6) * np.array([1, 1, 1, 0.05, 0.05, 0.05]))
    return np.asfortranarray(T)


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)  # Drake's witness points and normals are read-only
    return a


def _case(parallel_hint: bool = False):
    X_WB1, X_WB0, T_PW = _pose(), _pose(), _pose()
    n1 = RNG.standard_normal(3)
    axis_B = RNG.standard_normal(3)
    if parallel_hint:  # the distal axis along the normal: the frame's fallback
        axis_B = X_WB1[:3, :3].T @ (n1 * 2.0)
    v_idx = np.sort(RNG.choice(np.arange(6, NV), 4, replace=False)).astype(np.int64)
    return dict(X_WB1=X_WB1, X_WB0=X_WB0, T_PW=T_PW, p1=_readonly(RNG.uniform(-.1, .1, 3)),
                p0=RNG.uniform(-.1, .1, 3), n1=_readonly(n1), axis_B=axis_B,
                J1=np.asfortranarray(RNG.standard_normal((6, NV))), v_idx=v_idx,
                v=RNG.standard_normal(NV), V_PB0=RNG.standard_normal(6),
                V0_ref=RNG.standard_normal(6))


def _reference(c):
    """The controller's former numpy: the GCF, two 6x6 adjoints and their products."""
    axis_W = c["X_WB1"][:3, :3] @ c["axis_B"]
    gcf = gcf_from_witness(c["p1"], c["p0"], c["n1"], axis_W, c["X_WB1"], c["X_WB0"], 0.01)
    T_PB1, T_PB0 = c["T_PW"] @ c["X_WB1"], c["T_PW"] @ c["X_WB0"]
    Ad1, Ad0 = adjoint(gcf.T_L1B1), adjoint(gcf.T_L1B0(T_PB1, T_PB0))
    A = Ad1 @ c["J1"][:, c["v_idx"]]
    b = -Ad0 @ c["V0_ref"]
    v_meas = Ad1 @ (c["J1"] @ c["v"]) - Ad0 @ c["V_PB0"]
    return A, b, v_meas


def _terms(c):
    n = c["v_idx"].size
    A, b, vm = np.full((6, n), np.nan), np.full(6, np.nan), np.full(6, np.nan)
    ok = K.finger_terms(c["X_WB1"], c["X_WB0"], c["p1"], c["n1"], c["axis_B"], c["J1"],
                        c["v_idx"], c["v"], c["V_PB0"], c["V0_ref"], A, b, vm)
    return ok, A, b, vm


@pytest.mark.parametrize("parallel_hint", [False, True])
def test_finger_terms_match_the_adjoint_formulas(parallel_hint):
    for _ in range(50):
        c = _case(parallel_hint)
        ok, A, b, vm = _terms(c)
        assert ok
        A_ref, b_ref, vm_ref = _reference(c)
        np.testing.assert_allclose(A, A_ref, rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(b, b_ref, rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(vm, vm_ref, rtol=1e-12, atol=1e-13)


def test_finger_terms_do_not_depend_on_the_palm_or_L0():
    """Eq. 1 relative to the palm, in body frames: neither the palm pose nor L0 enters."""
    c = _case()
    A_ref, b_ref, vm_ref = _reference(c)
    c2 = dict(c, T_PW=_pose(), p0=c["p0"] + 0.05)
    A2, b2, vm2 = _reference(c2)
    np.testing.assert_allclose(A2, A_ref, atol=1e-12)
    np.testing.assert_allclose(b2, b_ref, atol=1e-12)
    np.testing.assert_allclose(vm2, vm_ref, atol=1e-12)


def test_finger_terms_reject_a_zero_normal_and_bad_shapes():
    c = _case()
    ok, A, _, _ = _terms(dict(c, n1=_readonly(np.zeros(3))))
    assert not ok and np.isnan(A).all()  # outputs untouched
    with pytest.raises(ValueError, match="nonzero"):  # the controller re-raises this one
        gcf_from_witness(c["p1"], c["p1"], np.zeros(3), np.ones(3), c["X_WB1"], c["X_WB0"], 0)
    ok, *_ = _terms(dict(c, v_idx=np.array([6, NV], dtype=np.int64)))  # column out of range
    assert not ok
    ok, *_ = _terms(dict(c, J1=np.asfortranarray(np.ones((6, NV - 1)))))
    assert not ok


def test_finger_step_is_terms_then_eq2():
    c = _case()
    n = c["v_idx"].size
    planner = FingerPlanner(-np.ones(n), np.ones(n), 2.0, 0.002, PlannerWeights.default())
    theta = RNG.uniform(-0.5, 0.5, 12)
    hand_pos = np.array([1, 4, 5, 9], dtype=np.int64)
    healthy = RNG.uniform(-0.5, 0.5, n)
    v_ref = RNG.standard_normal(6) * 0.05
    A, b, vm = np.empty((6, n)), np.empty(6), np.empty(6)
    u_ref = np.full(12, 7.0)
    status = K.finger_step(c["X_WB1"], c["X_WB0"], c["p1"], c["n1"], c["axis_B"], c["J1"],
                           c["v_idx"], c["v"], c["V_PB0"], c["V0_ref"], v_ref, theta, hand_pos,
                           healthy, planner.kernel_data(), A, b, vm, u_ref)
    assert status == K.STATUS_OPTIMAL
    A_ref, b_ref, _ = _reference(c)
    u = planner.solve(A_ref, b_ref, v_ref, theta[hand_pos], healthy)
    np.testing.assert_allclose(u_ref[hand_pos], u, rtol=1e-9, atol=1e-12)
    assert (np.delete(u_ref, hand_pos) == 7.0).all()  # the other fingers' entries untouched
    # A non-finite problem: the planner's status, u_ref untouched (the caller falls back).
    J_bad = np.asfortranarray(np.full((6, NV), np.nan))
    u_ref[:] = 7.0
    status = K.finger_step(c["X_WB1"], c["X_WB0"], c["p1"], c["n1"], c["axis_B"], J_bad,
                           c["v_idx"], c["v"], c["V_PB0"], c["V0_ref"], v_ref, theta, hand_pos,
                           healthy, planner.kernel_data(), A, b, vm, u_ref)
    assert status not in (K.STATUS_OPTIMAL, K.STATUS_GCF_FAILED)
    assert (u_ref == 7.0).all()
    bad_pos = np.array([1, 4, 5, 12], dtype=np.int64)
    status = K.finger_step(c["X_WB1"], c["X_WB0"], c["p1"], c["n1"], c["axis_B"], c["J1"],
                           c["v_idx"], c["v"], c["V_PB0"], c["V0_ref"], v_ref, theta, bad_pos,
                           healthy, planner.kernel_data(), A, b, vm, u_ref)
    assert status == K.STATUS_GCF_FAILED and (u_ref == 7.0).all()


@pytest.mark.parametrize("finger_is_A", [True, False])
def test_witness_points_place_drakes_result_in_the_world(finger_is_A):
    X_WB1, X_B1G, X_WB0, X_B0G = _pose(), np.ascontiguousarray(_pose()), _pose(), np.eye(4)
    pA, pB, nhat = (_readonly(RNG.standard_normal(3)) for _ in range(3))
    p1, p0, n = np.empty(3), np.empty(3), np.empty(3)
    K.witness_points(X_WB1, X_B1G, X_WB0, X_B0G, pA, pB, nhat, finger_is_A, p1, p0, n)
    pf, po = (pA, pB) if finger_is_A else (pB, pA)
    np.testing.assert_allclose(p1, (X_WB1 @ X_B1G @ [*pf, 1.0])[:3], atol=1e-14)
    np.testing.assert_allclose(p0, (X_WB0 @ X_B0G @ [*po, 1.0])[:3], atol=1e-14)
    # nhat_BA points from B toward A; n points from the finger toward the object.
    np.testing.assert_array_equal(n, -nhat if finger_is_A else nhat)


def test_relative_pose():
    X_WA, X_WB = _pose(), _pose()
    T = np.empty((4, 4))
    K.relative_pose(X_WA, X_WB, T)
    np.testing.assert_allclose(T, inv_T(X_WA) @ X_WB, atol=1e-14)


def test_integrate_reference_clips_to_the_limits():
    th, u = RNG.uniform(-1, 1, 9), RNG.uniform(-200, 200, 9)
    lo, hi = -np.full(9, 0.8), np.full(9, 0.9)
    out = np.empty(9)
    K.integrate_reference(th, u, 0.002, lo, hi, out)
    np.testing.assert_array_equal(out, np.clip(th + 0.002 * u, lo, hi))


def test_joint_torques_are_inverse_dynamics_on_the_finger_joints():
    nv, nh, n_act = 20, 8, 14
    hv = np.array([6, 7, 8, 9, 12, 13, 14, 15], dtype=np.int64)  # not contiguous
    pv = np.arange(6, dtype=np.int64)
    hand_act = RNG.permutation(np.arange(6, 14)).astype(np.int64)
    palm_act = RNG.permutation(np.arange(6)).astype(np.int64)
    Msym = RNG.standard_normal((nv, nv))
    M = np.asfortranarray(Msym @ Msym.T)
    Cg, v = RNG.standard_normal(nv), RNG.standard_normal(nv)
    th_ref, th, u_ref, extra = (RNG.standard_normal(nh) for _ in range(4))
    palm_q, palm_v = RNG.standard_normal(6), RNG.standard_normal(6)
    kp, kd = 2500.0, 100.0
    xd = np.full(2 * nh + n_act + 12, np.nan)
    assert K.joint_torques(M, Cg, th_ref, th, u_ref, v, hv, kp, kd, extra, hand_act, palm_act,
                           pv, palm_q, palm_v, xd)
    a = kp * (th_ref - th) + kd * (u_ref - v[hv])
    tau = np.zeros(n_act)
    tau[hand_act] = M[np.ix_(hv, hv)] @ a + Cg[hv] + extra
    tau[palm_act] = Cg[pv]
    np.testing.assert_allclose(xd, np.concatenate([th_ref, u_ref, tau, palm_q, palm_v]),
                               rtol=1e-13, atol=1e-10)
    assert not K.joint_torques(M, Cg, th_ref, th, u_ref, v, hv, kp, kd, extra, hand_act,
                               palm_act, pv, palm_q, palm_v, np.zeros(5))
