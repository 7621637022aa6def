"""Compiled (numba) per-finger arithmetic of the HOM controller update (Methods B, eqs. 1-2).

One call each instead of a few dozen numpy calls on 3- and 6-vectors (numpy's per-call
overhead, ~1 us, dominated the arithmetic):

* :func:`witness_points`: a finger's witness pair in the world frame from Drake's
  signed-distance result (points in the geometries' frames, the normal from B to A) and the
  geometries' fixed poses in their bodies, given the bodies' world poses.
* :func:`finger_terms`: the finger's GCF ``L1`` (x along the normal, y the distal joint axis
  made tangent, z = x × y, origin the finger's point: :func:`hom.gcf.gcf_from_witness`), then
  eq. 1 with ``V^b_PB1 = J^b_PB1 u`` substituted: eq. 2's affine terms
  ``A = Ad(T_L1B1) J^b_PB1[:, finger]`` and ``b = -Ad(T_L1B0) V^b_PB0,ref``, and the measured
  relative contact twist ``Ad(T_L1B1) J^b_PB1 v - Ad(T_L1B0) V^b_PB0``. The 6x6 adjoints are
  never formed: ``Ad(R, p) [w; v] = [R w; p × R w + R v]``.
* :func:`finger_step`: :func:`finger_terms`, then eq. 2 solved for the finger's ``u_ref``
  (:func:`hom.planner_kernel.solve_eq2`), in one call.
* :func:`relative_pose`: ``T_AB = X_WA^-1 X_WB``.
* :func:`pair_bounds`: lower bounds of the distances between a finger's geometries and an
  object's convex parts from bounding spheres, to skip the parts that cannot be closest.
* :func:`integrate_reference` and :func:`joint_torques`: the update's end (DESIGN "The
  pipeline", step 4): ``θ_ref`` integrated from ``u_ref`` within the joint limits, and the
  inverse-dynamics torques ``τ = M(q) (k_p (θ_ref − θ) + k_d (u_ref − u)) + C(q, v) − τ_g(q)``
  on the finger joints (plus the impedance torques), ``C − τ_g`` on the palm's, written with
  the references into the controller's discrete state.
* :func:`normal_joint_direction` and :func:`impedance_terms`: the impedance controller
  (Methods D): a finger's ``g = J_C1ᵀ n``, the normal component of its tracking error
  released from ``θ_ref``, its torques ``F g``.

Results go into output arguments (numba boxes each array it returns for ~1 us).

``T_L1B = T_WL1^-1 X_WB`` for both bodies B: the palm frame drops out of eq. 1 (both twists
are relative to the palm and expressed in their own bodies), so only ``L1``'s world pose and
the bodies' world poses enter. The results equal the numpy formulas of the controller before
these kernels to rounding (~1e-16 relative; ``tests/sim/test_controller_kernels.py``).

Signatures are given, so importing this module loads (or, once per machine and version of
this file, compiles) the kernels and a call never compiles. Poses and Jacobians may be
Fortran-ordered (as pydrake returns them) and vectors read-only (Drake's witness points).
"""

from __future__ import annotations

import math

import numpy as np

from hom.jit import njit, numba  # sets numba's cache dir (the user cache) before decorating
from hom.planner_kernel import STATUS_OPTIMAL, solve_eq2

__all__ = ["witness_points", "finger_terms", "finger_step", "relative_pose",
           "integrate_reference", "joint_torques", "pair_bounds", "normal_joint_direction",
           "impedance_terms", "STATUS_GCF_FAILED"]

#: :func:`finger_step`'s status when the GCF could not be formed (zero normal, bad shapes);
#: other statuses are :func:`hom.planner_kernel.solve_eq2`'s.
STATUS_GCF_FAILED = 0

_F64 = numba.float64
_M = _F64[:, :]  # any layout: pydrake's matrices are Fortran-ordered
_V = numba.types.Array(_F64, 1, "A", readonly=True)  # Drake's vectors are read-only
_OUT2 = _F64[:, ::1]
_OUT1 = _F64[::1]

# y_hint is parallel to the normal below this fraction of its length (hom.gcf._PARALLEL_TOL).
_PARALLEL_TOL = 1e-9


