"""Compiled (numba) contact estimation of the 500 Hz loop: closest points and one filter step.

The same arithmetic as the Python reference path, moved into one call each:

* :func:`closest_world`: the point of a body's :class:`~hom.estimation.surface.Surface`
  closest to a world point (``ContactEstimator.closest_points``), the body at pose ``X_WB``;
* :func:`contact_frame`: both of those for the centre of pressure, and the normal from it
  to the finger's point (``ContactEstimator.contact_frame``, Methods B);
* :func:`contact_step`: :func:`contact_frame`, then :func:`estimator_step` on the points
  (``ContactEstimator.contact_step``: a finger in contact whose filters run);
* :func:`estimator_step`: one period of a finger's two complementary filters
  (``ContactEstimator.step``: the curvature tensors at both action points, the roll-slide
  reference geodesic velocities in damped least squares, then eqs. 4-6 on each body with
  the geodesic tracer), writing the filters' new states.

The closest-point query runs on a bounding-volume hierarchy of axis-aligned boxes built once
per surface (:func:`build_bvh`, median splits, leaves of at most 4 faces) with Ericson's
point-triangle test (RTCD 5.1.5) and a near-child-first traversal that prunes boxes farther
than the best face found: exact, like libigl's AABB tree it replaces here (the same point to
rounding; where two faces are equally close, e.g. at a shared edge, the face may differ, and
every interpolated quantity is continuous across it). Barycentric coordinates, interpolated
normals, curvature tensors and the tracer are the reference formulas of
:mod:`hom.estimation.surface`, :mod:`hom.estimation.geodesic`,
:mod:`hom.estimation.kinematics` and :mod:`hom.estimation.filter`, transcribed; the results
equal the reference path's to rounding (``tests/estimation/test_estimation_kernels.py``).

A filter's state is a float vector of 14: ``p_BC`` (3), the frame ``[n y z]`` row-major (9),
the face (as a float) and the gain.
"""

from __future__ import annotations

import math

import numpy as np

from hom.jit import njit

__all__ = ["build_bvh", "closest_world", "contact_frame", "contact_step", "estimator_step",
           "filter_reset",
           "surface_arrays", "STATE_SIZE", "MIN_NORMAL_OFFSET"]

#: m: below this distance from the centre of pressure to the finger's closest point (about
#: zero penetration) the GCF normal is the contact surface's (``ContactEstimator``).
MIN_NORMAL_OFFSET = 1e-5

STATE_SIZE = 14
_LEAF = 4
_STACK = 128


def build_bvh(a: np.ndarray, ab: np.ndarray, ac: np.ndarray):
    """An AABB hierarchy over triangles ``(a, a + ab, a + ac)``: ``(lo, hi, child, start,
    count, order)``; node 0 the root, ``child[i]`` the first of node i's two children (the
    second is ``child[i] + 1``) or -1 for a leaf holding ``order[start:start + count]``.
    Median splits along the longest extent of the faces' box centres, leaves of at most 4."""
    tri = np.stack((a, a + ab, a + ac), axis=1)  # (M, 3, 3)
    tlo, thi = tri.min(axis=1), tri.max(axis=1)
    cen = 0.5 * (tlo + thi)
    n = len(a)
    lo, hi = np.empty((2 * n, 3)), np.empty((2 * n, 3))
    child, start, count = (np.empty(2 * n, dtype=np.int64) for _ in range(3))
    order = np.arange(n, dtype=np.int64)
    k = _build(tlo, thi, cen, order, lo, hi, child, start, count)
    return lo[:k].copy(), hi[:k].copy(), child[:k].copy(), start[:k].copy(), \
        count[:k].copy(), order


