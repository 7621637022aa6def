"""Generalized contact frames (GCFs) and the relative contact twist (paper Methods B, eq. 1).

Each finger has two GCFs: ``L1`` fixed to the finger body ``B1`` and ``L0`` fixed to the object
``B0``. The x-axis is the normal. ``L1.x`` points from the finger toward the object, ``L0.x`` is
the object's outward normal toward the finger (``L0.x = -L1.x``); ``L1.y`` is the finger body's
distal joint axis projected onto the tangent plane ("maximally aligned"), ``L0.y = L1.y``, and
``z = x cross y`` in both, so ``L0.z = -L1.z``.

The relative contact twist (eq. 1), L1's body twist relative to the object, expressed in L1::

    V^b_L0L1 = Ad(T_L1B1) V^b_PB1 - Ad(T_L1B0) V^b_PB0 = [v_spin, v_roll(2), v_sep, v_slide(2)]

It does not depend on which object-fixed frame plays ``L0``. Positive ``v_sep`` means the
finger approaches the object (L1's origin moves along L1.x, toward the object).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hom.spatial import adjoint, inv_T

__all__ = [
    "SPIN",
    "ROLL",
    "SEP",
    "SLIDE",
    "COMPONENT_NAMES",
    "GCF",
    "frame_from_normal",
    "gcf_from_witness",
    "relative_contact_twist",
    "relative_twist_affine",
    "split_relative_twist",
    "join_relative_twist",
]

Array = NDArray[np.float64]

# Indices of the relative contact velocities in V^b_L0L1 (x-axis normal, eq. 1).
SPIN: int = 0
ROLL: tuple[int, int] = (1, 2)
SEP: int = 3
SLIDE: tuple[int, int] = (4, 5)
COMPONENT_NAMES: tuple[str, ...] = ("spin", "roll_y", "roll_z", "sep", "slide_y", "slide_z")
_ROLL_SLICE = slice(ROLL[0], ROLL[1] + 1)
_SLIDE_SLICE = slice(SLIDE[0], SLIDE[1] + 1)

# y_hint is treated as parallel to the normal when its tangential part is shorter than this
# fraction of its length.
_PARALLEL_TOL = 1e-9



def contact_velocity(sep: float = 0.0, slide_y: float = 0.0, slide_z: float = 0.0) -> Array:
    """A reference relative contact velocity (eq. 1 order) with only ``v_sep`` and
    ``v_slide`` set."""
    v = np.zeros(6)
    v[SEP] = sep
    v[SLIDE[0]] = slide_y
    v[SLIDE[1]] = slide_z
    return v

def frame_from_normal(normal: ArrayLike, y_hint: ArrayLike) -> Array:
    """Rotation ``[x, y, z]`` (columns), see :func:`_frame_rows` (``x`` = normal, ``y`` maximally
    aligned with ``y_hint``, ``z = x cross y``; deterministic fallback for a parallel hint)."""
    return np.array(_frame_rows(normal, y_hint))


def _frame_rows(normal: ArrayLike, y_hint: ArrayLike) -> list[list[float]]:
    """Rotation ``[x, y, z]`` (columns) with ``x`` along ``normal`` and ``y`` maximally aligned.

    ``y`` is ``y_hint`` projected onto the plane orthogonal to ``x``, normalized: among unit
    vectors orthogonal to ``x`` it maximizes ``y . y_hint``. ``z = x cross y``.

    Fallback (deterministic): if ``y_hint`` is zero or (nearly) parallel to ``x`` -- its
    tangential part shorter than 1e-9 of its length -- the world basis axis least aligned with
    ``x`` (smallest ``|x_i|``, lowest index on ties) is projected instead.
    """
    # Python floats: numpy's small-array overhead (np.cross ~50 us here) would dominate.
    x0, x1, x2 = np.asarray(normal, dtype=float).reshape(3).tolist()
    nx = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    if not nx > 0.0:
        raise ValueError("frame_from_normal: the normal must be a nonzero vector")
    x0, x1, x2 = x0 / nx, x1 / nx, x2 / nx
    h0, h1, h2 = np.asarray(y_hint, dtype=float).reshape(3).tolist()
    d = x0 * h0 + x1 * h1 + x2 * h2
    y0, y1, y2 = h0 - d * x0, h1 - d * x1, h2 - d * x2
    ny = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    if not ny > _PARALLEL_TOL * math.sqrt(h0 * h0 + h1 * h1 + h2 * h2):
        ax = [abs(x0), abs(x1), abs(x2)]
        e = [0.0, 0.0, 0.0]
        e[ax.index(min(ax))] = 1.0
        d = x0 * e[0] + x1 * e[1] + x2 * e[2]
        y0, y1, y2 = e[0] - d * x0, e[1] - d * x1, e[2] - d * x2
        ny = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    y0, y1, y2 = y0 / ny, y1 / ny, y2 / ny
    z0, z1, z2 = x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0
    return [[x0, y0, z0], [x1, y1, z1], [x2, y2, z2]]


@dataclass(eq=False)
class GCF:
    """One finger's pair of generalized contact frames.

    Attributes:
        T_B1L1: pose of L1 in the finger-body frame B1 (4x4).
        T_B0L0: pose of L0 in the object frame B0 (4x4).
        signed_distance: finger-object signed distance (m); negative = penetration.
        in_contact: whether the frames come from a contact (CoP) rather than witness points.
    """

    T_B1L1: Array
    T_B0L0: Array
    signed_distance: float
    in_contact: bool = False

    @property
    def T_L1B1(self) -> Array:
        """Pose of B1 in L1, the transform eq. 1 applies to ``V^b_PB1``."""
        return inv_T(self.T_B1L1)

    def T_L1B0(self, T_PB1: ArrayLike, T_PB0: ArrayLike) -> Array:
        """Pose of the object frame B0 in L1, given both bodies' poses in the palm frame P."""
        return inv_T(np.asarray(T_PB1, dtype=float) @ self.T_B1L1) @ np.asarray(T_PB0, float)

    def relative_twist(
        self, T_PB1: ArrayLike, V_PB1: ArrayLike, T_PB0: ArrayLike, V_PB0: ArrayLike
    ) -> Array:
        """``V^b_L0L1`` (eq. 1) from the bodies' palm-relative poses and body twists."""
        return relative_contact_twist(self.T_L1B1, V_PB1, self.T_L1B0(T_PB1, T_PB0), V_PB0)