@njit(cache=True, error_model="numpy")
def _frame(n, h, R) -> bool:
    """``R`` (3x3, columns x, y, z) of :func:`hom.gcf.frame_from_normal`; False: zero normal.

    ``x = n / |n|``, ``y`` = ``h`` projected across ``x``, normalized; if ``h`` is zero or
    parallel to ``x`` (tangential part below 1e-9 of its length), the world axis least aligned
    with ``x`` (lowest index on ties) instead; ``z = x × y``.
    """
    x0, x1, x2 = n[0], n[1], n[2]
    nx = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    if not nx > 0.0:
        return False
    x0, x1, x2 = x0 / nx, x1 / nx, x2 / nx
    h0, h1, h2 = h[0], h[1], h[2]
    d = x0 * h0 + x1 * h1 + x2 * h2
    y0, y1, y2 = h0 - d * x0, h1 - d * x1, h2 - d * x2
    ny = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    if not ny > _PARALLEL_TOL * math.sqrt(h0 * h0 + h1 * h1 + h2 * h2):
        a0, a1, a2 = abs(x0), abs(x1), abs(x2)
        e0, e1, e2 = 0.0, 0.0, 0.0
        if a0 <= a1 and a0 <= a2:
            e0 = 1.0
        elif a1 <= a2:
            e1 = 1.0
        else:
            e2 = 1.0
        d = x0 * e0 + x1 * e1 + x2 * e2
        y0, y1, y2 = e0 - d * x0, e1 - d * x1, e2 - d * x2
        ny = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    y0, y1, y2 = y0 / ny, y1 / ny, y2 / ny
    R[0, 0], R[1, 0], R[2, 0] = x0, x1, x2
    R[0, 1], R[1, 1], R[2, 1] = y0, y1, y2
    R[0, 2], R[1, 2], R[2, 2] = x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0
    return True


@njit(cache=True, error_model="numpy")
def _in_frame(R, o, X, Rb, pb) -> None:
    """``T_LB = T_WL^-1 X_WB``, ``T_WL = (R, o)``: ``Rb = R^T R_WB``, ``pb = R^T (p_WB - o)``."""
    for i in range(3):
        s = 0.0
        for k in range(3):
            s += R[k, i] * (X[k, 3] - o[k])
        pb[i] = s
        for j in range(3):
            s = 0.0
            for k in range(3):
                s += R[k, i] * X[k, j]
            Rb[i, j] = s


@njit(cache=True, error_model="numpy")
def _adjoint_apply(R, p, w0, w1, w2, v0, v1, v2, out, sign) -> None:
    """``out += sign * Ad(R, p) [w; v]`` with ``Ad(R, p) [w; v] = [R w; p × R w + R v]``."""
    a0 = R[0, 0] * w0 + R[0, 1] * w1 + R[0, 2] * w2
    a1 = R[1, 0] * w0 + R[1, 1] * w1 + R[1, 2] * w2
    a2 = R[2, 0] * w0 + R[2, 1] * w1 + R[2, 2] * w2
    out[0] += sign * a0
    out[1] += sign * a1
    out[2] += sign * a2
    out[3] += sign * (p[1] * a2 - p[2] * a1 + R[0, 0] * v0 + R[0, 1] * v1 + R[0, 2] * v2)
    out[4] += sign * (p[2] * a0 - p[0] * a2 + R[1, 0] * v0 + R[1, 1] * v1 + R[1, 2] * v2)
    out[5] += sign * (p[0] * a1 - p[1] * a0 + R[2, 0] * v0 + R[2, 1] * v1 + R[2, 2] * v2)


_TERMS_SIG = (_M, _M, _V, _V, _V, _M, numba.int64[::1], _V, _V, _V, _OUT2, _OUT1, _OUT1)


