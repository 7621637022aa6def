"""Signed distance and witness points between two convex shapes, compiled (GJK + EPA).

The controller's witness pairs (Methods B: "the points on each body's surface closest to
the other body") were Drake's ``ComputeSignedDistancePairClosestPoints``, one binding call
a pair, 15-40 us each in penetration, and for a curved shape (a capsule, a cylinder) off the
exact distance by up to tens of um (``benchmarks/bench_distance.py``). This module computes
the same quantity for the shapes a hand and its objects are made of, exactly (to ~1e-9 m),
in one compiled call a pair:

* a shape is a *core* swept by a ball of radius ``r``: a polytope's vertices (a point for
  a sphere, a segment for a capsule, the eight corners of a box, a convex mesh's hull) or a
  cylinder (radius ``R``, half-length ``h`` along its z axis), with its exact support
  function (the cylinder is not tessellated);
* the signed distance of two swept shapes is that of their cores less ``r_A + r_B``
  (exact for convex sets: the Minkowski difference of the shapes is the cores' swept by a
  ball of ``r_A + r_B``), with the witness points moved along the normal;
* the cores' distance is GJK's (closest point of the Minkowski difference ``A - B`` to the
  origin, Johnson-style reduction of the simplex) when they are apart, EPA's (the face of
  the expanding polytope closest to the origin) when they overlap.

Conventions are Drake's ``SignedDistancePair``: ``p_A - p_B = d * nhat_BA`` with ``d`` the
signed distance (negative in penetration) and ``nhat_BA`` the direction in which moving A
increases the distance. A case the kernel cannot settle (two flat cores overlapping, a
degenerate polytope, no convergence) returns ``STATUS_FAILED`` and the caller asks Drake.

:func:`signed_distance` has a signature, so importing this module loads (or, once per
machine and version of this file, compiles) it, and a call never compiles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hom.jit import njit, numba

__all__ = ["ConvexShape", "signed_distance", "KIND_POLYTOPE", "KIND_CYLINDER",
           "STATUS_OK", "STATUS_FAILED", "shape_from_drake"]

KIND_POLYTOPE = 0  # the core is the hull of V (a point, a segment, a box, a mesh's hull)
KIND_CYLINDER = 1  # the core is a solid cylinder, radius R, half-length h, axis z

STATUS_FAILED = 0
STATUS_OK = 1

_GJK_ITERS = 128
# GJK stops when its bounds on the distance, ||v|| and the best v.w / ||v||, are within
# max(_GJK_REL ||v||, _GJK_ABS) of each other (a curved core converges only linearly), or
# when ||v|| stops decreasing with them within _GJK_CAP.
_GJK_REL = 1e-10
_GJK_ABS = 1e-11  # (m)
_GJK_CAP = 1e-8  # (m) without progress or at the cap, bounds this close are a result
_TOUCH = 1e-24  # (m^2) ||v||^2 below this: the cores touch or overlap
_EPA_TOL = 1e-9  # (m) EPA stops when the support gains less than this over the face
_MAXV = 160
_MAXF = 2 * _MAXV
_MAXE = 3 * _MAXF


@dataclass(frozen=True)
class ConvexShape:
    """A convex shape as a core swept by a ball (see the module docstring), in its own frame."""

    kind: int
    V: np.ndarray  # (n, 3) the polytope core's vertices (KIND_POLYTOPE); unused otherwise
    R: float = 0.0  # cylinder radius (KIND_CYLINDER)
    h: float = 0.0  # cylinder half-length (KIND_CYLINDER)
    r: float = 0.0  # the sweeping ball's radius

    @property
    def params(self) -> np.ndarray:
        return np.array([self.R, self.h, self.r])

    @property
    def curved(self) -> bool:
        """A cylinder, or a core swept by a ball (a sphere, a capsule)."""
        return self.kind == KIND_CYLINDER or self.r > 0.0


def shape_from_drake(shape) -> ConvexShape | None:
    """The :class:`ConvexShape` of a Drake shape as Drake's distance queries see it (a
    ``Convex`` or ``Mesh`` by its convex hull), or None for a shape it does not model (an
    ellipsoid, a half space)."""
    from pydrake.geometry import Box, Capsule, Convex, Cylinder, Mesh, Sphere

    point = np.zeros((1, 3))
    if isinstance(shape, Sphere):
        return ConvexShape(KIND_POLYTOPE, point, r=float(shape.radius()))
    if isinstance(shape, Capsule):
        h = 0.5 * float(shape.length())
        return ConvexShape(KIND_POLYTOPE, np.array([[0.0, 0.0, -h], [0.0, 0.0, h]]),
                           r=float(shape.radius()))
    if isinstance(shape, Cylinder):
        return ConvexShape(KIND_CYLINDER, point, R=float(shape.radius()),
                           h=0.5 * float(shape.length()))
    if isinstance(shape, Box):
        s = 0.5 * np.asarray(shape.size(), float)
        V = np.array([[x, y, z] for x in (-s[0], s[0]) for y in (-s[1], s[1])
                      for z in (-s[2], s[2])])
        return ConvexShape(KIND_POLYTOPE, V)
    if isinstance(shape, Convex | Mesh):
        hull = shape.GetConvexHull()
        V = np.array([hull.vertex(i) for i in range(hull.num_vertices())], dtype=float)
        return ConvexShape(KIND_POLYTOPE, np.ascontiguousarray(V))
    return None


# ----------------------------------------------------------------------------- support
@njit(cache=True, error_model="numpy")
def _support(kind, V, R, h, Rm, t, d, sgn, out) -> None:
    """The core's point farthest along the world direction ``sgn * d``, into ``out``;
    ``Rm``, ``t``: the shape frame's rotation and origin in the world."""
    e0 = sgn * (Rm[0, 0] * d[0] + Rm[1, 0] * d[1] + Rm[2, 0] * d[2])  # in the shape frame
    e1 = sgn * (Rm[0, 1] * d[0] + Rm[1, 1] * d[1] + Rm[2, 1] * d[2])
    e2 = sgn * (Rm[0, 2] * d[0] + Rm[1, 2] * d[1] + Rm[2, 2] * d[2])
    if kind == KIND_CYLINDER:
        rho = math.sqrt(e0 * e0 + e1 * e1)
        if rho > 1e-300:
            s0, s1 = R * e0 / rho, R * e1 / rho
        else:
            s0, s1 = 0.0, 0.0
        s2 = h if e2 >= 0.0 else -h
    else:
        best = -np.inf
        ib = 0
        for i in range(V.shape[0]):
            p = V[i, 0] * e0 + V[i, 1] * e1 + V[i, 2] * e2
            if p > best:
                best = p
                ib = i
        s0, s1, s2 = V[ib, 0], V[ib, 1], V[ib, 2]
    for i in range(3):
        out[i] = Rm[i, 0] * s0 + Rm[i, 1] * s1 + Rm[i, 2] * s2 + t[i]