@njit(cache=True)
def _build(tlo, thi, cen, order, lo, hi, child, start, count):
    """Fill the node arrays (see :func:`build_bvh`); returns the number of nodes."""
    k = 1
    start[0], count[0] = 0, order.shape[0]
    todo = np.empty(2 * order.shape[0] + 1, dtype=np.int64)
    todo[0] = 0
    m = 1
    while m > 0:
        m -= 1
        i = todo[m]
        s, c = start[i], count[i]
        for d in range(3):
            lo[i, d], hi[i, d] = np.inf, -np.inf
        for j in range(s, s + c):
            f = order[j]
            for d in range(3):
                lo[i, d] = min(lo[i, d], tlo[f, d])
                hi[i, d] = max(hi[i, d], thi[f, d])
        child[i] = -1
        if c <= _LEAF:
            continue
        cmin, cmax = np.full(3, np.inf), np.full(3, -np.inf)
        for j in range(s, s + c):
            for d in range(3):
                cmin[d] = min(cmin[d], cen[order[j], d])
                cmax[d] = max(cmax[d], cen[order[j], d])
        axis = int(np.argmax(cmax - cmin))
        idx = order[s:s + c].copy()
        keys = np.empty(c)
        for j in range(c):
            keys[j] = cen[idx[j], axis]
        srt = np.argsort(keys, kind="mergesort")
        for j in range(c):
            order[s + j] = idx[srt[j]]
        half = c // 2
        child[i] = k
        start[k], count[k] = s, half
        start[k + 1], count[k + 1] = s + half, c - half
        todo[m], todo[m + 1] = k, k + 1
        m += 2
        k += 2
    return k


def surface_arrays(surface) -> tuple:
    """The arrays the kernels need of a surface, built once and kept on it:
    ``(snap_rows, curv_rows, lo, hi, child, start, count, order)``."""
    arrs = getattr(surface, "_kernel_arrays", None)
    if arrs is None:
        arrs = (surface._snap_rows, surface._curv_rows,
                *build_bvh(surface._a, surface._ab, surface._ac))
        arrs = tuple(np.ascontiguousarray(x) for x in arrs)
        surface._kernel_arrays = arrs
    return arrs


# ------------------------------------------------------------------ closest point
@njit(cache=True, inline="always")
def _tri_closest(px, py, pz, r):
    """Closest point of ``p`` on the triangle of snap row ``r`` (Ericson, RTCD 5.1.5)."""
    ax, ay, az = r[0], r[1], r[2]
    bx, by, bz = r[3], r[4], r[5]
    cx, cy, cz = r[6], r[7], r[8]
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = bx * apx + by * apy + bz * apz
    d2 = cx * apx + cy * apy + cz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        return ax, ay, az
    bpx, bpy, bpz = apx - bx, apy - by, apz - bz
    d3 = bx * bpx + by * bpy + bz * bpz
    d4 = cx * bpx + cy * bpy + cz * bpz
    if d3 >= 0.0 and d4 <= d3:
        return ax + bx, ay + by, az + bz
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        return ax + v * bx, ay + v * by, az + v * bz
    cpx, cpy, cpz = apx - cx, apy - cy, apz - cz
    d5 = bx * cpx + by * cpy + bz * cpz
    d6 = cx * cpx + cy * cpy + cz * cpz
    if d6 >= 0.0 and d5 <= d6:
        return ax + cx, ay + cy, az + cz
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        return ax + w * cx, ay + w * cy, az + w * cz
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return ax + bx + w * (cx - bx), ay + by + w * (cy - by), az + bz + w * (cz - bz)
    den = 1.0 / (va + vb + vc)
    v = vb * den
    w = vc * den
    return ax + v * bx + w * cx, ay + v * by + w * cy, az + v * bz + w * cz


@njit(cache=True, inline="always")
def _gap2(p, lo, hi):
    """Squared distance from ``p`` to the interval ``[lo, hi]`` (0 inside)."""
    t = lo - p
    if t > 0.0:
        return t * t
    t = p - hi
    return t * t if t > 0.0 else 0.0


@njit(cache=True, inline="always")
def _box_d2(px, py, pz, lo, hi, i):
    """Squared distance from ``p`` to box ``i`` (0 inside)."""
    return (_gap2(px, lo[i, 0], hi[i, 0]) + _gap2(py, lo[i, 1], hi[i, 1])
            + _gap2(pz, lo[i, 2], hi[i, 2]))