@njit(_TERMS_SIG, cache=True, error_model="numpy")
def finger_terms(X_WB1, X_WB0, p1, n1, axis_B, J1, v_idx, v, V_PB0, V0_ref, A, b, v_meas):
    """Eq. 2's ``A`` (6, n), ``b`` (6,) and the measured ``V^b_L0L1`` (6,), into the outputs.

    ``X_WB1``, ``X_WB0``: the finger body's and the object's world poses (4x4); ``p1``, ``n1``:
    L1's origin and x axis (the finger's witness or contact point, the normal toward the
    object) in the world; ``axis_B``: the finger body's distal joint axis in its frame (L1.y's
    hint is ``R_WB1 axis_B``); ``J1``: ``J^b_PB1`` (6, nv), the finger body's Jacobian
    relative to the palm, in its own frame; ``v_idx``: the finger's columns of it (n); ``v``:
    the plant's velocities (nv); ``V_PB0``: the object's measured body twist relative to the
    palm; ``V0_ref``: its reference. Returns False (outputs untouched) for a zero or
    non-finite normal or wrong shapes; the caller raises.
    """
    n = v_idx.shape[0]
    nv = v.shape[0]
    if (A.shape[0] != 6 or A.shape[1] != n or b.shape[0] != 6 or v_meas.shape[0] != 6
            or J1.shape[0] != 6 or J1.shape[1] != nv or p1.shape[0] != 3 or n1.shape[0] != 3
            or axis_B.shape[0] != 3 or V_PB0.shape[0] != 6 or V0_ref.shape[0] != 6
            or X_WB1.shape[0] != 4 or X_WB1.shape[1] != 4 or X_WB0.shape[0] != 4
            or X_WB0.shape[1] != 4):
        return False
    for c in range(n):
        if v_idx[c] < 0 or v_idx[c] >= nv:
            return False
    axis_W = np.empty(3)
    for i in range(3):
        axis_W[i] = X_WB1[i, 0] * axis_B[0] + X_WB1[i, 1] * axis_B[1] + X_WB1[i, 2] * axis_B[2]
    R = np.empty((3, 3))
    if not _frame(n1, axis_W, R):
        return False
    R1 = np.empty((3, 3))  # T_L1B1
    q1 = np.empty(3)
    R0 = np.empty((3, 3))  # T_L1B0
    q0 = np.empty(3)
    _in_frame(R, p1, X_WB1, R1, q1)
    _in_frame(R, p1, X_WB0, R0, q0)
    for c in range(n):
        j = v_idx[c]
        w0, w1, w2 = J1[0, j], J1[1, j], J1[2, j]
        a0 = R1[0, 0] * w0 + R1[0, 1] * w1 + R1[0, 2] * w2
        a1 = R1[1, 0] * w0 + R1[1, 1] * w1 + R1[1, 2] * w2
        a2 = R1[2, 0] * w0 + R1[2, 1] * w1 + R1[2, 2] * w2
        l0, l1, l2 = J1[3, j], J1[4, j], J1[5, j]
        A[0, c] = a0
        A[1, c] = a1
        A[2, c] = a2
        A[3, c] = q1[1] * a2 - q1[2] * a1 + R1[0, 0] * l0 + R1[0, 1] * l1 + R1[0, 2] * l2
        A[4, c] = q1[2] * a0 - q1[0] * a2 + R1[1, 0] * l0 + R1[1, 1] * l1 + R1[1, 2] * l2
        A[5, c] = q1[0] * a1 - q1[1] * a0 + R1[2, 0] * l0 + R1[2, 1] * l1 + R1[2, 2] * l2
    for i in range(6):
        b[i] = 0.0
        v_meas[i] = 0.0
    _adjoint_apply(R0, q0, V0_ref[0], V0_ref[1], V0_ref[2], V0_ref[3], V0_ref[4], V0_ref[5],
                   b, -1.0)
    V1 = np.zeros(6)  # V^b_PB1 = J1 v
    for j in range(nv):
        vj = v[j]
        for i in range(6):
            V1[i] += J1[i, j] * vj
    _adjoint_apply(R1, q1, V1[0], V1[1], V1[2], V1[3], V1[4], V1[5], v_meas, 1.0)
    _adjoint_apply(R0, q0, V_PB0[0], V_PB0[1], V_PB0[2], V_PB0[3], V_PB0[4], V_PB0[5], v_meas,
                   -1.0)
    return True


@njit((*_TERMS_SIG[:10], _OUT1, _OUT1, numba.int64[::1], _OUT1, _OUT1, _OUT2, _OUT1, _OUT1,
       _OUT1), cache=True, error_model="numpy")