@njit(cache=True, error_model="numpy")
def _minkowski(kA, VA, RA, hA, RmA, tA, kB, VB, RB, hB, RmB, tB, d, a, b, w) -> None:
    """``w = s_A(d) - s_B(-d)``, the support of ``A - B`` along ``d``, with its parts."""
    _support(kA, VA, RA, hA, RmA, tA, d, 1.0, a)
    _support(kB, VB, RB, hB, RmB, tB, d, -1.0, b)
    for i in range(3):
        w[i] = a[i] - b[i]


# ----------------------------------------------------------------------------- GJK
@njit(cache=True, error_model="numpy")
def _dot(x, y) -> float:
    return x[0] * y[0] + x[1] * y[1] + x[2] * y[2]


@njit(cache=True, error_model="numpy")
def _keep(W, A, B, idx, m, T) -> None:
    """Keep the simplex vertices ``idx[:m]`` (in that order) at the front; ``T`` (12, 3) is
    scratch."""
    for k in range(m):
        for i in range(3):
            T[k, i] = W[idx[k], i]
            T[4 + k, i] = A[idx[k], i]
            T[8 + k, i] = B[idx[k], i]
    for k in range(m):
        for i in range(3):
            W[k, i] = T[k, i]
            A[k, i] = T[4 + k, i]
            B[k, i] = T[8 + k, i]