@njit(cache=True)
def _nearest_face(px, py, pz, rows, lo, hi, child, start, count, order):
    """(face, qx, qy, qz, squared distance) of the face nearest ``p``."""
    stack = np.empty(_STACK, dtype=np.int64)
    n = 1
    stack[0] = 0
    best, bd = -1, np.inf
    bx = by = bz = 0.0
    while n > 0:
        n -= 1
        i = stack[n]
        if _box_d2(px, py, pz, lo, hi, i) >= bd and best >= 0:
            continue
        c = child[i]
        if c < 0:
            s = start[i]
            for j in range(s, s + count[i]):
                f = order[j]
                qx, qy, qz = _tri_closest(px, py, pz, rows[f])
                dx, dy, dz = qx - px, qy - py, qz - pz
                d = dx * dx + dy * dy + dz * dz
                if d < bd or (d == bd and f < best):
                    best, bd, bx, by, bz = f, d, qx, qy, qz
            continue
        d0 = _box_d2(px, py, pz, lo, hi, c)
        d1 = _box_d2(px, py, pz, lo, hi, c + 1)
        if n + 2 > _STACK:  # (cannot happen for a median-split tree of < 2^60 faces)
            raise ValueError("BVH stack overflow")
        if d0 <= d1:  # near child popped first
            stack[n] = c + 1
            stack[n + 1] = c
        else:
            stack[n] = c
            stack[n + 1] = c + 1
        n += 2
    return best, bx, by, bz, bd


@njit(cache=True)
def _snap(px, py, pz, rows, lo, hi, child, start, count, order):
    """:meth:`Surface._snap`: ``(qx, qy, qz, nx, ny, nz, face)`` of the closest point."""
    f, qx, qy, qz, _ = _nearest_face(px, py, pz, rows, lo, hi, child, start, count, order)
    r = rows[f]
    ax, ay, az, bx, by, bz, cx, cy, cz = r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8]
    d00, d01, d11, inv = r[9], r[10], r[11], r[12]
    ux, uy, uz = qx - ax, qy - ay, qz - az
    d20 = ux * bx + uy * by + uz * bz
    d21 = ux * cx + uy * cy + uz * cz
    v = (d11 * d20 - d01 * d21) * inv
    w = (d00 * d21 - d01 * d20) * inv
    u = 1.0 - v - w
    if u < 0.0 or v < 0.0 or w < 0.0:
        u, v, w = max(u, 0.0), max(v, 0.0), max(w, 0.0)
        t = u + v + w
        u, v, w = u / t, v / t, w / t
    nx = u * r[13] + v * r[16] + w * r[19]
    ny = u * r[14] + v * r[17] + w * r[20]
    nz = u * r[15] + v * r[18] + w * r[21]
    nn = math.sqrt(nx * nx + ny * ny + nz * nz)
    if nn > 1e-12:
        nx, ny, nz = nx / nn, ny / nn, nz / nn
    else:
        nx, ny, nz = r[22], r[23], r[24]
    return qx, qy, qz, nx, ny, nz, f


@njit(cache=True)
def closest_world(p_W, X_WB, rows, curv, lo, hi, child, start, count, order, out):
    """The world point of the body's surface closest to the world point ``p_W`` into ``out``
    (the surface's arrays as :func:`surface_arrays` gives them; ``curv`` unused)."""
    ex, ey, ez = p_W[0] - X_WB[0, 3], p_W[1] - X_WB[1, 3], p_W[2] - X_WB[2, 3]
    px = X_WB[0, 0] * ex + X_WB[1, 0] * ey + X_WB[2, 0] * ez
    py = X_WB[0, 1] * ex + X_WB[1, 1] * ey + X_WB[2, 1] * ez
    pz = X_WB[0, 2] * ex + X_WB[1, 2] * ey + X_WB[2, 2] * ez
    qx, qy, qz, _, _, _, _ = _snap(px, py, pz, rows, lo, hi, child, start, count, order)
    for i in range(3):
        out[i] = X_WB[i, 0] * qx + X_WB[i, 1] * qy + X_WB[i, 2] * qz + X_WB[i, 3]