def finger_step(X_WB1, X_WB0, p1, n1, axis_B, J1, v_idx, v, V_PB0, V0_ref, v_ref, theta,
                hand_pos, theta_h, data, A, b, v_meas, u_ref) -> int:
    """:func:`finger_terms` and eq. 2 for one finger: ``u_ref[hand_pos]`` on success.

    ``v_ref``: the finger's ``V^b_L0L1,ref`` (after the sub-assembly's and the anti-windup
    clamp's changes); ``theta``: all hand joint positions, ``hand_pos`` the finger's;
    ``theta_h``: its healthy pose; ``data``: :meth:`hom.planner.FingerPlanner.kernel_data`.
    Returns :data:`STATUS_GCF_FAILED` (outputs untouched), or
    :func:`hom.planner_kernel.solve_eq2`'s status: ``u_ref`` is written only if it is 1
    (optimal); else the caller falls back (:meth:`hom.planner.FingerPlanner.solve`).
    ``A``, ``b`` and ``v_meas`` are written whenever the GCF was formed.
    """
    if not finger_terms(X_WB1, X_WB0, p1, n1, axis_B, J1, v_idx, v, V_PB0, V0_ref, A, b,
                        v_meas):
        return STATUS_GCF_FAILED
    n = hand_pos.shape[0]
    if n != v_idx.shape[0]:
        return STATUS_GCF_FAILED
    th = np.empty(n)
    for i in range(n):
        if hand_pos[i] < 0 or hand_pos[i] >= theta.shape[0] or hand_pos[i] >= u_ref.shape[0]:
            return STATUS_GCF_FAILED
        th[i] = theta[hand_pos[i]]
    u = np.empty(n)
    status = solve_eq2(A, b, v_ref, th, theta_h, data, u)
    if status == STATUS_OPTIMAL:
        for i in range(n):
            u_ref[hand_pos[i]] = u[i]
    return status


@njit(cache=True, error_model="numpy")
def _point(X_WB, X_BG, p, out) -> None:
    """``out = X_WB X_BG p`` (a point given in a geometry frame G fixed to body B)."""
    g0 = X_BG[0, 0] * p[0] + X_BG[0, 1] * p[1] + X_BG[0, 2] * p[2] + X_BG[0, 3]
    g1 = X_BG[1, 0] * p[0] + X_BG[1, 1] * p[1] + X_BG[1, 2] * p[2] + X_BG[1, 3]
    g2 = X_BG[2, 0] * p[0] + X_BG[2, 1] * p[1] + X_BG[2, 2] * p[2] + X_BG[2, 3]
    for i in range(3):
        out[i] = X_WB[i, 0] * g0 + X_WB[i, 1] * g1 + X_WB[i, 2] * g2 + X_WB[i, 3]


@njit((_M, _M, _M, _M, _V, _V, _V, numba.boolean, _OUT1, _OUT1, _OUT1), cache=True,
      error_model="numpy")
def witness_points(X_WB1, X_B1G, X_WB0, X_B0G, p_ACa, p_BCb, nhat_BA_W, finger_is_A,
                   p_W1, p_W0, n_W) -> None:
    """The witness points on the finger and the object, and the unit normal from the finger
    toward the object, in the world (:func:`hom.sim.queries.witness_pair`), into the outputs.

    ``X_WB1``, ``X_WB0``: the finger body's and the object's world poses; ``X_B1G``,
    ``X_B0G``: the poses of the closest pair's finger and object geometries in them; the rest
    is Drake's ``SignedDistancePair`` (``p_ACa`` in A's frame, ``p_BCb`` in B's,
    ``nhat_BA_W`` from B toward A), ``finger_is_A`` whether A is the finger's geometry.
    (Outputs are arguments: numba boxes each array it returns for ~1 us.)
    """
    if finger_is_A:
        _point(X_WB1, X_B1G, p_ACa, p_W1)
        _point(X_WB0, X_B0G, p_BCb, p_W0)
        for i in range(3):
            n_W[i] = -nhat_BA_W[i]
    else:
        _point(X_WB1, X_B1G, p_BCb, p_W1)
        _point(X_WB0, X_B0G, p_ACa, p_W0)
        for i in range(3):
            n_W[i] = nhat_BA_W[i]


@njit((_M, _M, _OUT2), cache=True, error_model="numpy")
def relative_pose(X_WA, X_WB, T_AB) -> None:
    """``T_AB = X_WA^-1 X_WB`` (4x4 homogeneous transforms), into ``T_AB``."""
    for i in range(3):
        s = 0.0
        for k in range(3):
            s += X_WA[k, i] * (X_WB[k, 3] - X_WA[k, 3])
        T_AB[i, 3] = s
        for j in range(3):
            s = 0.0
            for k in range(3):
                s += X_WA[k, i] * X_WB[k, j]
            T_AB[i, j] = s
        T_AB[3, i] = 0.0
    T_AB[3, 3] = 1.0


