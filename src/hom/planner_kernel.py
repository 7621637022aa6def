"""Compiled (numba) kernels of the eq. 2 planner: build the box QP and solve it exactly.

:mod:`hom.planner` holds the model and the API; this module holds only the arithmetic, so
that one solve is one compiled call instead of a dozen numpy calls (numpy's per-call overhead
dominated at n <= 6 joints). Eq. 2 is the strictly convex box QP::

    min_u 1/2 u^T H u + f^T u,   lo <= u <= hi
    H  = A^T W A + (w_damp + w_healthy) I
    f  = A^T W (b - v_ref) + w_healthy k_p (theta - theta_healthy)
    lo = clip((theta_min - theta) / dt, -u_max, u_max),  hi likewise with theta_max

solved by a primal active-set method (Nocedal & Wright, Algorithm 16.3, for simple bounds):
each step solves the equality-constrained QP on the free variables by Cholesky, so the
returned point is the exact minimizer on its final active set (rounding only).

Compiled once per machine and version of this file (~8 s; loading the cached kernels ~1 s):
numba's cache goes to the user cache dir (``hom.cache``), never next to the source:
:mod:`hom.jit` sets ``NUMBA_CACHE_DIR`` to ``<hom cache>/numba`` unless the user set it.
Importing this module loads (or compiles) the kernels for writable C-contiguous float64 arrays
only, so a call never compiles; other inputs raise ``TypeError`` and are
converted by the caller (:class:`hom.planner.FingerPlanner`).
"""

from __future__ import annotations

import numpy as np

from hom.jit import njit, numba  # sets numba's cache dir (the user cache) before decorating

__all__ = ["build_qp", "box_qp", "solve_eq2", "planner_data", "STATUS_OPTIMAL",
           "STATUS_MAX_ITER", "STATUS_NONCONVEX", "STATUS_BAD_SHAPE"]

#: Exit codes, DAQP's where they overlap (optimal, iteration limit, H not positive definite),
#: and a shape mismatch.
STATUS_OPTIMAL = 1
STATUS_MAX_ITER = -4
STATUS_NONCONVEX = -5
STATUS_BAD_SHAPE = -100

# Layout of a planner's constants ``data`` (one array: each array argument of a compiled call
# costs ~0.1 us to dispatch): [w (6), w_damp + w_healthy, w_healthy k_p, dt,
# theta_min (n), theta_max (n), u_max (n)].
_C, _BETA, _DT, _HEAD = 6, 7, 8, 9

_F2 = numba.float64[:, ::1]
_F1 = numba.float64[::1]


def planner_data(w: np.ndarray, damp: float, healthy: float, kp_healthy: float, dt: float,
                 theta_min: np.ndarray, theta_max: np.ndarray, u_max: np.ndarray) -> np.ndarray:
    """The constants of one finger's eq. 2 in the kernels' layout (length 9 + 3 n)."""
    head = [*np.asarray(w, dtype=float).reshape(6), damp + healthy, healthy * kp_healthy, dt]
    return np.ascontiguousarray(np.concatenate((head, theta_min, theta_max, u_max)),
                                dtype=np.float64)


@njit(cache=True, error_model="numpy")
def _n_of(data):
    return (data.shape[0] - _HEAD) // 3


@njit(cache=True, error_model="numpy")
def _shapes_ok(A, b, v_ref, theta, theta_h, data):
    n = _n_of(data)
    return (data.shape[0] == _HEAD + 3 * n and A.shape[0] == 6 and A.shape[1] == n
            and b.shape[0] == 6 and v_ref.shape[0] == 6 and theta.shape[0] == n
            and theta_h.shape[0] == n)


@njit(cache=True, error_model="numpy")
def _build(A, b, v_ref, theta, theta_h, data, H, f, lo, hi):
    """Eq. 2's H, f, lo, hi into the given arrays (shapes checked by the callers)."""
    n = _n_of(data)
    c = data[_C]
    beta = data[_BETA]
    dt = data[_DT]
    r0 = data[0] * (b[0] - v_ref[0])
    r1 = data[1] * (b[1] - v_ref[1])
    r2 = data[2] * (b[2] - v_ref[2])
    r3 = data[3] * (b[3] - v_ref[3])
    r4 = data[4] * (b[4] - v_ref[4])
    r5 = data[5] * (b[5] - v_ref[5])
    for i in range(n):
        s = (A[0, i] * r0 + A[1, i] * r1 + A[2, i] * r2 + A[3, i] * r3 + A[4, i] * r4
             + A[5, i] * r5)
        if beta != 0.0:  # (theta_healthy is not read without a healthy pull)
            s += beta * (theta[i] - theta_h[i])
        f[i] = s
        for j in range(i + 1):
            h = 0.0
            for k in range(6):
                h += data[k] * A[k, i] * A[k, j]
            H[i, j] = h
            H[j, i] = h
        H[i, i] += c
        # box_bounds: clip both position bounds to [-u_max, u_max] (lo = hi = +/-u_max for a
        # joint too far outside its limits to return in one step).
        um = data[_HEAD + 2 * n + i]
        lo[i] = min(max((data[_HEAD + i] - theta[i]) / dt, -um), um)
        hi[i] = min(max((data[_HEAD + n + i] - theta[i]) / dt, -um), um)


