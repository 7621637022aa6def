"""Per-finger motion planner (paper eq. 2): bounded least squares of relative contact velocities.

With the finger body's Jacobian ``V^b_PB1 = J^b_PB1 u`` substituted into eq. 1, the relative
contact twist predicted for joint velocities ``u`` is affine, ``v(u) = A u + b`` with
``A = Ad(T_L1B1) J^b_PB1`` and ``b = -Ad(T_L1B0) V^b_PB0,ref`` (the caller builds both). Eq. 2::

    u_ref = argmin_u  sum_i w_i (v_ref,i - v_i(u))^2 + w_damp |u|^2
                      + w_healthy |k_p (theta_healthy - theta) - u|^2
            s.t.      theta_min <= theta + dt u <= theta_max,   -u_max <= u <= u_max

The two constraints are one box ``lo <= u <= hi``, so eq. 2 is the strictly convex QP
``min 1/2 u^T H u + f^T u`` with ``H = A^T W A + (w_damp + w_healthy) I`` and
``f = -(A^T W (v_ref - b) + w_healthy k_p (theta_healthy - theta))``, solved exactly by DAQP;
a small numpy primal active-set method (:func:`solve_box_qp`) takes over if DAQP fails.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import daqp
import numpy as np
from numpy.typing import ArrayLike, NDArray

from hom.gcf import COMPONENT_NAMES, ROLL, SEP, SLIDE, SPIN

__all__ = [
    "PlannerWeights",
    "FingerPlanner",
    "box_bounds",
    "solve_box_qp",
    "clamp_separation",
    "STATUS_OPTIMAL",
]

Array = NDArray[np.float64]

# The clip ufunc itself: np.clip's Python wrapper costs ~3 us more per call at these sizes.
try:
    from numpy._core.umath import clip as _clip
except ImportError:  # numpy < 2
    _clip = np.clip

#: DAQP's exit flag for an optimal solution; :attr:`FingerPlanner.last_status` uses DAQP's codes.
STATUS_OPTIMAL = 1

# Groups of components of V^b_L0L1 that PlannerWeights.with_zero accepts.
_GROUPS: dict[str, tuple[int, ...]] = {
    "spin": (SPIN,),
    "roll": ROLL,
    "sep": (SEP,),
    "slide": SLIDE,
    "angular": (SPIN, *ROLL),
    "linear": (SEP, *SLIDE),
    **{name: (i,) for i, name in enumerate(COMPONENT_NAMES)},
}

# A characteristic length: 1 rad/s and 30 mm/s cost alike in the default weights.
_LENGTH_SCALE = 0.03


@dataclass(frozen=True, eq=False)
class PlannerWeights:
    """Weights of eq. 2.

    Attributes:
        w: per component of ``V^b_L0L1``, in order [spin, roll_y, roll_z, sep, slide_y, slide_z].
        damp: ``w_damp``, damped-least-squares regularizer on ``|u|^2``.
        healthy: ``w_healthy``, pull toward the healthy pose.
        kp_healthy: ``k_p`` (1/s) of the healthy-pose pull.
    The paper requires ``w_healthy << w_damp << w_i``.
    """

    w: Array = field(default_factory=lambda: np.ones(6))
    damp: float = 1e-3
    healthy: float = 1e-5
    kp_healthy: float = 2.0

    def __post_init__(self) -> None:
        w = np.array(self.w, dtype=float).reshape(6)
        if np.any(w < 0.0) or self.damp < 0.0 or self.healthy < 0.0:
            raise ValueError("PlannerWeights: weights must be non-negative")
        w.setflags(write=False)
        object.__setattr__(self, "w", w)
        object.__setattr__(self, "damp", float(self.damp))
        object.__setattr__(self, "healthy", float(self.healthy))
        object.__setattr__(self, "kp_healthy", float(self.kp_healthy))

    @classmethod
    def default(cls) -> PlannerWeights:
        """The same weights for every hand: angular 1, linear ``(1 / 0.03 m)^2`` (~1.1e3).

        So 1 rad/s and 30 mm/s of tracking error cost alike; ``damp = 1e-3``,
        ``healthy = 1e-5``, ``kp_healthy = 2 /s``.
        """
        lin = 1.0 / _LENGTH_SCALE**2
        return cls(w=np.array([1.0, 1.0, 1.0, lin, lin, lin]), damp=1e-3, healthy=1e-5,
                   kp_healthy=2.0)

    def with_zero(self, *names: str) -> PlannerWeights:
        """A copy with the named components' weights set to zero.

        Names: "spin", "roll", "sep", "slide", "angular", "linear", or a single component
        ("roll_y", ...). The paper zeroes ``w_roll`` in experiment 2 and ``w_spin`` in 3.
        """
        w = self.w.copy()
        for name in names:
            if name not in _GROUPS:
                raise KeyError(f"unknown component {name!r}; known: {sorted(_GROUPS)}")
            w[list(_GROUPS[name])] = 0.0
        return replace(self, w=w)


def box_bounds(
    theta: ArrayLike, theta_min: ArrayLike, theta_max: ArrayLike, u_max: ArrayLike, dt: float
) -> tuple[Array, Array]:
    """The box ``lo <= u <= hi`` of eq. 2's joint position and velocity limits.

    ``lo = max(-u_max, (theta_min - theta)/dt)``, ``hi = min(u_max, (theta_max - theta)/dt)``.
    If a joint is so far outside its position limits that one step at ``u_max`` cannot bring
    it back (``lo > hi``), the velocity limit wins: ``lo = hi = +u_max`` below ``theta_min``,
    ``-u_max`` above ``theta_max`` (back toward the limit as fast as allowed). A joint only
    slightly outside gets a box that returns it inside within one step.
    """
    theta = np.asarray(theta, dtype=float)
    u_max = np.broadcast_to(np.asarray(u_max, dtype=float), theta.shape)
    # Clipping both position-limit bounds to [-u_max, u_max] gives exactly the box above where
    # lo <= hi, and lo = hi = +/-u_max where the joint is too far outside its limits.
    lo = np.clip((np.asarray(theta_min, dtype=float) - theta) / dt, -u_max, u_max)
    hi = np.clip((np.asarray(theta_max, dtype=float) - theta) / dt, -u_max, u_max)
    return lo, hi


def solve_box_qp(
    H: ArrayLike,
    f: ArrayLike,
    lo: ArrayLike,
    hi: ArrayLike,
    max_iter: int | None = None,
    tol: float = 1e-12,
) -> tuple[Array, int]:
    """Exact solution of ``min 1/2 x^T H x + f^T x  s.t.  lo <= x <= hi`` (primal active set).

    Nocedal & Wright, Algorithm 16.3, specialized to simple bounds: start from the clipped
    unconstrained minimizer, solve the equality-constrained problem on the free variables,
    step until a bound blocks (add it), and at a stationary point release the bound with the
    most negative multiplier. Bounds with ``lo == hi`` stay fixed. ``H`` must be symmetric
    positive definite; a singular free block is regularized by 1e-12 of its scale.

    Returns ``(x, status)``, status 1 (optimal) or -4 (iteration limit), DAQP's codes.
    """
    H = np.asarray(H, dtype=float)
    f = np.asarray(f, dtype=float)
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    n = f.shape[0]
    if n == 0:
        return np.zeros(0), STATUS_OPTIMAL
    if max_iter is None:
        max_iter = 20 * n + 20
    fixed = lo >= hi
    scale = max(1.0, float(np.max(np.abs(np.diag(H)))))

    def _solve(M: Array, rhs: Array) -> Array:
        try:
            return np.linalg.solve(M, rhs)
        except np.linalg.LinAlgError:
            return np.linalg.solve(M + 1e-12 * scale * np.eye(M.shape[0]), rhs)

    x = np.clip(_solve(H, -f), lo, hi)
    x[fixed] = lo[fixed]
    at_lo = fixed | (x <= lo)
    at_hi = ~at_lo & (x >= hi)
    for _ in range(max_iter):
        free = ~(at_lo | at_hi)
        x_eqp = x.copy()
        if free.any():
            bound = ~free
            rhs = -f[free] - H[np.ix_(free, bound)] @ x[bound]
            x_eqp[free] = _solve(H[np.ix_(free, free)], rhs)
        p = x_eqp - x
        if np.max(np.abs(p), initial=0.0) <= tol * max(1.0, float(np.max(np.abs(x), initial=0))):
            g = H @ x + f
            # Multipliers of active bounds: lam = g at a lower bound, -g at an upper bound.
            lam = np.where(at_lo, g, np.where(at_hi, -g, np.inf))
            lam[fixed] = np.inf
            j = int(np.argmin(lam))
            if not lam[j] < -tol * scale * max(1.0, float(np.max(np.abs(x), initial=0))):
                return x, STATUS_OPTIMAL
            at_lo[j] = False
            at_hi[j] = False
            continue
        alpha = 1.0
        block = -1
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(p < 0.0, (lo - x) / p, np.where(p > 0.0, (hi - x) / p, np.inf))
        ratio[~free] = np.inf
        k = int(np.argmin(ratio))
        if ratio[k] < 1.0:
            alpha = max(float(ratio[k]), 0.0)
            block = k
        x = x + alpha * p
        if block >= 0:
            if p[block] < 0.0:
                x[block] = lo[block]
                at_lo[block] = True
            else:
                x[block] = hi[block]
                at_hi[block] = True
        else:
            x = x_eqp
    return np.clip(x, lo, hi), -4


class FingerPlanner:
    """One finger's eq. 2 planner, with its joint limits, velocity limits and time step.

    Attributes:
        last_status: DAQP's exit flag of the last solve (1 = optimal), or the fallback's.
        last_solver: "daqp" or "active_set" (the numpy fallback), for the last solve.
    """

    def __init__(
        self,
        theta_min: ArrayLike,
        theta_max: ArrayLike,
        u_max: ArrayLike,
        dt: float,
        weights: PlannerWeights,
    ) -> None:
        self.theta_min = np.array(theta_min, dtype=float).reshape(-1)
        self.n = self.theta_min.shape[0]
        self.theta_max = np.array(theta_max, dtype=float).reshape(self.n)
        self.u_max = np.broadcast_to(np.asarray(u_max, dtype=float), (self.n,)).copy()
        self.dt = float(dt)
        self.weights = weights
        if np.any(self.theta_min > self.theta_max):
            raise ValueError("FingerPlanner: theta_min > theta_max")
        if np.any(self.u_max < 0.0) or not self.dt > 0.0:
            raise ValueError("FingerPlanner: u_max must be >= 0 and dt > 0")
        self.last_status: int = 0
        self.last_solver: str = ""
        # Preallocated buffers and views. numpy's per-call overhead (~0.8 us per same-shape
        # ufunc, ~2 us when broadcasting, ~1.3 us for a dot) dominates at these sizes, so the
        # QP is built from as few same-shape array ops as possible:
        #   G  = [[A, b - v_ref], [alpha I, theta - theta_h]]          (6 + n, n + 1)
        #   WG = [[W A], [beta I]],  alpha beta = c = w_damp + w_healthy, beta = w_healthy k_p
        #   G^T WG = [[H], [f^T]]  -- H and f of eq. 2 from one dot product, since
        #   H = A^T W A + alpha beta I and f = A^T W (b - v_ref) + w_healthy k_p (theta - theta_h).
        n = self.n
        self._A_empty = np.zeros((0, n))  # DAQP: no general constraints, n simple bounds
        self._sense = np.zeros(n, dtype=np.int32)
        self._G = np.zeros((6 + n, n + 1))
        self._G_A = self._G[:6, :n]
        self._G_r = self._G[:6, n]
        self._G_h = self._G[6:, n]
        self._GT = self._G.T
        self._WG = np.zeros((6 + n, n))
        self._WG_A = self._WG[:6]
        self._M = np.zeros((n + 1, n))
        self._H = self._M[:n]
        self._f = self._M[n]
        # Box: rows [lo; hi] = clip(([theta_min; theta_max] - theta) / dt, -u_max, u_max).
        self._box = np.zeros((2, n))
        self._lo = self._box[0]
        self._hi = self._box[1]
        self._theta2 = np.zeros((2, n))
        self._lim2 = np.stack((self.theta_min, self.theta_max))
        self._inv_dt2 = np.full((2, n), 1.0 / self.dt)
        self._u_max2 = np.stack((self.u_max, self.u_max))
        self._neg_u_max2 = -self._u_max2
        self._cached_weights: PlannerWeights | None = None
        self._W6 = np.zeros((6, n))
        self._use_healthy = False

    def _weights_data(self, wt: PlannerWeights) -> None:
        """Cache the per-weights data (keyed on the weights object: create weights once)."""
        if wt is self._cached_weights:
            return
        n = self.n
        c = wt.damp + wt.healthy
        beta = wt.healthy * wt.kp_healthy
        self._use_healthy = beta != 0.0
        if not self._use_healthy:
            beta = c
            self._G_h[:] = 0.0
        alpha = c / beta if beta != 0.0 else 0.0
        self._W6 = np.repeat(wt.w[:, None], n, axis=1)
        self._G[6:, :n] = alpha * np.eye(n)
        self._WG[6:] = beta * np.eye(n)
        self._cached_weights = wt

    def _build(
        self,
        A: ArrayLike,
        b: ArrayLike,
        v_ref: ArrayLike,
        theta: ArrayLike,
        theta_healthy: ArrayLike,
        weights: PlannerWeights | None,
    ) -> None:
        """Eq. 2's QP into the internal buffers ``_H``, ``_f``, ``_lo``, ``_hi``."""
        self._weights_data(self.weights if weights is None else weights)
        self._G_A[...] = A
        np.subtract(b, v_ref, out=self._G_r)
        if self._use_healthy:
            np.subtract(theta, theta_healthy, out=self._G_h)
        np.multiply(self._G_A, self._W6, out=self._WG_A)
        np.dot(self._GT, self._WG, out=self._M)
        # box_bounds, branch-free: clipping both position bounds to [-u_max, u_max] is the same
        # box, and gives lo = hi = +/-u_max where a joint is too far outside its limits.
        box = self._box
        self._theta2[...] = theta
        np.subtract(self._lim2, self._theta2, out=box)
        np.multiply(box, self._inv_dt2, out=box)
        _clip(box, self._neg_u_max2, self._u_max2, out=box)

    def qp(
        self,
        A: ArrayLike,
        b: ArrayLike,
        v_ref: ArrayLike,
        theta: ArrayLike,
        theta_healthy: ArrayLike,
        weights: PlannerWeights | None = None,
    ) -> tuple[Array, Array, Array, Array]:
        """``(H, f, lo, hi)`` of eq. 2 as ``min 1/2 u^T H u + f^T u, lo <= u <= hi`` (copies).

        ``H = A^T W A + (w_damp + w_healthy) I``,
        ``f = A^T W (b - v_ref) - w_healthy k_p (theta_healthy - theta)``, the box of
        :func:`box_bounds`.
        """
        self._build(A, b, v_ref, theta, theta_healthy, weights)
        return self._H.copy(), self._f.copy(), self._lo.copy(), self._hi.copy()

    def solve(
        self,
        A: ArrayLike,
        b: ArrayLike,
        v_ref: ArrayLike,
        theta: ArrayLike,
        theta_healthy: ArrayLike,
        weights: PlannerWeights | None = None,
    ) -> Array:
        """Reference joint velocities ``u_ref`` of eq. 2 (exact box-QP solution, length n).

        Args:
            A: (6, n), ``Ad(T_L1B1) J^b_PB1``.
            b: (6,), ``-Ad(T_L1B0) V^b_PB0,ref``.
            v_ref: (6,), reference ``V^b_L0L1`` [spin, roll(2), sep, slide(2)].
            theta: (n,) current joint positions; theta_healthy: (n,) the healthy pose.
            weights: overrides the planner's weights for this call. The planner caches data
                per weights object: create weights once and reuse them (a new object per call
                costs ~20 us).
        Returns a new array; ``last_status`` and ``last_solver`` tell how it was found.
        """
        self._build(A, b, v_ref, theta, theta_healthy, weights)
        lo, hi = self._lo, self._hi
        x, _, exitflag, _ = daqp.solve(self._H, self._f, self._A_empty, hi, lo, self._sense)
        if exitflag >= STATUS_OPTIMAL:
            self.last_status = exitflag
            self.last_solver = "daqp"
            # DAQP meets inactive bounds to its primal tolerance (1e-6); make them exact.
            _clip(x, lo, hi, out=x)
            return x
        x, status = solve_box_qp(self._H, self._f, lo, hi)
        self.last_status = status
        self.last_solver = "active_set"
        return x


def clamp_separation(v_ref: ArrayLike, signed_distance: float, threshold: float) -> Array:
    """Anti-windup clamp (paper, after eq. 2): no approach command within ``threshold``.

    If ``signed_distance < threshold`` and ``v_ref[SEP] > 0`` (approaching), returns a copy
    with ``v_ref[SEP] = 0``; otherwise a copy of ``v_ref``.
    """
    out = np.array(v_ref, dtype=float).reshape(6)
    if signed_distance < threshold and out[SEP] > 0.0:
        out[SEP] = 0.0
    return out