@njit(cache=True)
def contact_frame(cop_W, nrm_W, X_WB1, X_WB0, rows1, curv1, lo1, hi1, child1, start1, count1,
                  order1, rows0, curv0, lo0, hi0, child0, start0, count0, order0, out):
    """The GCF origins and normal in contact (Methods B) into ``out`` (3x3, rows ``p1``,
    ``p0``, ``n1``): the finger's (surface arrays ``*1``, pose ``X_WB1``) and the object's
    (``*0``, ``X_WB0``) surface points closest to the centre of pressure ``cop_W``; ``n1``
    from ``cop_W`` toward ``p1``, or ``-nrm_W`` (``nrm_W``: the contact surface's normal, out
    of the object) at (near) zero penetration and wherever ``n1`` would point against it.

    ``ContactEstimator.contact_frame``'s reference arithmetic, to the bit (numpy's dot of
    3-vectors and its norm are sequential sums of products, as here)."""
    closest_world(cop_W, X_WB1, rows1, curv1, lo1, hi1, child1, start1, count1, order1, out[0])
    closest_world(cop_W, X_WB0, rows0, curv0, lo0, hi0, child0, start0, count0, order0, out[1])
    d0, d1, d2 = out[0, 0] - cop_W[0], out[0, 1] - cop_W[1], out[0, 2] - cop_W[2]
    nd = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    m0, m1, m2 = -nrm_W[0], -nrm_W[1], -nrm_W[2]
    if nd > MIN_NORMAL_OFFSET:
        n0, n1, n2 = d0 / nd, d1 / nd, d2 / nd
        if n0 * m0 + n1 * m1 + n2 * m2 < 0.0:
            n0, n1, n2 = m0, m1, m2
    else:
        n0, n1, n2 = m0, m1, m2
    out[2, 0], out[2, 1], out[2, 2] = n0, n1, n2


# ------------------------------------------------------------------ curvature
@njit(cache=True, inline="always")
def _bary(r, px, py, pz):
    """Clamped barycentric coordinates of ``p`` on the face of curvature row ``r``."""
    ux, uy, uz = px - r[0], py - r[1], pz - r[2]
    d20 = ux * r[3] + uy * r[4] + uz * r[5]
    d21 = ux * r[6] + uy * r[7] + uz * r[8]
    d00, d01, d11, inv = r[9], r[10], r[11], r[12]
    v = (d11 * d20 - d01 * d21) * inv
    w = (d00 * d21 - d01 * d20) * inv
    u = 1.0 - v - w
    if u < 0.0 or v < 0.0 or w < 0.0:
        u, v, w = max(u, 0.0), max(v, 0.0), max(w, 0.0)
        s = u + v + w
        u, v, w = u / s, v / s, w / s
    return u, v, w


@njit(cache=True, inline="always")
def _normal_curvature(crow, px, py, pz, dx, dy, dz):
    """:meth:`Surface._normal_curvature_f` on the face's curvature row."""
    u, v, w = _bary(crow, px, py, pz)
    xx, yy, zz = dx * dx, dy * dy, dz * dz
    xy, xz, yz = 2.0 * dx * dy, 2.0 * dx * dz, 2.0 * dy * dz
    r = crow
    return (
        u * (r[22] * xx + r[23] * yy + r[24] * zz + r[25] * xy + r[26] * xz + r[27] * yz)
        + v * (r[28] * xx + r[29] * yy + r[30] * zz + r[31] * xy + r[32] * xz + r[33] * yz)
        + w * (r[34] * xx + r[35] * yy + r[36] * zz + r[37] * xy + r[38] * xz + r[39] * yz)
    )


