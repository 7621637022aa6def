"""SE(3) for the HOM: poses, adjoints, twists (pure numpy; runs in the 500 Hz loop).

Conventions (DESIGN.md, Modern Robotics by Lynch & Park):

- A pose is a 4x4 homogeneous matrix ``T_AB = [[R_AB, p_AB], [0, 1]]`` (frame B in frame A).
- A twist is ``V = [omega; v]`` (angular first). ``V^b_AB`` is B's body twist relative to A,
  expressed in B: ``[V^b_AB] = T_AB^-1 dT_AB/dt``.
- ``Ad_T = [[R, 0], [hat(p) R, R]]`` maps body twists: for a frame C rigidly attached to B,
  ``V^b_AC = Ad(T_CB) V^b_AB`` -- the building block of the paper's eq. 1.
- Roll-pitch-yaw follows Drake's ``RollPitchYaw``: ``R = Rz(yaw) Ry(pitch) Rx(roll)``.

Every function here allocates only its (small) result; none calls scipy.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "hat",
    "vee",
    "make_T",
    "inv_T",
    "adjoint",
    "twist_hat",
    "exp_so3",
    "log_so3",
    "exp_twist",
    "log_T",
    "body_twist_from_poses",
    "rotation_from_rpy",
    "rpy_from_rotation",
]

Array = NDArray[np.float64]

# Below this rotation angle (rad) the series expansions replace the closed forms.
_SMALL_ANGLE = 1e-4

# Implementation note: numpy's per-call overhead (~1-3 us per small op; np.cross ~50 us,
# np.linalg.norm ~3 us on these machines) dwarfs the arithmetic on 3-vectors, so the functions
# below read their inputs into Python floats once, compute with `math`, and build one array.


def _f3(x: ArrayLike) -> list[float]:
    """A 3-vector as three Python floats (a float array is read as it is: no conversion)."""
    if type(x) is np.ndarray and x.dtype == np.float64:
        return x.reshape(3).tolist()
    return np.asarray(x, dtype=float).reshape(3).tolist()


def cross3(a: ArrayLike, b: ArrayLike) -> NDArray:
    """Cross product of two 3-vectors (``np.cross`` costs ~50 us a call here, this ~3 us)."""
    a0, a1, a2 = _f3(a)
    b0, b1, b2 = _f3(b)
    return np.array((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0))


def _rows(T: ArrayLike) -> list[list[float]]:
    """A 4x4 (or 3x3) matrix as nested Python lists."""
    return np.asarray(T, dtype=float).tolist()


def hat(w: ArrayLike) -> Array:
    """Skew-symmetric matrix ``[w]`` with ``hat(w) @ x == cross(w, x)``."""
    w0, w1, w2 = _f3(w)
    return np.array([[0.0, -w2, w1], [w2, 0.0, -w0], [-w1, w0, 0.0]])


def vee(W: ArrayLike) -> Array:
    """Inverse of :func:`hat` (reads the skew part; no symmetry check)."""
    W = np.asarray(W, dtype=float)
    return np.array([W[2, 1], W[0, 2], W[1, 0]])


def make_T(R: ArrayLike, p: ArrayLike) -> Array:
    """Homogeneous transform from a rotation matrix ``R`` and a translation ``p``."""
    T = np.zeros((4, 4))
    T[:3, :3] = R
    T[:3, 3] = np.asarray(p, dtype=float).reshape(3)
    T[3, 3] = 1.0
    return T


def inv_T(T: ArrayLike) -> Array:
    """Inverse of a homogeneous transform: ``[[R^T, -R^T p], [0, 1]]``."""
    (r00, r01, r02, p0), (r10, r11, r12, p1), (r20, r21, r22, p2) = _rows(T)[:3]
    return np.array(
        [
            [r00, r10, r20, -(r00 * p0 + r10 * p1 + r20 * p2)],
            [r01, r11, r21, -(r01 * p0 + r11 * p1 + r21 * p2)],
            [r02, r12, r22, -(r02 * p0 + r12 * p1 + r22 * p2)],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def adjoint(T: ArrayLike) -> Array:
    """Adjoint ``Ad_T = [[R, 0], [hat(p) R, R]]`` (6x6) for twists ``[omega; v]``."""
    (r00, r01, r02, p0), (r10, r11, r12, p1), (r20, r21, r22, p2) = _rows(T)[:3]
    # column j of hat(p) R is p x R[:, j]
    a00, a10, a20 = p1 * r20 - p2 * r10, p2 * r00 - p0 * r20, p0 * r10 - p1 * r00
    a01, a11, a21 = p1 * r21 - p2 * r11, p2 * r01 - p0 * r21, p0 * r11 - p1 * r01
    a02, a12, a22 = p1 * r22 - p2 * r12, p2 * r02 - p0 * r22, p0 * r12 - p1 * r02
    return np.array(
        [
            [r00, r01, r02, 0.0, 0.0, 0.0],
            [r10, r11, r12, 0.0, 0.0, 0.0],
            [r20, r21, r22, 0.0, 0.0, 0.0],
            [a00, a01, a02, r00, r01, r02],
            [a10, a11, a12, r10, r11, r12],
            [a20, a21, a22, r20, r21, r22],
        ]
    )


def twist_hat(V: ArrayLike) -> Array:
    """4x4 matrix ``[V] = [[hat(omega), v], [0, 0]]`` of a twist ``V = [omega; v]``."""
    w0, w1, w2, v0, v1, v2 = np.asarray(V, dtype=float).reshape(6).tolist()
    return np.array(
        [[0.0, -w2, w1, v0], [w2, 0.0, -w0, v1], [-w1, w0, 0.0, v2], [0.0, 0.0, 0.0, 0.0]]
    )


def _exp_coefficients(phi: float) -> tuple[float, float, float]:
    """``sin(phi)/phi, (1 - cos(phi))/phi^2, (phi - sin(phi))/phi^3``, accurate near 0."""
    if phi < _SMALL_ANGLE:
        p2 = phi * phi
        return 1.0 - p2 / 6.0, 0.5 - p2 / 24.0, 1.0 / 6.0 - p2 / 120.0
    s = math.sin(phi)
    h = math.sin(0.5 * phi) / phi
    return s / phi, 2.0 * h * h, (phi - s) / (phi * phi * phi)  # 1 - cos = 2 sin^2(phi/2)


def _rodrigues(w0: float, w1: float, w2: float, a: float, b: float) -> list[list[float]]:
    """``I + a [w] + b [w]^2`` with ``[w]^2 = w w^T - |w|^2 I``."""
    q = w0 * w0 + w1 * w1 + w2 * w2
    return [
        [1.0 + b * (w0 * w0 - q), -a * w2 + b * w0 * w1, a * w1 + b * w0 * w2],
        [a * w2 + b * w0 * w1, 1.0 + b * (w1 * w1 - q), -a * w0 + b * w1 * w2],
        [-a * w1 + b * w0 * w2, a * w0 + b * w1 * w2, 1.0 + b * (w2 * w2 - q)],
    ]


def exp_so3(w: ArrayLike) -> Array:
    """Rodrigues' formula: ``exp(hat(w))`` for a rotation vector ``w`` (rad)."""
    w0, w1, w2 = _f3(w)
    a, b, _ = _exp_coefficients(math.sqrt(w0 * w0 + w1 * w1 + w2 * w2))
    return np.array(_rodrigues(w0, w1, w2, a, b))


