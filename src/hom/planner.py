"""Per-finger motion planner (paper eq. 2): bounded least squares of relative contact velocities.

With the finger body's Jacobian ``V^b_PB1 = J^b_PB1 u`` substituted into eq. 1, the relative
contact twist predicted for joint velocities ``u`` is affine, ``v(u) = A u + b`` with
``A = Ad(T_L1B1) J^b_PB1`` and ``b = -Ad(T_L1B0) V^b_PB0,ref`` (the caller builds both). Eq. 2::

    u_ref = argmin_u  sum_i w_i (v_ref,i - v_i(u))^2 + w_damp |u|^2
                      + w_healthy |k_p (theta_healthy - theta) - u|^2
            s.t.      theta_min <= theta + dt u <= theta_max,   -u_max <= u <= u_max

The two constraints are one box ``lo <= u <= hi``, so eq. 2 is the strictly convex QP
``min 1/2 u^T H u + f^T u`` with ``H = A^T W A + (w_damp + w_healthy) I`` and
``f = -(A^T W (v_ref - b) + w_healthy k_p (theta_healthy - theta))``, solved exactly by a
compiled primal active-set method (:mod:`hom.planner_kernel`, numba): building and solving the
QP is one compiled call of ~2-3 us. DAQP takes over if the active set fails (iteration limit).
The kernels are compiled (or loaded from the user cache) when the first planner is made.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from types import ModuleType

import daqp
import numpy as np
from numpy.typing import ArrayLike, NDArray

from hom.errors import HomError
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

#: The exit flag of an optimal solution; :attr:`FingerPlanner.last_status` uses DAQP's codes.
STATUS_OPTIMAL = 1
_STATUS_BAD_SHAPE = -100  # hom.planner_kernel.STATUS_BAD_SHAPE

_kernel_module: ModuleType | None = None


def _kernels() -> ModuleType:
    """:mod:`hom.planner_kernel`, imported on first use (numba's import and the kernels' load
    from the cache take ~1 s; compiling them on a machine's first use ~8 s)."""
    global _kernel_module
    if _kernel_module is None:
        from hom import planner_kernel

        _kernel_module = planner_kernel
    return _kernel_module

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

    Nocedal & Wright, Algorithm 16.3, specialized to simple bounds (compiled, see
    :func:`hom.planner_kernel._box_qp`): start from the clipped unconstrained minimizer, solve
    the equality-constrained problem on the free variables by Cholesky, step until a bound
    blocks (add it), and at a stationary point release the bound with the most negative
    multiplier (below ``-tol * (max|H_ii| max|x| + max|f|)``). Bounds with ``lo >= hi`` stay
    fixed at ``lo``; infinite bounds are allowed. ``H`` must be symmetric positive
    (semi)definite; a singular free block is regularized by 1e-12 of its scale.

    Returns ``(x, status)``, status 1 (optimal), -4 (iteration limit, default ``20 n + 20``)
    or -5 (H not positive semidefinite or not finite), DAQP's codes.
    """
    H = np.array(H, dtype=np.float64, order="C", ndmin=2)
    f, lo, hi = (np.array(a, dtype=np.float64).reshape(-1) for a in (f, lo, hi))
    n = f.shape[0]
    if H.shape != (n, n) or lo.shape != (n,) or hi.shape != (n,):
        raise HomError(f"solve_box_qp: H must be (n, n) and f, lo, hi (n,); got H {H.shape}, "
                       f"f {f.shape}, lo {lo.shape}, hi {hi.shape}")
    if n == 0:
        return np.zeros(0), STATUS_OPTIMAL
    if max_iter is None:
        max_iter = 20 * n + 20
    x, status = _kernels().box_qp(H, f, lo, hi, int(max_iter), float(tol))
    return x, int(status)


class FingerPlanner:
    """One finger's eq. 2 planner, with its joint limits, velocity limits and time step.

    Attributes:
        last_status: exit flag of the last solve (1 = optimal), DAQP's codes.
        last_solver: "active_set" (the compiled kernel) or "daqp" (its fallback), for the
            last solve.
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
        kernels = _kernels()
        self._solve_eq2 = kernels.solve_eq2
        self._build_qp = kernels.build_qp
        # The kernels' constants per weights object: the construction's, and the last other.
        self._own_weights = weights
        self._own_data = self._make_data(weights)
        self._other_weights: PlannerWeights | None = None
        self._other_data = self._own_data

    def _make_data(self, wt: PlannerWeights) -> Array:
        return _kernels().planner_data(wt.w, wt.damp, wt.healthy, wt.kp_healthy, self.dt,
                                       self.theta_min, self.theta_max, self.u_max)

    def _data(self, weights: PlannerWeights | None) -> Array:
        """The kernels' constants for these weights (cached per object: create weights once)."""
        wt = self.weights if weights is None else weights
        if wt is self._own_weights:
            return self._own_data
        if wt is not self._other_weights:
            self._other_data = self._make_data(wt)
            self._other_weights = wt
        return self._other_data

    def kernel_data(self, weights: PlannerWeights | None = None) -> Array:
        """The compiled kernels' constants of this finger's eq. 2 for these weights.

        In :func:`hom.planner_kernel.planner_data`'s layout, for compiled callers that solve
        eq. 2 inside their own kernel (:func:`hom.planner_kernel.solve_eq2` is callable from
        numba code); such solves do not set :attr:`last_status` and :attr:`last_solver`, and
        a status other than 1 is the caller's to handle (e.g. by :meth:`solve`, which falls
        back to DAQP). Cached per weights object, like :meth:`solve`'s.
        """
        return self._data(weights)

    def _arrays(
        self, A: ArrayLike, b: ArrayLike, v_ref: ArrayLike, theta: ArrayLike,
        theta_healthy: ArrayLike
    ) -> tuple[Array, Array, Array, Array, Array]:
        """The arguments as new C-contiguous float64 arrays, shapes checked (the slow path:
        the kernels take such arrays directly and raise TypeError on anything else)."""
        A = np.array(A, dtype=np.float64, order="C")
        vecs = [np.array(x, dtype=np.float64).reshape(-1)
                for x in (b, v_ref, theta, theta_healthy)]
        self._check_shapes(A, *vecs)
        return (A, *vecs)  # type: ignore[return-value]

    def _check_shapes(self, A: Array, b: Array, v_ref: Array, theta: Array,
                      theta_healthy: Array) -> None:
        n = self.n
        got = (np.shape(A), np.shape(b), np.shape(v_ref), np.shape(theta),
               np.shape(theta_healthy))
        if got != ((6, n), (6,), (6,), (n,), (n,)):
            raise HomError(f"FingerPlanner (n = {n} joints): A must be (6, {n}), b and v_ref "
                           f"(6,), theta and theta_healthy ({n},); got shapes {got}")

    def _build(
        self,
        A: ArrayLike,
        b: ArrayLike,
        v_ref: ArrayLike,
        theta: ArrayLike,
        theta_healthy: ArrayLike,
        weights: PlannerWeights | None,
    ) -> tuple[Array, Array, Array, Array]:
        """Eq. 2's ``(H, f, lo, hi)``, new arrays, by the compiled builder."""
        data = self._data(weights)
        try:
            H, f, lo, hi, ok = self._build_qp(A, b, v_ref, theta, theta_healthy, data)
        except TypeError:
            H, f, lo, hi, ok = self._build_qp(*self._arrays(A, b, v_ref, theta, theta_healthy),
                                              data)
        if not ok:
            self._check_shapes(A, b, v_ref, theta, theta_healthy)  # type: ignore[arg-type]
        return H, f, lo, hi

    def qp(
        self,
        A: ArrayLike,
        b: ArrayLike,
        v_ref: ArrayLike,
        theta: ArrayLike,
        theta_healthy: ArrayLike,
        weights: PlannerWeights | None = None,
    ) -> tuple[Array, Array, Array, Array]:
        """``(H, f, lo, hi)`` of eq. 2 as ``min 1/2 u^T H u + f^T u, lo <= u <= hi`` (new arrays).

        ``H = A^T W A + (w_damp + w_healthy) I``,
        ``f = A^T W (b - v_ref) - w_healthy k_p (theta_healthy - theta)``, the box of
        :func:`box_bounds`.
        """
        return self._build(A, b, v_ref, theta, theta_healthy, weights)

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
                costs ~10 us).
        C-contiguous writable float64 arrays go straight to the compiled kernel (~3 us); other
        array-likes are converted first (~5 us more). Wrong shapes raise HomError.
        Returns a new array; ``last_status`` and ``last_solver`` tell how it was found.
        """
        # (the common case inline: this runs per finger every control period)
        wt = self.weights if weights is None else weights
        data = self._own_data if wt is self._own_weights else self._data(wt)
        u = np.empty(self.n)
        try:
            status = self._solve_eq2(A, b, v_ref, theta, theta_healthy, data, u)
        except TypeError:
            A, b, v_ref, theta, theta_healthy = self._arrays(A, b, v_ref, theta, theta_healthy)
            status = self._solve_eq2(A, b, v_ref, theta, theta_healthy, data, u)
        if status == STATUS_OPTIMAL:
            self.last_status = STATUS_OPTIMAL
            self.last_solver = "active_set"
            return u
        if status == _STATUS_BAD_SHAPE:
            self._check_shapes(A, b, v_ref, theta, theta_healthy)  # type: ignore[arg-type]
        return self._fallback(u, status, A, b, v_ref, theta, theta_healthy, weights)

    def _fallback(
        self, u: Array, status: int, A: ArrayLike, b: ArrayLike, v_ref: ArrayLike,
        theta: ArrayLike, theta_healthy: ArrayLike, weights: PlannerWeights | None
    ) -> Array:
        """DAQP on the same QP, when the active set did not finish (iteration limit)."""
        H, f, lo, hi = self._build(A, b, v_ref, theta, theta_healthy, weights)
        x, _, exitflag, _ = daqp.solve(H, f, np.zeros((0, self.n)), hi, lo,
                                       np.zeros(self.n, dtype=np.int32))
        if exitflag >= STATUS_OPTIMAL:
            self.last_status = int(exitflag)
            self.last_solver = "daqp"
            # DAQP meets inactive bounds to its primal tolerance (1e-6); make them exact.
            return np.clip(x, lo, hi)
        self.last_status = int(status)
        self.last_solver = "active_set"
        return np.clip(u, lo, hi)


def clamp_separation(v_ref: ArrayLike, signed_distance: float, threshold: float) -> Array:
    """Anti-windup clamp (paper, after eq. 2): no approach command within ``threshold``.

    If ``signed_distance < threshold`` and ``v_ref[SEP] > 0`` (approaching), returns a copy
    with ``v_ref[SEP] = 0``; otherwise a copy of ``v_ref``.
    """
    out = np.array(v_ref, dtype=float).reshape(6)
    if signed_distance < threshold and out[SEP] > 0.0:
        out[SEP] = 0.0
    return out
