"""The fingers' kinematic chains from the palm, compiled: finger-body poses and Jacobians.

The controller needs, per finger and update, the finger body's world pose ``X_WB1`` and its
body Jacobian relative to the palm ``J^b_PB1`` (eq. 1 with ``V^b_PB1 = J^b_PB1 u``). Drake
gives them with one ``EvalBodyPoseInWorld`` and one ``CalcJacobianSpatialVelocity`` binding
call per finger (~8 us together); a finger is a short serial chain of revolute joints (and
welds) from the palm, so one compiled call computes them for all fingers from the palm's
world pose and the joint angles:

    X_WC = X_WP · Π_k X_PF,k · X_FM,k(q_k) · X_MC,k      (X_FM = rotation about the axis)
    J^b_PB1[:, v_k] = Ad(X_WB1^-1 X_WM,k) [a_k; 0]        (a_k: joint k's axis in F = M)

Each finger's chain is checked against Drake at construction (several configurations, to
1e-9); a finger whose chain has other joints, or does not match, is marked and the caller
keeps Drake's calls for it (:attr:`FingerChains.exact`).
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable, JointIndex, RevoluteJoint, WeldJoint

from hom.jit import njit, numba  # sets numba's cache dir (the user cache) before decorating
from hom.sim.lifetime import fresh_context

__all__ = ["FingerChains", "chain_kinematics"]

_F64 = numba.float64
_I64 = numba.int64


@njit(cache=True, error_model="numpy")
def _mul(A, B, out) -> None:
    """``out = A B`` for 4x4 homogeneous transforms (bottom row [0, 0, 0, 1])."""
    for i in range(3):
        for j in range(4):
            s = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]
            if j == 3:
                s += A[i, 3]
            out[i, j] = s
    out[3, 0] = 0.0
    out[3, 1] = 0.0
    out[3, 2] = 0.0
    out[3, 3] = 1.0


@njit((_F64[:, :], _F64[::1], _I64[::1], _F64[:, :, :, ::1], _F64[:, :, :, ::1],
       _F64[:, :, ::1], _I64[:, ::1], _I64[:, ::1], numba.boolean[::1], _F64[:, :, ::1],
       _F64[:, :, ::1], _F64[:, :, ::1]), cache=True, error_model="numpy")
def chain_kinematics(X_WP, q, n_links, X_PF, X_MC, axis, q_idx, v_idx, which, X_WB, J,
                     work) -> None:
    """World poses ``X_WB`` (nf, 4, 4) and body Jacobians relative to the palm ``J`` (nf, 6, nv)
    of the fingers' bodies, from the palm's world pose ``X_WP`` and the positions ``q``.

    Finger ``f``'s chain has ``n_links[f]`` joints from the palm outward: ``X_PF[f, k]``
    (joint frame F in the parent body), ``X_MC[f, k]`` (the child body in joint frame M),
    ``axis[f, k]`` (unit, in F), ``q_idx[f, k]`` and ``v_idx[f, k]`` (-1 for a weld).
    Only fingers with ``which[f]`` are computed. Columns of ``J`` outside the chain are zero.
    ``work``: (L + 3, 4, 4) scratch, L = ``X_PF.shape[1]``.
    """
    nf = n_links.shape[0]
    L = X_PF.shape[1]
    T, T2, R = work[L], work[L + 1], work[L + 2]
    for f in range(nf):
        if not which[f]:
            continue
        for i in range(4):
            for j in range(4):
                T[i, j] = X_WP[i, j]
        for k in range(n_links[f]):
            X_WM = work[k]
            _mul(T, X_PF[f, k], T2)  # F in the world
            if q_idx[f, k] >= 0:
                th = q[q_idx[f, k]]
                a0, a1, a2 = axis[f, k, 0], axis[f, k, 1], axis[f, k, 2]
                s, c = np.sin(th), np.cos(th)
                t = 1.0 - c  # Rodrigues: c I + s [a] + t a a^T
                R[0, 0], R[1, 1], R[2, 2] = c + t * a0 * a0, c + t * a1 * a1, c + t * a2 * a2
                R[0, 1], R[1, 0] = t * a0 * a1 - s * a2, t * a0 * a1 + s * a2
                R[0, 2], R[2, 0] = t * a0 * a2 + s * a1, t * a0 * a2 - s * a1
                R[1, 2], R[2, 1] = t * a1 * a2 - s * a0, t * a1 * a2 + s * a0
                R[0, 3], R[1, 3], R[2, 3] = 0.0, 0.0, 0.0
                _mul(T2, R, X_WM)  # M in the world
            else:
                for i in range(4):
                    for j in range(4):
                        X_WM[i, j] = T2[i, j]
            _mul(X_WM, X_MC[f, k], T)  # the child body in the world
        for i in range(4):
            for j in range(4):
                X_WB[f, i, j] = T[i, j]
        for i in range(6):
            for j in range(J.shape[2]):
                J[f, i, j] = 0.0
        for k in range(n_links[f]):
            col = v_idx[f, k]
            if col < 0:
                continue
            # The joint's twist [a; 0] in M, expressed in B at B's origin: Ad(X_WB^-1 X_WM).
            X_WM = work[k]
            a0, a1, a2 = axis[f, k, 0], axis[f, k, 1], axis[f, k, 2]
            # a in the world, then in B; the joint origin relative to B's, in B
            b0 = X_WM[0, 0] * a0 + X_WM[0, 1] * a1 + X_WM[0, 2] * a2
            b1 = X_WM[1, 0] * a0 + X_WM[1, 1] * a1 + X_WM[1, 2] * a2
            b2 = X_WM[2, 0] * a0 + X_WM[2, 1] * a1 + X_WM[2, 2] * a2
            d0, d1, d2 = X_WM[0, 3] - T[0, 3], X_WM[1, 3] - T[1, 3], X_WM[2, 3] - T[2, 3]
            w0 = T[0, 0] * b0 + T[1, 0] * b1 + T[2, 0] * b2
            w1 = T[0, 1] * b0 + T[1, 1] * b1 + T[2, 1] * b2
            w2 = T[0, 2] * b0 + T[1, 2] * b1 + T[2, 2] * b2
            p0 = T[0, 0] * d0 + T[1, 0] * d1 + T[2, 0] * d2
            p1 = T[0, 1] * d0 + T[1, 1] * d1 + T[2, 1] * d2
            p2 = T[0, 2] * d0 + T[1, 2] * d1 + T[2, 2] * d2
            J[f, 0, col] = w0
            J[f, 1, col] = w1
            J[f, 2, col] = w2
            J[f, 3, col] = p1 * w2 - p2 * w1
            J[f, 4, col] = p2 * w0 - p0 * w2
            J[f, 5, col] = p0 * w1 - p1 * w0


class FingerChains:
    """The chains of a hand's finger bodies from the palm, and :func:`chain_kinematics` on them.

    ``bodies``: the finger bodies (in finger order); ``palm_body``: the chains' root.
    :attr:`exact` (nf,) tells which fingers' chains matched Drake at construction (the others
    have no chain data; use Drake for them).
    """

    def __init__(self, plant, palm_body, bodies: list, checks: int = 4, seed: int = 0):
        self.plant = plant
        self.nv = plant.num_velocities()
        inboard = {}
        for i in range(plant.num_joints()):
            j = plant.get_joint(JointIndex(i))
            inboard[j.child_body().index()] = j
        chains: list[list | None] = []
        for body in bodies:
            chain: list | None = []
            b = body
            while b.index() != palm_body.index():
                j = inboard.get(b.index())
                if j is None or not isinstance(j, RevoluteJoint | WeldJoint):
                    chain = None
                    break
                chain.append(j)
                b = j.parent_body()
            chains.append(None if chain is None else chain[::-1])
        nf = len(bodies)
        L = max([len(c) for c in chains if c] or [1])
        self.n_links = np.zeros(nf, dtype=np.int64)
        self.X_PF = np.tile(np.eye(4), (nf, L, 1, 1))
        self.X_MC = np.tile(np.eye(4), (nf, L, 1, 1))
        self.axis = np.zeros((nf, L, 3))
        self.q_idx = -np.ones((nf, L), dtype=np.int64)
        self.v_idx = -np.ones((nf, L), dtype=np.int64)
        for f, chain in enumerate(chains):
            for k, j in enumerate(chain or []):
                self.X_PF[f, k] = j.frame_on_parent().GetFixedPoseInBodyFrame().GetAsMatrix4()
                self.X_MC[f, k] = j.frame_on_child().GetFixedPoseInBodyFrame().inverse() \
                    .GetAsMatrix4()
                if isinstance(j, RevoluteJoint):
                    a = np.asarray(j.revolute_axis(), float)
                    self.axis[f, k] = a / np.linalg.norm(a)
                    self.q_idx[f, k] = j.position_start()
                    self.v_idx[f, k] = j.velocity_start()
            self.n_links[f] = len(chain or [])
        self.exact = np.array([c is not None for c in chains], dtype=bool)
        self._work = np.zeros((L + 3, 4, 4))
        self._check(palm_body, bodies, checks, seed)

    def compute(self, X_WP: np.ndarray, q: np.ndarray,
                which: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """New arrays ``(X_WB (nf, 4, 4), J (nf, 6, nv))`` for the palm pose and positions
        (``q``: the plant's, C-contiguous float64); only the fingers with ``which`` (all
        exact ones by default), the others' entries are undefined."""
        nf = self.n_links.shape[0]
        X = np.empty((nf, 4, 4))
        J = np.empty((nf, 6, self.nv))
        chain_kinematics(X_WP, q, self.n_links, self.X_PF, self.X_MC, self.axis, self.q_idx,
                         self.v_idx, self.exact if which is None else which, X, J, self._work)
        return X, J

    def _check(self, palm_body, bodies, checks: int, seed: int) -> None:
        """Compare with Drake at the default and random joint configurations (to 1e-9)."""
        plant = self.plant
        ctx = fresh_context(plant)
        rng = np.random.default_rng(seed)
        lo, hi = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
        q0 = plant.GetPositions(ctx)
        for trial in range(checks + 1):
            q = q0.copy()
            if trial:
                span = np.isfinite(lo) & np.isfinite(hi)
                q[span] = rng.uniform(lo[span], hi[span])
                rev = self.q_idx[self.q_idx >= 0]
                q[rev] = np.where(np.isfinite(lo[rev]) & np.isfinite(hi[rev]), q[rev],
                                  rng.uniform(-1.5, 1.5, rev.size))
            plant.SetPositions(ctx, q)
            q = plant.GetPositions(ctx)
            X_WP = plant.EvalBodyPoseInWorld(ctx, palm_body).GetAsMatrix4()
            X, J = self.compute(X_WP, np.ascontiguousarray(q, dtype=float))
            for f, body in enumerate(bodies):
                if not self.exact[f]:
                    continue
                X_ref = plant.EvalBodyPoseInWorld(ctx, body).GetAsMatrix4()
                J_ref = plant.CalcJacobianSpatialVelocity(
                    ctx, JacobianWrtVariable.kV, body.body_frame(), np.zeros(3),
                    palm_body.body_frame(), body.body_frame())
                if not (np.abs(X[f] - X_ref).max() < 1e-9 and np.abs(J[f] - J_ref).max() < 1e-9):
                    self.exact[f] = False