@njit(cache=True, error_model="numpy")
def _closest_segment(W, i0, i1, lam, idx) -> int:
    """Closest point to the origin of the segment ``W[i0] W[i1]``: the vertices it needs
    (into ``idx``) and their weights (``lam``); returns how many."""
    e0 = W[i1, 0] - W[i0, 0]
    e1 = W[i1, 1] - W[i0, 1]
    e2 = W[i1, 2] - W[i0, 2]
    ee = e0 * e0 + e1 * e1 + e2 * e2
    t = -(W[i0, 0] * e0 + W[i0, 1] * e1 + W[i0, 2] * e2) / ee if ee > 0.0 else 0.0
    if t <= 0.0:
        return _vertex(idx, lam, i0)
    if t >= 1.0:
        return _vertex(idx, lam, i1)
    return _edge(idx, lam, i0, i1, t)


@njit(cache=True, error_model="numpy")
def _vertex(idx, lam, i) -> int:
    """The closest point is vertex ``i``."""
    idx[0] = i
    lam[0] = 1.0
    return 1


@njit(cache=True, error_model="numpy")
def _edge(idx, lam, i, j, t) -> int:
    """The closest point is ``(1 - t) W[i] + t W[j]``."""
    idx[0], idx[1] = i, j
    lam[0], lam[1] = 1.0 - t, t
    return 2


@njit(cache=True, error_model="numpy")
def _closest_triangle(W, i0, i1, i2, lam, idx) -> int:
    """Closest point to the origin of the triangle ``W[i0] W[i1] W[i2]`` (Ericson, Real-Time
    Collision Detection 5.1.5, with p = 0): the vertices it needs and their weights."""
    a = W[i0]
    b = W[i1]
    c = W[i2]
    ab = b - a
    ac = c - a
    d1 = -_dot(ab, a)
    d2 = -_dot(ac, a)
    if d1 <= 0.0 and d2 <= 0.0:  # the region of vertex a
        return _vertex(idx, lam, i0)
    d3 = -_dot(ab, b)
    d4 = -_dot(ac, b)
    if d3 >= 0.0 and d4 <= d3:  # of b
        return _vertex(idx, lam, i1)
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:  # of the edge ab
        return _edge(idx, lam, i0, i1, d1 / (d1 - d3))
    d5 = -_dot(ab, c)
    d6 = -_dot(ac, c)
    if d6 >= 0.0 and d5 <= d6:  # of c
        return _vertex(idx, lam, i2)
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:  # of ac
        return _edge(idx, lam, i0, i2, d2 / (d2 - d6))
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:  # of bc
        return _edge(idx, lam, i1, i2, (d4 - d3) / ((d4 - d3) + (d5 - d6)))
    den = va + vb + vc
    if not den > 0.0:  # degenerate (flat) triangle: its best edge
        return _closest_segment(W, i0, i2, lam, idx) if _dot(ac, ac) >= _dot(ab, ab) \
            else _closest_segment(W, i0, i1, lam, idx)
    v = vb / den
    w = vc / den
    idx[0], idx[1], idx[2] = i0, i1, i2
    lam[0], lam[1], lam[2] = 1.0 - v - w, v, w
    return 3


@njit(cache=True, error_model="numpy")
def _side(W, i, j, k, p) -> float:
    """The sign-carrying volume of (W[i], W[j], W[k], p): which side of the plane p is on."""
    ax, ay, az = W[j, 0] - W[i, 0], W[j, 1] - W[i, 1], W[j, 2] - W[i, 2]
    bx, by, bz = W[k, 0] - W[i, 0], W[k, 1] - W[i, 1], W[k, 2] - W[i, 2]
    cx, cy, cz = p[0] - W[i, 0], p[1] - W[i, 1], p[2] - W[i, 2]
    return ax * (by * cz - bz * cy) - ay * (bx * cz - bz * cx) + az * (bx * cy - by * cx)