@njit(cache=True)
def _curvature_tensor(crow, px, py, pz, y0, y1, y2, z0, z1, z2):
    """:meth:`Surface.curvature_tensor`: ``(k00, k01, k11)`` in the tangent basis (y, z)."""
    r = crow
    u, v, w = _bary(r, px, py, pz)
    nx = u * r[13] + v * r[16] + w * r[19]
    ny = u * r[14] + v * r[17] + w * r[20]
    nz = u * r[15] + v * r[18] + w * r[21]
    s = math.sqrt(nx * nx + ny * ny + nz * nz)
    nx, ny, nz = nx / s, ny / s, nz / s
    xx = u * r[22] + v * r[28] + w * r[34]
    yy = u * r[23] + v * r[29] + w * r[35]
    zz = u * r[24] + v * r[30] + w * r[36]
    xy = u * r[25] + v * r[31] + w * r[37]
    xz = u * r[26] + v * r[32] + w * r[38]
    yz = u * r[27] + v * r[33] + w * r[39]
    t = y0 * nx + y1 * ny + y2 * nz
    y0, y1, y2 = y0 - t * nx, y1 - t * ny, y2 - t * nz
    t = z0 * nx + z1 * ny + z2 * nz
    z0, z1, z2 = z0 - t * nx, z1 - t * ny, z2 - t * nz
    sy0 = xx * y0 + xy * y1 + xz * y2
    sy1 = xy * y0 + yy * y1 + yz * y2
    sy2 = xz * y0 + yz * y1 + zz * y2
    sz0 = xx * z0 + xy * z1 + xz * z2
    sz1 = xy * z0 + yy * z1 + yz * z2
    sz2 = xz * z0 + yz * z1 + zz * z2
    k01 = 0.5 * (y0 * sz0 + y1 * sz1 + y2 * sz2 + z0 * sy0 + z1 * sy1 + z2 * sy2)
    return y0 * sy0 + y1 * sy1 + y2 * sy2, k01, z0 * sz0 + z1 * sz1 + z2 * sz2


# ------------------------------------------------------------------ tracer
@njit(cache=True, inline="always")
def _sinc(x):
    return 1.0 - x * x / 6.0 if abs(x) < 1e-4 else math.sin(x) / x


@njit(cache=True, inline="always")
def _basis(nx, ny, nz, hx, hy, hz, use_hint):
    """:func:`hom.estimation.surface._tangent_basis_f`: ``(n, y, z)`` as 9 floats."""
    s = math.sqrt(nx * nx + ny * ny + nz * nz)
    nx, ny, nz = nx / s, ny / s, nz / s
    ok = False
    yx = yy = yz = 0.0
    if use_hint:
        t = hx * nx + hy * ny + hz * nz
        yx, yy, yz = hx - t * nx, hy - t * ny, hz - t * nz
        s = math.sqrt(yx * yx + yy * yy + yz * yz)
        if s > 1e-9:
            yx, yy, yz = yx / s, yy / s, yz / s
            ok = True
    if not ok:
        if abs(nx) < 0.9:
            yx, yy, yz = 1.0, 0.0, 0.0
        else:
            yx, yy, yz = 0.0, 1.0, 0.0
        t = yx * nx + yy * ny + yz * nz
        yx, yy, yz = yx - t * nx, yy - t * ny, yz - t * nz
        s = math.sqrt(yx * yx + yy * yy + yz * yz)
        yx, yy, yz = yx / s, yy / s, yz / s
    return (nx, ny, nz, yx, yy, yz,
            ny * yz - nz * yy, nz * yx - nx * yz, nx * yy - ny * yx)