@njit((_F2, _F1, _F1, _F1, _F1, _F1), cache=True, error_model="numpy")
def build_qp(A, b, v_ref, theta, theta_h, data):
    """``(H, f, lo, hi, ok)`` of eq. 2 (``ok`` False: the shapes do not match ``data``)."""
    n = _n_of(data)
    H = np.zeros((n, n))
    f = np.zeros(n)
    lo = np.zeros(n)
    hi = np.zeros(n)
    ok = _shapes_ok(A, b, v_ref, theta, theta_h, data)
    if ok:
        _build(A, b, v_ref, theta, theta_h, data, H, f, lo, hi)
    return H, f, lo, hi, ok


@njit(cache=True, error_model="numpy")
def _cholesky(M, m, reg, tiny):
    """In-place lower Cholesky of ``M[:m, :m] + reg I``; False if a pivot is <= ``tiny``."""
    for j in range(m):
        d = M[j, j] + reg
        for k in range(j):
            d -= M[j, k] * M[j, k]
        if not d > tiny:
            return False
        d = np.sqrt(d)
        M[j, j] = d
        for i in range(j + 1, m):
            s = M[i, j]
            for k in range(j):
                s -= M[i, k] * M[j, k]
            M[i, j] = s / d
    return True


@njit(cache=True, error_model="numpy")
def _solve_free(H, f, x, state, idx, m, L, y, scale):
    """Minimize over the ``m`` free variables ``idx[:m]``, the others fixed at ``x``: into y.

    ``H_FF y = -f_F - H_FB x_B`` by Cholesky; a (numerically) singular block is regularized
    by 1e-12, then 1e-9, of the largest diagonal entry of H. False if that fails too (H not
    positive semidefinite, or not finite).
    """
    n = f.shape[0]
    for a in range(m):
        i = idx[a]
        s = -f[i]
        for j in range(n):
            if state[j] != 0:
                s -= H[i, j] * x[j]
        y[a] = s
    reg = 0.0
    ok = False
    for _ in range(3):
        for a in range(m):
            for c in range(a + 1):
                L[a, c] = H[idx[a], idx[c]]
        ok = _cholesky(L, m, reg, 1e-14 * scale)
        if ok:
            break
        reg = 1e-12 * scale if reg == 0.0 else reg * 1e3
    if not ok:
        return False
    for a in range(m):  # L z = y
        s = y[a]
        for c in range(a):
            s -= L[a, c] * y[c]
        y[a] = s / L[a, a]
    for a in range(m - 1, -1, -1):  # L^T y = z
        s = y[a]
        for c in range(a + 1, m):
            s -= L[c, a] * y[c]
        y[a] = s / L[a, a]
    return True