@njit(cache=True, error_model="numpy")
def _side0(W, i, j, k) -> float:
    """:func:`_side` of the origin."""
    ax, ay, az = W[j, 0] - W[i, 0], W[j, 1] - W[i, 1], W[j, 2] - W[i, 2]
    bx, by, bz = W[k, 0] - W[i, 0], W[k, 1] - W[i, 1], W[k, 2] - W[i, 2]
    cx, cy, cz = -W[i, 0], -W[i, 1], -W[i, 2]
    return ax * (by * cz - bz * cy) - ay * (bx * cz - bz * cx) + az * (bx * cy - by * cx)


@njit(cache=True, error_model="numpy")
def _reduce(W, A, B, n, lam, idx, bi, bl, T) -> int:
    """Reduce the simplex ``W[:n]`` to the vertices its point closest to the origin needs
    (reordered to the front, weights in ``lam``). Returns their number, 4 when the
    tetrahedron contains the origin. ``idx``, ``bi`` (4 ints), ``bl`` (4), ``T`` (12, 3):
    scratch."""
    if n == 1:
        lam[0] = 1.0
        return 1
    if n == 2:
        m = _closest_segment(W, 0, 1, lam, idx)
    elif n == 3:
        m = _closest_triangle(W, 0, 1, 2, lam, idx)
    else:
        faces = ((0, 1, 2, 3), (0, 1, 3, 2), (0, 2, 3, 1), (1, 2, 3, 0))
        inside = True
        best = np.inf
        m = 0
        for f in faces:
            s_o = _side0(W, f[0], f[1], f[2])
            s_v = _side(W, f[0], f[1], f[2], W[f[3]])
            if s_o * s_v >= 0.0 and s_v != 0.0:  # the origin is on the 4th vertex's side
                continue
            inside = False
            mf = _closest_triangle(W, f[0], f[1], f[2], bl, bi)
            p0 = p1 = p2 = 0.0
            for k in range(mf):
                p0 += bl[k] * W[bi[k], 0]
                p1 += bl[k] * W[bi[k], 1]
                p2 += bl[k] * W[bi[k], 2]
            dd = p0 * p0 + p1 * p1 + p2 * p2
            if dd < best:
                best = dd
                m = mf
                for k in range(mf):
                    idx[k] = bi[k]
                    lam[k] = bl[k]
        if inside:
            return 4
    _keep(W, A, B, idx, m, T)
    return m


# ----------------------------------------------------------------------------- EPA
@njit(cache=True, error_model="numpy")
def _face(Wv, F, N, D, f, i, j, k) -> bool:
    """Face ``f`` = (i, j, k) of the polytope, its unit normal and its distance from the
    origin; False if it is degenerate."""
    ax, ay, az = Wv[j, 0] - Wv[i, 0], Wv[j, 1] - Wv[i, 1], Wv[j, 2] - Wv[i, 2]
    bx, by, bz = Wv[k, 0] - Wv[i, 0], Wv[k, 1] - Wv[i, 1], Wv[k, 2] - Wv[i, 2]
    nx, ny, nz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
    nn = math.sqrt(nx * nx + ny * ny + nz * nz)
    if not nn > 1e-30:
        return False
    F[f, 0], F[f, 1], F[f, 2] = i, j, k
    N[f, 0], N[f, 1], N[f, 2] = nx / nn, ny / nn, nz / nn
    D[f] = N[f, 0] * Wv[i, 0] + N[f, 1] * Wv[i, 1] + N[f, 2] * Wv[i, 2]
    return True


@njit(cache=True, error_model="numpy")
def _leaves_hull(Wv, n, w, e, nrm) -> bool:
    """Whether ``w`` leaves the affine hull of the simplex ``Wv[:n]`` (a point, a segment
    along ``e``, a triangle across the unit ``nrm``): the blow-up's test."""
    x = w - Wv[0]
    if n == 1:
        return _dot(x, x) > 1e-18
    if n == 2:
        c = np.cross(x, e)
        return _dot(c, c) > 1e-18 * _dot(e, e)
    return abs(_dot(x, nrm)) > 1e-12