def gcf_from_witness(
    p_W1: ArrayLike,
    p_W0: ArrayLike,
    n_W: ArrayLike,
    axis_W: ArrayLike,
    T_WB1: ArrayLike,
    T_WB0: ArrayLike,
    signed_distance: float,
    in_contact: bool = False,
) -> GCF:
    """GCFs from a pair of witness (or closest) points, all inputs in the world frame W.

    Args:
        p_W1: witness point on the finger body; L1's origin.
        p_W0: witness point on the object; L0's origin.
        n_W: normal pointing from the finger toward the object (L1.x; L0.x = -n_W).
        axis_W: the finger body's distal joint axis (L1.y is maximally aligned with it).
        T_WB1, T_WB0: poses of the finger body B1 and of the object B0.
        signed_distance: signed distance (m), negative = penetration.
        in_contact: stored as given.
    """
    R1 = _frame_rows(n_W, axis_W)
    R0 = [[-r[0], r[1], -r[2]] for r in R1]  # x0 = -x1, y0 = y1, z0 = x0 x y0 = -z1
    return GCF(
        T_B1L1=_pose_in_body(T_WB1, R1, p_W1),
        T_B0L0=_pose_in_body(T_WB0, R0, p_W0),
        signed_distance=float(signed_distance),
        in_contact=bool(in_contact),
    )