@njit(cache=True, error_model="numpy")
def _box_qp(H, f, lo, hi, x, max_iter, tol, L, y, state, idx):
    """Primal active set for ``min 1/2 x^T H x + f^T x, lo <= x <= hi``; x is the output.

    Start: the minimizer with only the fixed (``lo >= hi``) bounds, clipped to the box; the
    clipped variables form the working set. Then N&W Algorithm 16.3: solve on the free
    variables; step until a bound blocks (add it); at the step's end release the bound with
    the most negative multiplier, or stop when none is below ``-tol * (|H| |x| + |f|)``.
    Returns the number of iterations (>= 0), -1 at the iteration limit, -2 if H is not
    positive (semi)definite or not finite. Workspace:
    ``L`` (n, n), ``y`` (n,), ``state`` and ``idx`` (n,) int64.
    """
    n = f.shape[0]
    scale = 0.0
    fmax = 0.0
    for i in range(n):
        scale = max(scale, abs(H[i, i]))
        fmax = max(fmax, abs(f[i]))
        state[i] = 0  # 0 free, -1 at lo, +1 at hi, 2 fixed (lo >= hi)
        if lo[i] >= hi[i]:
            state[i] = 2
            x[i] = lo[i]
    # Iteration 0 is the start: the minimizer over the non-fixed variables, clipped.
    for it in range(max_iter + 1):
        m = 0
        for i in range(n):
            if state[i] == 0:
                idx[m] = i
                m += 1
        if m > 0:
            if not _solve_free(H, f, x, state, idx, m, L, y, scale):
                return -2
            if it == 0:
                clipped = False
                for a in range(m):
                    i = idx[a]
                    if y[a] <= lo[i]:
                        x[i] = lo[i]
                        state[i] = -1
                        clipped = True
                    elif y[a] >= hi[i]:
                        x[i] = hi[i]
                        state[i] = 1
                        clipped = True
                    else:
                        x[i] = y[a]
                if not clipped:  # inside the box: optimal (no multipliers to check)
                    return 1
                continue
            alpha = 1.0
            block = -1
            side = 0
            for a in range(m):
                i = idx[a]
                p = y[a] - x[i]
                if p < 0.0:
                    r = (lo[i] - x[i]) / p
                elif p > 0.0:
                    r = (hi[i] - x[i]) / p
                else:
                    continue
                if r < alpha:
                    alpha = max(r, 0.0)
                    block = a
                    side = -1 if p < 0.0 else 1
            if block >= 0:
                for a in range(m):
                    i = idx[a]
                    x[i] += alpha * (y[a] - x[i])
                i = idx[block]
                x[i] = lo[i] if side < 0 else hi[i]
                state[i] = side
                for a in range(m):  # rounding must not leave the box
                    i = idx[a]
                    x[i] = min(max(x[i], lo[i]), hi[i])
                continue
            for a in range(m):
                x[idx[a]] = y[a]
        # stationary on the working set: the multipliers of its bounds
        xmax = 0.0
        for i in range(n):
            xmax = max(xmax, abs(x[i]))
        thresh = tol * (scale * xmax + fmax)
        worst = -thresh
        j = -1
        for i in range(n):
            if state[i] == -1 or state[i] == 1:
                g = f[i]
                for k in range(n):
                    g += H[i, k] * x[k]
                lam = g if state[i] == -1 else -g
                if lam < worst:
                    worst = lam
                    j = i
        if j < 0:
            return it
        state[j] = 0
    return -1


@njit(cache=True, error_model="numpy")
def _status(it):
    if it >= 0:
        return STATUS_OPTIMAL
    return STATUS_MAX_ITER if it == -1 else STATUS_NONCONVEX


@njit((_F2, _F1, _F1, _F1, numba.int64, numba.float64), cache=True, error_model="numpy")
def box_qp(H, f, lo, hi, max_iter, tol):
    """``(x, status)`` of ``min 1/2 x^T H x + f^T x, lo <= x <= hi`` (see :func:`_box_qp`)."""
    n = f.shape[0]
    x = np.zeros(n)
    if H.shape[0] != n or H.shape[1] != n or lo.shape[0] != n or hi.shape[0] != n:
        return x, STATUS_BAD_SHAPE
    it = _box_qp(H, f, lo, hi, x, max_iter, tol, np.empty((n, n)), np.empty(n),
                 np.empty(n, np.int64), np.empty(n, np.int64))
    return x, _status(it)


@njit((_F2, _F1, _F1, _F1, _F1, _F1, _F1), cache=True, error_model="numpy")
def solve_eq2(A, b, v_ref, theta, theta_h, data, u):
    """Eq. 2's exact solution for one finger into ``u`` (n,), in one compiled call.

    ``data`` from :func:`planner_data`. Returns the status: 1 (optimal), -4 (iteration limit)
    or -5 (H not positive semidefinite, or not finite): the caller falls back to another
    solver; -100: the shapes do not match ``data``.
    """
    n = _n_of(data)
    if u.shape[0] != n or not _shapes_ok(A, b, v_ref, theta, theta_h, data):
        return STATUS_BAD_SHAPE
    # one allocation for the workspace: H, L (n, n); f, lo, hi, y (n,)
    work = np.empty(2 * n * n + 4 * n)
    H = work[:n * n].reshape((n, n))
    L = work[n * n:2 * n * n].reshape((n, n))
    f = work[2 * n * n:2 * n * n + n]
    lo = work[2 * n * n + n:2 * n * n + 2 * n]
    hi = work[2 * n * n + 2 * n:2 * n * n + 3 * n]
    y = work[2 * n * n + 3 * n:]
    iwork = np.empty(2 * n, np.int64)
    _build(A, b, v_ref, theta, theta_h, data, H, f, lo, hi)
    return _status(_box_qp(H, f, lo, hi, u, 20 * n + 20, 1e-12, L, y, iwork[:n], iwork[n:]))