@njit(cache=True, error_model="numpy")
def _epa(kA, VA, RA, hA, RmA, tA, kB, VB, RB, hB, RmB, tB, W, A, B, n, out_a, out_b,
         out_n, diag) -> float:
    """Penetration depth of the cores (EPA from GJK's simplex ``W[:n]``, which holds the
    origin; the arrays sized ``_MAXV``); the deepest points into ``out_a``, ``out_b`` and
    the outward normal of ``A - B`` at its boundary point closest to the origin into
    ``out_n``. A negative number (-1 m or
    less: which test failed) if it cannot settle; the polytope's vertex count in
    ``diag[0]``."""
    Wv, Av, Bv = W, A, B  # (_MAXV, 3): GJK's simplex in the first n rows
    a = np.empty(3)
    b = np.empty(3)
    w = np.empty(3)
    # Blow a lower-dimensional simplex up to a tetrahedron (the cores touch or just overlap):
    # per dimension, the first of a few directions whose support leaves the simplex's hull.
    axes = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0], [0, 0, 1.0],
                     [0, 0, -1.0]])
    e = np.zeros(3)
    nrm = np.zeros(3)
    while n < 4:
        if n == 1:
            dirs = axes
        elif n == 2:  # around the segment
            e = Wv[1] - Wv[0]
            q = 0
            if abs(e[1]) < abs(e[q]):
                q = 1
            if abs(e[2]) < abs(e[q]):
                q = 2
            u1 = np.cross(e, axes[2 * q])
            u1 /= math.sqrt(_dot(u1, u1))
            u2 = np.cross(e, u1)
            u2 /= math.sqrt(_dot(u2, u2))
            dirs = np.empty((4, 3))
            dirs[0], dirs[1], dirs[2], dirs[3] = u1, u2, -u1, -u2
        else:  # across the triangle
            nrm = np.cross(Wv[1] - Wv[0], Wv[2] - Wv[0])
            nn = math.sqrt(_dot(nrm, nrm))
            if not nn > 1e-30:
                return -3.0
            nrm /= nn
            dirs = np.empty((2, 3))
            dirs[0], dirs[1] = nrm, -nrm
        grown = False
        for q in range(dirs.shape[0]):
            _minkowski(kA, VA, RA, hA, RmA, tA, kB, VB, RB, hB, RmB, tB, dirs[q], a, b, w)
            if _leaves_hull(Wv, n, w, e, nrm):
                Wv[n], Av[n], Bv[n] = w, a, b
                grown = True
                break
        if not grown:
            return -1.0 if n == 1 else -2.0 if n == 2 else -4.0
        n += 1
    F = np.empty((_MAXF, 3), dtype=np.int64)
    N = np.empty((_MAXF, 3))
    D = np.empty(_MAXF)
    alive = np.zeros(_MAXF, dtype=np.bool_)
    nf = 0
    for (i, j, k, m) in ((0, 1, 2, 3), (0, 3, 1, 2), (0, 2, 3, 1), (1, 3, 2, 0)):
        if _side(Wv, i, j, k, Wv[m]) > 0.0:  # orient the faces away from the 4th vertex
            j, k = k, j
        if not _face(Wv, F, N, D, nf, i, j, k):
            return -5.0
        alive[nf] = True
        nf += 1
    nv = 4
    E = np.empty((_MAXE, 2), dtype=np.int64)
    while True:
        f = -1
        best = np.inf
        for g in range(nf):
            if alive[g] and D[g] < best:
                best = D[g]
                f = g
        if f < 0:
            return -6.0
        _minkowski(kA, VA, RA, hA, RmA, tA, kB, VB, RB, hB, RmB, tB, N[f], a, b, w)
        gain = _dot(N[f], w) - D[f]
        if gain <= _EPA_TOL:
            break
        if nv >= _MAXV:
            return -7.0
        Wv[nv], Av[nv], Bv[nv] = w, a, b
        # Remove the faces that see the new vertex; their unshared edges are the horizon.
        ne = 0
        for g in range(nf):
            if not alive[g]:
                continue
            if N[g, 0] * (w[0] - Wv[F[g, 0], 0]) + N[g, 1] * (w[1] - Wv[F[g, 0], 1]) \
                    + N[g, 2] * (w[2] - Wv[F[g, 0], 2]) > 1e-14:
                alive[g] = False
                for q in range(3):
                    e0, e1 = F[g, q], F[g, (q + 1) % 3]
                    shared = -1
                    for s in range(ne):
                        if E[s, 0] == e1 and E[s, 1] == e0:
                            shared = s
                            break
                    if shared >= 0:
                        E[shared, 0], E[shared, 1] = E[ne - 1, 0], E[ne - 1, 1]
                        ne -= 1
                    else:
                        if ne >= _MAXE:
                            return -8.0
                        E[ne, 0], E[ne, 1] = e0, e1
                        ne += 1
        if alive[f]:  # the closest face must see the vertex it was expanded toward
            return -9.0
        # Compact the face list, then add the new faces on the horizon.
        m = 0
        for g in range(nf):
            if alive[g]:
                if m != g:
                    F[m] = F[g]
                    N[m] = N[g]
                    D[m] = D[g]
                alive[m] = True
                m += 1
        for g in range(m, nf):
            alive[g] = False
        nf = m
        if nf + ne > _MAXF:
            return -10.0
        for s in range(ne):
            if not _face(Wv, F, N, D, nf, E[s, 0], E[s, 1], nv):
                return -11.0
            alive[nf] = True
            nf += 1
        nv += 1
        diag[0] = nv
    # The origin's projection on the closest face, in barycentric coordinates.
    i, j, k = F[f, 0], F[f, 1], F[f, 2]
    p = D[f] * N[f]
    v0 = Wv[j] - Wv[i]
    v1 = Wv[k] - Wv[i]
    v2 = p - Wv[i]
    d00, d01, d11 = _dot(v0, v0), _dot(v0, v1), _dot(v1, v1)
    d20, d21 = _dot(v2, v0), _dot(v2, v1)
    den = d00 * d11 - d01 * d01
    if not den > 0.0:
        return -12.0
    lv = (d11 * d20 - d01 * d21) / den
    lw = (d00 * d21 - d01 * d20) / den
    lu = 1.0 - lv - lw
    for q in range(3):
        out_a[q] = lu * Av[i, q] + lv * Av[j, q] + lw * Av[k, q]
        out_b[q] = lu * Bv[i, q] + lv * Bv[j, q] + lw * Bv[k, q]
        out_n[q] = N[f, q]
    return D[f]