def _log_so3_angle(R: list[list[float]]) -> tuple[float, float, float, float]:
    """Rotation vector ``(w0, w1, w2)`` and angle ``phi`` in [0, pi] (robust at 0 and pi)."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R
    s0, s1, s2 = r21 - r12, r02 - r20, r10 - r01  # vee(R - R^T) = 2 sin(phi) k
    sin_phi = 0.5 * math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
    cos_phi = 0.5 * (r00 + r11 + r22 - 1.0)
    phi = math.atan2(sin_phi, cos_phi)
    if phi < _SMALL_ANGLE:
        c = 0.5 * (1.0 + phi * phi / 6.0)  # phi / (2 sin(phi)) = (1 + phi^2/6 + O(phi^4)) / 2
        return c * s0, c * s1, c * s2, phi
    if cos_phi > -0.5:  # phi < 2 pi / 3: sin(phi) well away from zero
        c = 0.5 * phi / sin_phi
        return c * s0, c * s1, c * s2, phi
    # Near pi: the axis from the symmetric part, (R + R^T)/2 = cos(phi) I + (1 - cos(phi)) k k^T.
    Ra = np.asarray(R)
    kk = (0.5 * (Ra + Ra.T) - cos_phi * np.eye(3)) / (1.0 - cos_phi)
    i = int(np.argmax(np.diag(kk)))
    k = (kk[:, i] / math.sqrt(max(float(kk[i, i]), 1e-300))).tolist()
    nk = math.sqrt(k[0] * k[0] + k[1] * k[1] + k[2] * k[2])
    sign = 1.0 if k[0] * s0 + k[1] * s1 + k[2] * s2 >= 0.0 else -1.0  # s = 2 sin(phi) k
    c = sign * phi / nk
    return c * k[0], c * k[1], c * k[2], phi


def log_so3(R: ArrayLike) -> Array:
    """Rotation vector ``w`` (|w| in [0, pi]) with ``exp_so3(w) == R``."""
    return np.array(_log_so3_angle(np.asarray(R, dtype=float).tolist())[:3])


def exp_twist(V: ArrayLike, theta: float = 1.0) -> Array:
    """Matrix exponential ``exp([V] theta)`` of a twist (Modern Robotics, eq. 3.88).

    ``V`` need not be normalized: the screw axis and the angle are taken from ``V * theta``.
    ``p = (I theta + (1 - cos) [w] + (theta - sin) [w]^2) v`` in MR's unit-axis form.
    """
    th = float(theta)
    w0, w1, w2, v0, v1, v2 = (c * th for c in np.asarray(V, dtype=float).reshape(6).tolist())
    phi = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    a, b, c = _exp_coefficients(phi)
    R = _rodrigues(w0, w1, w2, a, b)
    x0, x1, x2 = w1 * v2 - w2 * v1, w2 * v0 - w0 * v2, w0 * v1 - w1 * v0  # w x v
    y0, y1, y2 = w1 * x2 - w2 * x1, w2 * x0 - w0 * x2, w0 * x1 - w1 * x0  # w x (w x v)
    R[0].append(v0 + b * x0 + c * y0)
    R[1].append(v1 + b * x1 + c * y1)
    R[2].append(v2 + b * x2 + c * y2)
    R.append([0.0, 0.0, 0.0, 1.0])
    return np.array(R)


def log_T(T: ArrayLike) -> Array:
    """Twist ``V`` (rotation angle in [0, pi]) with ``exp_twist(V) == T`` (MR, Alg. 3.2)."""
    rows = _rows(T)
    w0, w1, w2, phi = _log_so3_angle([r[:3] for r in rows[:3]])
    p0, p1, p2 = rows[0][3], rows[1][3], rows[2][3]
    # G^-1(phi) = I - [w]/2 + (1/phi^2 - cot(phi/2) / (2 phi)) [w]^2 for the unnormalized w.
    if phi < _SMALL_ANGLE:
        d = 1.0 / 12.0 + phi * phi / 720.0
    else:
        d = 1.0 / (phi * phi) - 0.5 / (phi * math.tan(0.5 * phi))
    x0, x1, x2 = w1 * p2 - w2 * p1, w2 * p0 - w0 * p2, w0 * p1 - w1 * p0  # w x p
    y0, y1, y2 = w1 * x2 - w2 * x1, w2 * x0 - w0 * x2, w0 * x1 - w1 * x0  # w x (w x p)
    return np.array(
        [w0, w1, w2, p0 - 0.5 * x0 + d * y0, p1 - 0.5 * x1 + d * y1, p2 - 0.5 * x2 + d * y2]
    )


def body_twist_from_poses(T_a: ArrayLike, T_b: ArrayLike, dt: float) -> Array:
    """Finite-difference body twist ``log(T_a^-1 T_b) / dt`` of a motion from ``T_a`` to ``T_b``.

    With ``T_a = T(t - h)``, ``T_b = T(t + h)``, ``dt = 2 h`` this is a central difference of
    ``V^b(t)`` with O(h^2) error.
    """
    return log_T(inv_T(T_a) @ np.asarray(T_b, dtype=float)) / float(dt)


def rotation_from_rpy(rpy: ArrayLike) -> Array:
    """Rotation matrix ``Rz(yaw) Ry(pitch) Rx(roll)`` from ``[roll, pitch, yaw]`` (Drake's RPY)."""
    r, p, y = _f3(rpy)
    cr, sr = math.cos(r), math.sin(r)
    cp, sp = math.cos(p), math.sin(p)
    cy, sy = math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def rpy_from_rotation(R: ArrayLike) -> Array:
    """``[roll, pitch, yaw]`` with roll, yaw in [-pi, pi] and pitch in [-pi/2, pi/2].

    Yaw is read first; the remaining ``Rz(-yaw) R = Ry(pitch) Rx(roll)`` gives pitch and roll
    from well-conditioned entries, so ``rotation_from_rpy(rpy_from_rotation(R))`` reproduces
    ``R`` to round-off even at gimbal lock (where only yaw -/+ roll is defined and yaw is 0).
    """
    (r00, r01, r02), (r10, r11, r12), (r20, _, _) = np.asarray(R, dtype=float).tolist()
    y = math.atan2(r10, r00)
    cy, sy = math.cos(y), math.sin(y)
    # Rows of Rz(-y) R: row0 = cy R0 + sy R1, row1 = -sy R0 + cy R1, row2 = R2.
    m00 = cy * r00 + sy * r10  # = cos(pitch) >= 0
    m11 = -sy * r01 + cy * r11  # = cos(roll)
    m12 = -sy * r02 + cy * r12  # = -sin(roll)
    return np.array([math.atan2(-m12, m11), math.atan2(-r20, m00), y])