@njit(cache=True)
def _filter_step(st, r0, r1, lx, ly, lz, dt, kmin, kmax, alpha, max_turn, max_substeps,
                 rows, curv, lo, hi, child, start, count, order):
    """:meth:`ComplementaryFilter.step` (eqs. 4-6) on the state vector ``st`` (in place)."""
    k = kmin + (kmax - kmin) * (1.0 - math.exp(-3.0 * math.sqrt(r0 * r0 + r1 * r1) / alpha))
    st[13] = k
    px, py, pz = st[0], st[1], st[2]
    # frame rows: (n0, y0, z0), (n1, y1, z1), (n2, y2, z2)
    nx, yx, zx = st[3], st[4], st[5]
    ny, yy, zy = st[6], st[7], st[8]
    nz, yz, zz = st[9], st[10], st[11]
    face = int(st[12])
    ox, oy, oz = lx - px, ly - py, lz - pz
    g0 = r0 + k * (yx * ox + yy * oy + yz * oz)
    g1 = r1 + k * (zx * ox + zy * oy + zz * oz)
    speed = math.sqrt(g0 * g0 + g1 * g1)
    if speed * dt <= 0.0:
        return
    s_total = speed * dt
    u0, u1 = g0 / speed, g1 / speed
    s_left = s_total
    for _ in range(max_substeps):
        dx, dy, dz = yx * u0 + zx * u1, yy * u0 + zy * u1, yz * u0 + zz * u1
        kappa = _normal_curvature(curv[face], px, py, pz, dx, dy, dz)
        s = s_left
        if abs(kappa) * s > max_turn:
            s = max_turn / abs(kappa)
        x = kappa * s
        along = s * _sinc(x)
        across = s * math.sin(0.5 * x) * _sinc(0.5 * x)
        qx = px + along * dx - across * nx
        qy = py + along * dy - across * ny
        qz = pz + along * dz - across * nz
        px, py, pz, mx, my, mz, face = _snap(qx, qy, qz, rows, lo, hi, child, start, count,
                                             order)
        c = nx * mx + ny * my + nz * mz
        kx, ky, kz = ny * mz - nz * my, nz * mx - nx * mz, nx * my - ny * mx
        sn = math.sqrt(kx * kx + ky * ky + kz * kz)
        if sn > 1e-12:
            kx, ky, kz = kx / sn, ky / sn, kz / sn
            ky_ = (kx * yx + ky * yy + kz * yz) * (1.0 - c)
            yx, yy, yz = (
                yx * c + (ky * yz - kz * yy) * sn + kx * ky_,
                yy * c + (kz * yx - kx * yz) * sn + ky * ky_,
                yz * c + (kx * yy - ky * yx) * sn + kz * ky_,
            )
        t = math.sqrt(mx * mx + my * my + mz * mz)
        nx, ny, nz = mx / t, my / t, mz / t
        t = yx * nx + yy * ny + yz * nz
        yx, yy, yz = yx - t * nx, yy - t * ny, yz - t * nz
        t = math.sqrt(yx * yx + yy * yy + yz * yz)
        if t > 1e-9:
            yx, yy, yz = yx / t, yy / t, yz / t
            zx, zy, zz = ny * yz - nz * yy, nz * yx - nx * yz, nx * yy - ny * yx
        else:
            nx, ny, nz, yx, yy, yz, zx, zy, zz = _basis(nx, ny, nz, 0.0, 0.0, 0.0, False)
        s_left -= s
        if s_left <= 1e-15 * s_total:
            break
    st[0], st[1], st[2] = px, py, pz
    st[3], st[4], st[5] = nx, yx, zx
    st[6], st[7], st[8] = ny, yy, zy
    st[9], st[10], st[11] = nz, yz, zz
    st[12] = face


@njit(cache=True)
def _to_body(X, p):
    ex, ey, ez = p[0] - X[0, 3], p[1] - X[1, 3], p[2] - X[2, 3]
    return (X[0, 0] * ex + X[1, 0] * ey + X[2, 0] * ez,
            X[0, 1] * ex + X[1, 1] * ey + X[2, 1] * ez,
            X[0, 2] * ex + X[1, 2] * ey + X[2, 2] * ez)


@njit(cache=True)
def _world_frame(X, st, T):
    """``T = X T_BC`` (4x4) of a filter state."""
    for i in range(3):
        for j in range(3):
            T[i, j] = X[i, 0] * st[3 + j] + X[i, 1] * st[6 + j] + X[i, 2] * st[9 + j]
        T[i, 3] = X[i, 0] * st[0] + X[i, 1] * st[1] + X[i, 2] * st[2] + X[i, 3]