# ----------------------------------------------------------------------------- the pair
_F64 = numba.float64
_M = _F64[:, :]
_P = _F64[:, ::1]
_OUT1 = _F64[::1]


@njit(numba.int64(numba.int64, _P, _F64[::1], _M, _M, numba.int64, _P, _F64[::1], _M, _M,
                  _OUT1), cache=True, error_model="numpy")
def signed_distance(kA, VA, prmA, X_WBa, X_BaG, kB, VB, prmB, X_WBb, X_BbG, out) -> int:
    """Signed distance of shape A (kind ``kA``, vertices ``VA``, ``prmA`` = [R, h, r]) on body
    ``Ba`` at ``X_BaG`` and shape B likewise, the bodies at ``X_WBa``, ``X_WBb`` (4x4).

    ``out`` gets ``[d, p_A (3), p_B (3), nhat_BA (3)]`` in the world (the module's
    conventions). Returns ``STATUS_OK``, or ``STATUS_FAILED`` for a case it cannot settle
    (``out`` is then undefined). A longer ``out`` (12) also gets, for overlapping cores,
    EPA's vertex count and its failure code (``-k`` m, 0 if it settled): diagnostics.
    """
    RmA = np.empty((3, 3))
    tA = np.empty(3)
    RmB = np.empty((3, 3))
    tB = np.empty(3)
    for i in range(3):
        for j in range(3):
            RmA[i, j] = X_WBa[i, 0] * X_BaG[0, j] + X_WBa[i, 1] * X_BaG[1, j] \
                + X_WBa[i, 2] * X_BaG[2, j]
            RmB[i, j] = X_WBb[i, 0] * X_BbG[0, j] + X_WBb[i, 1] * X_BbG[1, j] \
                + X_WBb[i, 2] * X_BbG[2, j]
        tA[i] = X_WBa[i, 0] * X_BaG[0, 3] + X_WBa[i, 1] * X_BaG[1, 3] \
            + X_WBa[i, 2] * X_BaG[2, 3] + X_WBa[i, 3]
        tB[i] = X_WBb[i, 0] * X_BbG[0, 3] + X_WBb[i, 1] * X_BbG[1, 3] \
            + X_WBb[i, 2] * X_BbG[2, 3] + X_WBb[i, 3]
    RA, hA, rA = prmA[0], prmA[1], prmA[2]
    RB, hB, rB = prmB[0], prmB[1], prmB[2]
    W = np.empty((_MAXV, 3))  # GJK's simplex in the first rows, then EPA's polytope
    A = np.empty((_MAXV, 3))
    B = np.empty((_MAXV, 3))
    lam = np.empty(4)
    idx = np.empty(4, dtype=np.int64)
    bi = np.empty(4, dtype=np.int64)
    bl = np.empty(4)
    T = np.empty((12, 3))
    a = np.empty(3)
    b = np.empty(3)
    w = np.empty(3)
    d = np.empty(3)
    for i in range(3):
        d[i] = tA[i] - tB[i]
    if _dot(d, d) == 0.0:
        d[0] = 1.0
    _minkowski(kA, VA, RA, hA, RmA, tA, kB, VB, RB, hB, RmB, tB, d, a, b, w)
    W[0], A[0], B[0] = w, a, b
    lam[0] = 1.0
    n = 1
    v = w.copy()
    inside = False
    done = False
    gap = np.inf
    lower = -np.inf
    vv_last = np.inf
    for _ in range(_GJK_ITERS):
        vv = _dot(v, v)
        if vv <= _TOUCH:
            inside = True
            break
        for i in range(3):
            d[i] = -v[i]
        _minkowski(kA, VA, RA, hA, RmA, tA, kB, VB, RB, hB, RmB, tB, d, a, b, w)
        nv_ = math.sqrt(vv)
        lower = max(lower, _dot(v, w) / nv_)  # every v.w / ||v|| bounds the distance below
        gap = nv_ - lower  # ||v|| bounds it above
        if gap <= _GJK_REL * nv_ or gap <= _GJK_ABS:
            done = True
            break
        if vv >= vv_last:  # no progress (a curved core can make GJK cycle)
            break
        vv_last = vv
        dup = False
        for k in range(n):
            if W[k, 0] == w[0] and W[k, 1] == w[1] and W[k, 2] == w[2]:
                dup = True
        if dup:  # no progress either
            break
        W[n], A[n], B[n] = w, a, b
        n += 1
        n = _reduce(W, A, B, n, lam, idx, bi, bl, T)
        if n == 4:
            inside = True
            break
        for i in range(3):
            v[i] = 0.0
            for k in range(n):
                v[i] += lam[k] * W[k, i]
    if not (inside or done or gap <= _GJK_CAP):
        return STATUS_FAILED
    nh = np.empty(3)
    diag = np.zeros(1)
    if inside:
        depth = _epa(kA, VA, RA, hA, RmA, tA, kB, VB, RB, hB, RmB, tB, W, A, B, n, a, b, nh,
                     diag)
        if out.shape[0] >= 12:
            out[10] = diag[0]
            out[11] = min(depth, 0.0)
        if depth <= -1.0:
            return STATUS_FAILED
        dist = -depth
        for i in range(3):
            nh[i] = -nh[i]  # A moves against the outward normal of A - B to separate
    else:
        dist = math.sqrt(_dot(v, v))
        for i in range(3):
            a[i] = 0.0
            b[i] = 0.0
            for k in range(n):
                a[i] += lam[k] * A[k, i]
                b[i] += lam[k] * B[k, i]
            nh[i] = v[i] / dist
    out[0] = dist - rA - rB
    for i in range(3):
        out[1 + i] = a[i] - rA * nh[i]
        out[4 + i] = b[i] + rB * nh[i]
        out[7 + i] = nh[i]
    return STATUS_OK