@njit((_F64[::1], _F64[::1], _F64, _F64[::1], _F64[::1], _OUT1), cache=True,
      error_model="numpy")
def integrate_reference(theta_ref, u_ref, dt, lower, upper, out) -> None:
    """``out = clip(θ_ref + dt u_ref, lower, upper)`` (the joint position limits)."""
    for i in range(out.shape[0]):
        out[i] = min(max(theta_ref[i] + dt * u_ref[i], lower[i]), upper[i])


@njit((_M, _F64[::1], _F64[::1], _F64[::1], _F64[::1], _V, numba.int64[::1], _F64, _F64,
       _F64[::1], numba.int64[::1], numba.int64[::1], numba.int64[::1], _F64[::1], _F64[::1],
       _OUT1), cache=True, error_model="numpy")
def joint_torques(M, Cg, theta_ref, theta, u_ref, v, hv, kp, kd, tau_extra, hand_act,
                  palm_act, palm_v, palm_q_des, palm_v_des, xd) -> bool:
    """The controller's new discrete state ``xd`` (DESIGN "The pipeline", step 4).

    ``xd = [θ_ref (nh), u_ref (nh), τ (n_act), palm q_des (6), palm v_des (6)]``, with the
    actuation ``τ`` of inverse dynamics on the finger joints: ``a = k_p (θ_ref − θ)
    + k_d (u_ref − v[hv])``, ``τ[hand_act] = M[hv, hv] a + Cg[hv] + tau_extra``
    (``Cg = C(q, v) v − τ_g(q)``; ``tau_extra``: the impedance torques, in hand joint order)
    and gravity and bias feed-forward on the palm, ``τ[palm_act] = Cg[palm_v]``; other
    actuators 0. ``M`` (nv, nv) may be Fortran-ordered. False (``xd`` untouched) if the
    sizes do not fit.
    """
    nh = hv.shape[0]
    n_act = xd.shape[0] - 2 * nh - 12
    if (theta_ref.shape[0] != nh or theta.shape[0] != nh or u_ref.shape[0] != nh
            or tau_extra.shape[0] != nh or hand_act.shape[0] != nh or n_act < 0
            or palm_act.shape[0] != palm_v.shape[0] or palm_q_des.shape[0] != 6
            or palm_v_des.shape[0] != 6):
        return False
    a = np.empty(nh)
    for i in range(nh):
        a[i] = kp * (theta_ref[i] - theta[i]) + kd * (u_ref[i] - v[hv[i]])
    off = 2 * nh
    for i in range(n_act):
        xd[off + i] = 0.0
    for i in range(nh):
        r = hv[i]
        s = 0.0
        for j in range(nh):
            s += M[r, hv[j]] * a[j]
        xd[off + hand_act[i]] = s + Cg[r] + tau_extra[i]
    for i in range(palm_act.shape[0]):
        xd[off + palm_act[i]] = Cg[palm_v[i]]
    for i in range(nh):
        xd[i] = theta_ref[i]
        xd[nh + i] = u_ref[i]
    off += n_act
    for i in range(6):
        xd[off + i] = palm_q_des[i]
        xd[off + 6 + i] = palm_v_des[i]
    return True


@njit((_M, _F64[:, ::1], _M, _F64[:, ::1], _OUT1, numba.int64[::1]), cache=True,
      error_model="numpy")
def pair_bounds(X_WB1, spheres1, X_WB0, spheres0, lb, order) -> None:
    """Lower bounds ``lb`` (n1 n0,) of the distances between two sets of geometries, and the
    pair indices ``order`` sorted by them (pair ``i n0 + j``: geometry i of body 1, j of 0).

    ``spheres*``: (n, 4) bounding spheres [center in the body frame, radius] of each body's
    geometries, ``X_WB*`` the bodies' world poses. ``lb = |c1 - c0| - r1 - r0``: two
    separated convex shapes inside the spheres are at least that far apart (the bound is
    negative, so never used, where the spheres overlap).
    """
    n1, n0 = spheres1.shape[0], spheres0.shape[0]
    c1 = np.empty((n1, 3))
    c0 = np.empty((n0, 3))
    for i in range(n1):
        for r in range(3):
            c1[i, r] = (X_WB1[r, 0] * spheres1[i, 0] + X_WB1[r, 1] * spheres1[i, 1]
                        + X_WB1[r, 2] * spheres1[i, 2] + X_WB1[r, 3])
    for j in range(n0):
        for r in range(3):
            c0[j, r] = (X_WB0[r, 0] * spheres0[j, 0] + X_WB0[r, 1] * spheres0[j, 1]
                        + X_WB0[r, 2] * spheres0[j, 2] + X_WB0[r, 3])
    for i in range(n1):
        for j in range(n0):
            d0, d1, d2 = c1[i, 0] - c0[j, 0], c1[i, 1] - c0[j, 1], c1[i, 2] - c0[j, 2]
            lb[i * n0 + j] = (math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) - spheres1[i, 3]
                              - spheres0[j, 3])
    order[:] = np.argsort(lb)