@njit(cache=True)
def _damped_solve(A, b0, b1, b2, b3, lam, x):
    """``(A^T A + lam I) x = A^T b`` by Cholesky (kinematics._damped_normal_solve)."""
    N = np.empty((4, 4))
    for i in range(4):
        for j in range(4):
            N[i, j] = A[0, i] * A[0, j] + A[1, i] * A[1, j] + A[2, i] * A[2, j] \
                + A[3, i] * A[3, j]
        N[i, i] += lam
    r = np.empty(4)
    for i in range(4):
        r[i] = A[0, i] * b0 + A[1, i] * b1 + A[2, i] * b2 + A[3, i] * b3
    n00, n10, n20, n30 = N[0, 0], N[1, 0], N[2, 0], N[3, 0]
    n11, n21, n31, n22, n32, n33 = N[1, 1], N[2, 1], N[3, 1], N[2, 2], N[3, 2], N[3, 3]
    l00 = math.sqrt(n00)
    l10, l20, l30 = n10 / l00, n20 / l00, n30 / l00
    l11 = math.sqrt(n11 - l10 * l10)
    l21 = (n21 - l20 * l10) / l11
    l31 = (n31 - l30 * l10) / l11
    l22 = math.sqrt(n22 - l20 * l20 - l21 * l21)
    l32 = (n32 - l30 * l20 - l31 * l21) / l22
    l33 = math.sqrt(n33 - l30 * l30 - l31 * l31 - l32 * l32)
    y0 = r[0] / l00
    y1 = (r[1] - l10 * y0) / l11
    y2 = (r[2] - l20 * y0 - l21 * y1) / l22
    y3 = (r[3] - l30 * y0 - l31 * y1 - l32 * y2) / l33
    x[3] = y3 / l33
    x[2] = (y2 - l32 * x[3]) / l22
    x[1] = (y1 - l21 * x[2] - l31 * x[3]) / l11
    x[0] = (y0 - l10 * x[1] - l20 * x[2] - l30 * x[3]) / l00


@njit(cache=True)
def estimator_step(st1, st0, X_WB1, X_WB0, p_L1_W, p_L0_W, v_roll, v_slide, dt, gains,
                   rows1, curv1, lo1, hi1, child1, start1, count1, order1,
                   rows0, curv0, lo0, hi0, child0, start0, count0, order0, out):
    """:meth:`hom.sim.surfaces.ContactEstimator.step` on the filter states ``st1`` (finger),
    ``st0`` (object), in place. ``gains = [k_min, k_max, alpha, max_turn, max_substeps,
    damping]``; ``out`` (9) gets ``C1``, ``C1``'s normal and ``C0`` (world)."""
    T1 = np.empty((4, 4))
    T0 = np.empty((4, 4))
    _world_frame(X_WB1, st1, T1)
    _world_frame(X_WB0, st0, T0)
    # T_C1C0 = T_WC1^-1 T_WC0
    R = np.empty((3, 3))
    p = np.empty(3)
    for i in range(3):
        for j in range(3):
            R[i, j] = T1[0, i] * T0[0, j] + T1[1, i] * T0[1, j] + T1[2, i] * T0[2, j]
        e0, e1, e2 = T0[0, 3] - T1[0, 3], T0[1, 3] - T1[1, 3], T0[2, 3] - T1[2, 3]
        p[i] = T1[0, i] * e0 + T1[1, i] * e1 + T1[2, i] * e2
    a00, a01, a11 = _curvature_tensor(curv0[int(st0[12])], st0[0], st0[1], st0[2],
                                      st0[4], st0[7], st0[10], st0[5], st0[8], st0[11])
    b00, b01, b11 = _curvature_tensor(curv1[int(st1[12])], st1[0], st1[1], st1[2],
                                      st1[4], st1[7], st1[10], st1[5], st1[8], st1[11])
    a10, b10 = a01, b01
    r01, r02, r11, r12, r21, r22 = R[0, 1], R[0, 2], R[1, 1], R[1, 2], R[2, 1], R[2, 2]
    px, py, pz = p[0], p[1], p[2]
    # kinematics._roll_slide_rows, rows (1, 2, 4, 5)
    wx, wy, wz = -r01 * a10 + r02 * a00, -r11 * a10 + r12 * a00, -r21 * a10 + r22 * a00
    c0 = (wy, wz, pz * wx - px * wz + r11, px * wy - py * wx + r21)
    wx, wy, wz = -r01 * a11 + r02 * a01, -r11 * a11 + r12 * a01, -r21 * a11 + r22 * a01
    c1 = (wy, wz, pz * wx - px * wz + r12, px * wy - py * wx + r22)
    A = np.empty((4, 4))
    A[0, 0], A[0, 1], A[0, 2], A[0, 3] = c0[0], c1[0], b10, b11
    A[1, 0], A[1, 1], A[1, 2], A[1, 3] = c0[1], c1[1], -b00, -b01
    A[2, 0], A[2, 1], A[2, 2], A[2, 3] = c0[2], c1[2], -1.0, 0.0
    A[3, 0], A[3, 1], A[3, 2], A[3, 3] = c0[3], c1[3], 0.0, -1.0
    x = np.empty(4)
    damping = gains[5]
    _damped_solve(A, v_roll[0], v_roll[1], v_slide[0], v_slide[1], damping * damping, x)
    kmin, kmax, alpha, max_turn, nsub = gains[0], gains[1], gains[2], gains[3], int(gains[4])
    lx, ly, lz = _to_body(X_WB1, p_L1_W)
    _filter_step(st1, x[2], x[3], lx, ly, lz, dt, kmin, kmax, alpha, max_turn, nsub,
                 rows1, curv1, lo1, hi1, child1, start1, count1, order1)
    lx, ly, lz = _to_body(X_WB0, p_L0_W)
    _filter_step(st0, x[0], x[1], lx, ly, lz, dt, kmin, kmax, alpha, max_turn, nsub,
                 rows0, curv0, lo0, hi0, child0, start0, count0, order0)
    for i in range(3):
        out[i] = X_WB1[i, 0] * st1[0] + X_WB1[i, 1] * st1[1] + X_WB1[i, 2] * st1[2] \
            + X_WB1[i, 3]
        out[3 + i] = X_WB1[i, 0] * st1[3] + X_WB1[i, 1] * st1[6] + X_WB1[i, 2] * st1[9]
        out[6 + i] = X_WB0[i, 0] * st0[0] + X_WB0[i, 1] * st0[1] + X_WB0[i, 2] * st0[2] \
            + X_WB0[i, 3]


