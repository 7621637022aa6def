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

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hom.spatial import adjoint

__all__ = ["J", "ROLL_SLIDE_ROWS", "surface_jacobian", "roll_slide_matrix", "roll_slide_gdot"]

Array = NDArray[np.float64]

J: Array = np.array([[0.0, -1.0], [1.0, 0.0]])
"""Rotation by +90 degrees in the tangent plane: ``J K g`` is the (y, z) angular velocity."""

ROLL_SLIDE_ROWS = (1, 2, 4, 5)
"""Rows of ``V^b_L0L1 = [v_spin, v_roll(2), v_sep, v_slide(2)]`` kept by S."""


def surface_jacobian(K: ArrayLike) -> Array:
    """Surface Jacobian ``G(K)`` (6x2): body twist of a surface frame per unit geodesic velocity.

    ``G(K) = [0; J K; 0; I2]`` in rows ``(omega_x; omega_y, omega_z; v_x; v_y, v_z)``."""
    K = np.asarray(K, dtype=float).reshape(2, 2)
    G = np.zeros((6, 2))
    G[1:3] = J @ K
    G[4, 0] = 1.0
    G[5, 1] = 1.0
    return G


def roll_slide_matrix(K0: ArrayLike, K1: ArrayLike, T_C1C0: ArrayLike) -> Array:
    """Full 6x4 map ``[Ad(T_C1C0) G_0(K_0), -G_1(K_1)]`` from ``[g_0; g_1]`` to the relative
    contact twist ``V^b_L0L1`` (spin and separation rows included; contact keeps the
    separation row at zero, and the spin row is the spin the contact kinematics imply)."""
    A = np.empty((6, 4))
    A[:, :2] = adjoint(T_C1C0) @ surface_jacobian(K0)
    A[:, 2:] = -surface_jacobian(K1)
    return A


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
    ``T_C1C0`` is the 4x4 pose of C0 in C1 (rotation flips the normal)."""
    A = roll_slide_matrix(K0, K1, T_C1C0)[ROLL_SLIDE_ROWS, :]
    b = np.concatenate((np.asarray(v_ref_roll, dtype=float), np.asarray(v_ref_slide, dtype=float)))
    if damping > 0.0:
        x = np.linalg.solve(A.T @ A + damping**2 * np.eye(4), A.T @ b)
    else:
        x = np.linalg.lstsq(A, b, rcond=None)[0]
    return x[:2], x[2:]
