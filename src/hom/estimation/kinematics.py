"""Roll-slide contact kinematics: surface Jacobians and reference geodesic velocities.

Paper Methods C, the equation after eqs. 4-6 (and DESIGN.md, "Contact kinematics, written out").

Surface Jacobian. A frame ``{C}`` moves on a body's surface: x = outward normal n, (y, z) an
orthonormal tangent basis, parallel transported. Its body twist relative to the body, in C, for
the geodesic velocity ``g = [g_y, g_z]`` is: linear part ``[0, g_y, g_z]``; the normal turns by
the shape operator, ``R^T n_dot = [0; K g]``, and ``n_dot = omega x n`` gives
``omega_y = -(K g)_z``, ``omega_z = (K g)_y``; parallel transport gives ``omega_x = 0``. So

    G(K) = [0; J K; 0; I2]   (rows omega_x; omega_y, omega_z; v_x; v_y, v_z),  J = [[0,-1],[1,0]]

with K the 2x2 curvature tensor in (y, z), positive for convex surfaces.

Roll-slide equation. ``{L_j}`` are fixed to body j and coincide with ``{C_j}`` at this instant;
``{C_0}`` and ``{C_1}`` stay in contact (common origin, opposite normals, any spin about the
normal). Differentiating ``T_C0C1 = T_C0L0 T_L0L1 T_L1C1`` at the instant gives

    V^b_C0C1 = G_1 g_1 + V^b_L0L1 - Ad(T_C1C0) G_0 g_0,

and contact keeps every row of ``V^b_C0C1`` but the spin at zero. Keeping the roll rows (1, 2)
and the slide rows (4, 5), ``S [Ad(T_C1C0) G_0(K_0), -G_1(K_1)] [g_0; g_1] = S V^b_L0L1``:
four equations, four unknowns, singular when the relative curvature vanishes (flat on flat),
so it is solved in damped least squares. Twists are ``[omega; v]``, ``V^b_L0L1`` expressed in
``{L_1}`` (= ``{C_1}``), as in paper eq. 1.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hom.estimation.surface import _f2

__all__ = ["J", "ROLL_SLIDE_ROWS", "surface_jacobian", "roll_slide_matrix", "roll_slide_gdot"]

Array = NDArray[np.float64]

J: Array = np.array([[0.0, -1.0], [1.0, 0.0]])
"""Rotation by +90 degrees in the tangent plane: ``J K g`` is the (y, z) angular velocity."""

ROLL_SLIDE_ROWS = (1, 2, 4, 5)
"""Rows of ``V^b_L0L1 = [v_spin, v_roll(2), v_sep, v_slide(2)]`` kept by S."""


def surface_jacobian(K: ArrayLike) -> Array:
    """Surface Jacobian ``G(K)`` (6x2): body twist of a surface frame per unit geodesic velocity.

    ``G(K) = [0; J K; 0; I2]`` in rows ``(omega_x; omega_y, omega_z; v_x; v_y, v_z)``."""
    (k00, k01), (k10, k11) = _rows2(K)
    return np.array(((0.0, 0.0), (-k10, -k11), (k00, k01), (0.0, 0.0), (1.0, 0.0), (0.0, 1.0)))


def _rows2(K: ArrayLike) -> list[list[float]]:
    if type(K) is np.ndarray:
        return K.reshape(2, 2).tolist()
    return np.asarray(K, dtype=float).reshape(2, 2).tolist()


def _roll_slide_rows(K0: ArrayLike, K1: ArrayLike, T_C1C0: ArrayLike) -> list[list[float]]:
    """Rows of ``[Ad(T_C1C0) G_0(K_0), -G_1(K_1)]`` (6x4) on floats.

    Column c of ``G_0`` is ``omega = (0, (J K_0)_0c, (J K_0)_1c)``, ``v = e_{c+1}``; the adjoint
    maps it to ``(R omega, p x R omega + R v)``. ``-G_1`` has ``-J K_1 = [[k10, k11],
    [-k00, -k01]]`` in the (omega_y, omega_z) rows and ``-I2`` in the (v_y, v_z) rows."""
    (a00, a01), (a10, a11) = _rows2(K0)
    (b00, b01), (b10, b11) = _rows2(K1)
    T = T_C1C0 if type(T_C1C0) is np.ndarray else np.asarray(T_C1C0, dtype=float)
    (r00, r01, r02, px), (r10, r11, r12, py), (r20, r21, r22, pz), _ = T.tolist()
    # column 0: J K_0 e_0 = (-a10, a00); R v = R e_1
    wx, wy, wz = -r01 * a10 + r02 * a00, -r11 * a10 + r12 * a00, -r21 * a10 + r22 * a00
    c0 = (wx, wy, wz, py * wz - pz * wy + r01, pz * wx - px * wz + r11, px * wy - py * wx + r21)
    # column 1: J K_0 e_1 = (-a11, a01); R v = R e_2
    wx, wy, wz = -r01 * a11 + r02 * a01, -r11 * a11 + r12 * a01, -r21 * a11 + r22 * a01
    c1 = (wx, wy, wz, py * wz - pz * wy + r02, pz * wx - px * wz + r12, px * wy - py * wx + r22)
    return [
        [c0[0], c1[0], 0.0, 0.0],
        [c0[1], c1[1], b10, b11],
        [c0[2], c1[2], -b00, -b01],
        [c0[3], c1[3], 0.0, 0.0],
        [c0[4], c1[4], -1.0, 0.0],
        [c0[5], c1[5], 0.0, -1.0],
    ]


def roll_slide_matrix(K0: ArrayLike, K1: ArrayLike, T_C1C0: ArrayLike) -> Array:
    """Full 6x4 map ``[Ad(T_C1C0) G_0(K_0), -G_1(K_1)]`` from ``[g_0; g_1]`` to the relative
    contact twist ``V^b_L0L1`` (spin and separation rows included; contact keeps the
    separation row at zero, and the spin row is the spin the contact kinematics imply)."""
    return np.array(_roll_slide_rows(K0, K1, T_C1C0))


def roll_slide_gdot(
    K0: ArrayLike,
    K1: ArrayLike,
    T_C1C0: ArrayLike,
    v_ref_roll: ArrayLike,
    v_ref_slide: ArrayLike,
    damping: float = 1e-2,
) -> tuple[Array, Array]:
    """Reference geodesic velocities ``(g0_dot, g1_dot)`` of the object's and the finger's
    contact frames for a reference roll and slide (paper, equation after eqs. 4-6).

    Solves ``S [Ad(T_C1C0) G_0(K_0), -G_1(K_1)] [g_0; g_1] = [v_roll; v_slide]`` in damped least
    squares, ``min |A x - b|^2 + damping^2 |x|^2``. The damping bounds the answer when the
    relative curvature vanishes (``|x| <= |b| / (2 damping)``; flat on flat gives the
    minimum-norm slide split between the two bodies) and biases a well-posed answer only by a
    relative ``(damping / sigma)^2`` (sigma >= 1 for a finite relative curvature, since the
    slide rows have unit gains). ``g0_dot`` is in C0's (y, z) basis, ``g1_dot`` in C1's.
    ``T_C1C0`` is the 4x4 pose of C0 in C1 (rotation flips the normal).

    With ``damping > 0`` the 4x4 normal equations are solved by a Cholesky factorization on
    Python floats (no numpy call but the input conversions); ``damping = 0`` uses
    ``np.linalg.lstsq``."""
    rows = _roll_slide_rows(K0, K1, T_C1C0)
    A = [rows[i] for i in ROLL_SLIDE_ROWS]
    b = _f2(v_ref_roll) + _f2(v_ref_slide)
    if damping > 0.0:
        x = _damped_normal_solve(A, b, damping * damping)
    else:
        x = np.linalg.lstsq(np.array(A), np.array(b), rcond=None)[0].tolist()
    return np.array(x[:2]), np.array(x[2:])


def _damped_normal_solve(A: list[list[float]], b: list[float], lam: float) -> list[float]:
    """Solve ``(A^T A + lam I) x = A^T b`` (A 4x4, lam > 0: positive definite) by an unrolled
    Cholesky factorization ``L L^T`` (plain floats: ~100 operations)."""
    (a00, a01, a02, a03), (a10, a11, a12, a13), (a20, a21, a22, a23), (a30, a31, a32, a33) = A
    b0, b1, b2, b3 = b
    n00 = a00 * a00 + a10 * a10 + a20 * a20 + a30 * a30 + lam
    n10 = a01 * a00 + a11 * a10 + a21 * a20 + a31 * a30
    n20 = a02 * a00 + a12 * a10 + a22 * a20 + a32 * a30
    n30 = a03 * a00 + a13 * a10 + a23 * a20 + a33 * a30
    n11 = a01 * a01 + a11 * a11 + a21 * a21 + a31 * a31 + lam
    n21 = a02 * a01 + a12 * a11 + a22 * a21 + a32 * a31
    n31 = a03 * a01 + a13 * a11 + a23 * a21 + a33 * a31
    n22 = a02 * a02 + a12 * a12 + a22 * a22 + a32 * a32 + lam
    n32 = a03 * a02 + a13 * a12 + a23 * a22 + a33 * a32
    n33 = a03 * a03 + a13 * a13 + a23 * a23 + a33 * a33 + lam
    r0 = a00 * b0 + a10 * b1 + a20 * b2 + a30 * b3
    r1 = a01 * b0 + a11 * b1 + a21 * b2 + a31 * b3
    r2 = a02 * b0 + a12 * b1 + a22 * b2 + a32 * b3
    r3 = a03 * b0 + a13 * b1 + a23 * b2 + a33 * b3
    l00 = math.sqrt(n00)
    l10, l20, l30 = n10 / l00, n20 / l00, n30 / l00
    l11 = math.sqrt(n11 - l10 * l10)
    l21 = (n21 - l20 * l10) / l11
    l31 = (n31 - l30 * l10) / l11
    l22 = math.sqrt(n22 - l20 * l20 - l21 * l21)
    l32 = (n32 - l30 * l20 - l31 * l21) / l22
    l33 = math.sqrt(n33 - l30 * l30 - l31 * l31 - l32 * l32)
    y0 = r0 / l00
    y1 = (r1 - l10 * y0) / l11
    y2 = (r2 - l20 * y0 - l21 * y1) / l22
    y3 = (r3 - l30 * y0 - l31 * y1 - l32 * y2) / l33
    x3 = y3 / l33
    x2 = (y2 - l32 * x3) / l22
    x1 = (y1 - l21 * x2 - l31 * x3) / l11
    x0 = (y0 - l10 * x1 - l20 * x2 - l30 * x3) / l00
    return [x0, x1, x2, x3]