@njit(cache=True)
def filter_reset(st, p_B, hint_B, use_hint, rows, curv, lo, hi, child, start, count, order,
                 kmin):
    """:meth:`ComplementaryFilter.reset` (and its initial gain) on a state vector: C at the
    surface point closest to the body point ``p_B``, y the hint made tangent."""
    qx, qy, qz, nx, ny, nz, f = _snap(p_B[0], p_B[1], p_B[2], rows, lo, hi, child, start,
                                      count, order)
    n0, n1, n2, y0, y1, y2, z0, z1, z2 = _basis(nx, ny, nz, hint_B[0], hint_B[1], hint_B[2],
                                                use_hint)
    st[0], st[1], st[2] = qx, qy, qz
    st[3], st[4], st[5] = n0, y0, z0
    st[6], st[7], st[8] = n1, y1, z1
    st[9], st[10], st[11] = n2, y2, z2
    st[12] = f
    st[13] = kmin


@njit(cache=True)
def contact_step(st1, st0, cop_W, nrm_W, X_WB1, X_WB0, v_roll, v_slide, dt, gains,
                 rows1, curv1, lo1, hi1, child1, start1, count1, order1,
                 rows0, curv0, lo0, hi0, child0, start0, count0, order0, out):
    """:func:`contact_frame` for the centre of pressure, then :func:`estimator_step` with the
    GCF origins it found as the measurements, in one call (a finger whose filters run).
    ``out`` (6x3) gets the rows ``p1``, ``p0``, ``n1`` (the GCF), ``C1``, ``C1``'s normal and
    ``C0`` (world)."""
    contact_frame(cop_W, nrm_W, X_WB1, X_WB0, rows1, curv1, lo1, hi1, child1, start1, count1,
                  order1, rows0, curv0, lo0, hi0, child0, start0, count0, order0, out[0:3])
    res = np.empty(9)
    estimator_step(st1, st0, X_WB1, X_WB0, out[0], out[1], v_roll, v_slide, dt, gains,
                   rows1, curv1, lo1, hi1, child1, start1, count1, order1,
                   rows0, curv0, lo0, hi0, child0, start0, count0, order0, res)
    for i in range(3):
        out[3, i], out[4, i], out[5, i] = res[i], res[3 + i], res[6 + i]