def _pose_in_body(T_WB: ArrayLike, R_WL: list[list[float]], p_WL: ArrayLike) -> Array:
    """``T_BL = T_WB^-1 T_WL = [[R_WB^T R_WL, R_WB^T (p_WL - p_WB)], [0, 1]]`` (Python floats)."""
    (a00, a01, a02, t0), (a10, a11, a12, t1), (a20, a21, a22, t2) = (
        np.asarray(T_WB, dtype=float)[:3].tolist()
    )
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R_WL
    q0, q1, q2 = np.asarray(p_WL, dtype=float).reshape(3).tolist()
    d0, d1, d2 = q0 - t0, q1 - t1, q2 - t2
    return np.array(
        [
            [a00 * r00 + a10 * r10 + a20 * r20, a00 * r01 + a10 * r11 + a20 * r21,
             a00 * r02 + a10 * r12 + a20 * r22, a00 * d0 + a10 * d1 + a20 * d2],
            [a01 * r00 + a11 * r10 + a21 * r20, a01 * r01 + a11 * r11 + a21 * r21,
             a01 * r02 + a11 * r12 + a21 * r22, a01 * d0 + a11 * d1 + a21 * d2],
            [a02 * r00 + a12 * r10 + a22 * r20, a02 * r01 + a12 * r11 + a22 * r21,
             a02 * r02 + a12 * r12 + a22 * r22, a02 * d0 + a12 * d1 + a22 * d2],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def relative_contact_twist(
    T_L1B1: ArrayLike, V_PB1: ArrayLike, T_L1B0: ArrayLike, V_PB0: ArrayLike
) -> Array:
    """Relative contact twist, paper eq. 1: ``Ad(T_L1B1) V^b_PB1 - Ad(T_L1B0) V^b_PB0``.

    Returns ``V^b_L0L1 = [v_spin, v_roll(2), v_sep, v_slide(2)]`` (x-axis normal).
    """
    a = _adjoint_apply(T_L1B1, V_PB1)
    b = _adjoint_apply(T_L1B0, V_PB0)
    return np.array([a[i] - b[i] for i in range(6)])


def relative_twist_affine(
    T_L1B1: ArrayLike, J_PB1: ArrayLike, T_L1B0: ArrayLike, V_PB0: ArrayLike
) -> tuple[Array, Array]:
    """Eq. 1 with ``V^b_PB1 = J^b_PB1 u`` substituted: ``V^b_L0L1(u) = A u + b`` (for eq. 2).

    ``A = Ad(T_L1B1) J^b_PB1`` (6 x n), ``b = -Ad(T_L1B0) V^b_PB0`` (6,).
    """
    A = adjoint(T_L1B1) @ np.asarray(J_PB1, dtype=float)
    b = _adjoint_apply(T_L1B0, V_PB0)
    return A, np.array([-b[i] for i in range(6)])


def _adjoint_apply(T: ArrayLike, V: ArrayLike) -> list[float]:
    """``Ad_T V = [R w; p x (R w) + R v]`` without forming the 6x6 matrix."""
    (r00, r01, r02, p0), (r10, r11, r12, p1), (r20, r21, r22, p2) = (
        np.asarray(T, dtype=float)[:3].tolist()
    )
    w0, w1, w2, v0, v1, v2 = np.asarray(V, dtype=float).reshape(6).tolist()
    a0 = r00 * w0 + r01 * w1 + r02 * w2
    a1 = r10 * w0 + r11 * w1 + r12 * w2
    a2 = r20 * w0 + r21 * w1 + r22 * w2
    return [
        a0,
        a1,
        a2,
        p1 * a2 - p2 * a1 + r00 * v0 + r01 * v1 + r02 * v2,
        p2 * a0 - p0 * a2 + r10 * v0 + r11 * v1 + r12 * v2,
        p0 * a1 - p1 * a0 + r20 * v0 + r21 * v1 + r22 * v2,
    ]


def split_relative_twist(V: ArrayLike) -> dict[str, float | Array]:
    """Components of ``V^b_L0L1``: spin (float), roll (2), sep (float), slide (2)."""
    V = np.asarray(V, dtype=float).reshape(6)
    return {
        "spin": float(V[SPIN]),
        "roll": V[_ROLL_SLICE].copy(),
        "sep": float(V[SEP]),
        "slide": V[_SLIDE_SLICE].copy(),
    }


def join_relative_twist(
    spin: float = 0.0,
    roll: ArrayLike = (0.0, 0.0),
    sep: float = 0.0,
    slide: ArrayLike = (0.0, 0.0),
) -> Array:
    """Inverse of :func:`split_relative_twist`: ``[spin, roll(2), sep, slide(2)]``."""
    V = np.empty(6)
    V[SPIN] = spin
    V[_ROLL_SLICE] = np.asarray(roll, dtype=float).reshape(2)
    V[SEP] = sep
    V[_SLIDE_SLICE] = np.asarray(slide, dtype=float).reshape(2)
    return V