@njit(cache=True, error_model="numpy")
def point_jacobian(X_WB, J_b, v_idx, p_W, out) -> None:
    """Translational Jacobian (world) of the point ``p_W`` fixed to a finger body, the
    finger's columns ``v_idx``, from its body Jacobian relative to the palm ``J^b_PB``
    (rows ``[ω; v]`` in B): ``out[:, j] = R_WB (v_j + ω_j × p_B)`` (the palm's motion has
    columns of its own, so relative to the palm or to the world is the same here)."""
    ex, ey, ez = p_W[0] - X_WB[0, 3], p_W[1] - X_WB[1, 3], p_W[2] - X_WB[2, 3]
    px = X_WB[0, 0] * ex + X_WB[1, 0] * ey + X_WB[2, 0] * ez
    py = X_WB[0, 1] * ex + X_WB[1, 1] * ey + X_WB[2, 1] * ez
    pz = X_WB[0, 2] * ex + X_WB[1, 2] * ey + X_WB[2, 2] * ez
    for j in range(v_idx.shape[0]):
        c = v_idx[j]
        wx, wy, wz = J_b[0, c], J_b[1, c], J_b[2, c]
        vx = J_b[3, c] + wy * pz - wz * py
        vy = J_b[4, c] + wz * px - wx * pz
        vz = J_b[5, c] + wx * py - wy * px
        for i in range(3):
            out[i, j] = X_WB[i, 0] * vx + X_WB[i, 1] * vy + X_WB[i, 2] * vz


@njit((_M, _M, numba.int64[::1], _V, _V, _OUT1), cache=True, error_model="numpy")
def normal_joint_direction(X_WB, J_b, v_idx, p_W, n_W, out) -> None:
    """``out = J_Cᵀ n``: the joints' direction of a force along ``n_W`` at the point ``p_W``
    fixed to the finger body (``J_C`` :func:`point_jacobian`'s), the impedance controller's
    ``g`` (Methods D). numpy's ``J_C.T @ n`` on a 3-row matrix is the same sequential sum of
    three products a column."""
    J = np.empty((3, v_idx.shape[0]))
    point_jacobian(X_WB, J_b, v_idx, p_W, J)
    for j in range(v_idx.shape[0]):
        out[j] = J[0, j] * n_W[0] + J[1, j] * n_W[1] + J[2, j] * n_W[2]


@njit((_F64[::1], numba.int64[::1], _F64, numba.boolean, _F64[::1], _F64[::1], _OUT1),
      cache=True, error_model="numpy")
def impedance_terms(g, hand_pos, force, release, theta, theta_ref, tau) -> None:
    """One finger under impedance, its joints ``hand_pos`` in the hand arrays (Methods D).

    With ``release`` (:func:`hom.sim.controller.releases_normal`: pinch and tripod fingers,
    and free fingers under a force command while they touch) the normal component of the
    joint tracking error is removed from ``θ_ref`` (the inverse-dynamics PD does not fight
    the force):
    ``θ_ref -= g (gᵀ (θ_ref − θ)) / gᵀg`` unless ``gᵀg < 1e-12``; then the impedance torques
    ``tau += force g``. In place, the arithmetic of the numpy formulas to the bit (their dot
    products of a finger's few joints are sequential sums)."""
    n = hand_pos.shape[0]
    if release:
        gg = 0.0
        for i in range(n):
            gg += g[i] * g[i]
        if gg >= 1e-12:
            ge = 0.0
            for i in range(n):
                j = hand_pos[i]
                ge += g[i] * (theta_ref[j] - theta[j])
            s = ge / gg
            for i in range(n):
                j = hand_pos[i]
                theta_ref[j] -= g[i] * s
    for i in range(n):
        j = hand_pos[i]
        tau[j] += force * g[i]
