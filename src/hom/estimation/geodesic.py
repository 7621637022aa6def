"""Approximate geodesic tracer on a (multi-part) mesh surface (paper eq. 4, Methods D).

One step traces an arc of the osculating circle: arc length ``s = |g_dot| dt`` along the unit
tangent ``d = [y z] g_dot / |g_dot|`` with normal curvature ``kappa = d^T K d`` (vertex-
interpolated principal curvature, see :mod:`hom.estimation.surface`):

    p+ = p + (sin(kappa s) / kappa) d - ((1 - cos(kappa s)) / kappa) n    (p + s d as kappa -> 0)

then snaps ``p+`` to the closest point on the union of the body's parts (so a geodesic crosses
from one convex part into the next) and rebuilds the frame there: the new normal is the
surface normal at the snapped point, and the tangent basis is carried by the smallest rotation
taking the old normal to the new one (a discrete parallel transport: exact along great circles
of a sphere and along geodesics of a cylinder; to first order it equals projecting the old y on
the new tangent plane). Steps that turn the normal by more than ``max_turn`` are split.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hom.estimation.surface import Surface, _f2, _f3, _rows3, _tangent_basis_f

__all__ = ["osculating_arc", "transport_frame", "trace_geodesic", "trace_geodesic_face"]

Array = NDArray[np.float64]
Vec3 = tuple[float, float, float]

# Implementation note: one step is a few dozen operations on 3-vectors, where numpy's per-call
# overhead (~1-2 us per small op on these machines) would dominate; the step therefore runs on
# Python floats and builds arrays only for its result. The only non-float call per substep is
# the closest-point query (libigl, ~12 us).


def osculating_arc(p: ArrayLike, n: ArrayLike, d: ArrayLike, kappa: float, s: float) -> Array:
    """End point of the arc of length ``s`` leaving ``p`` along unit tangent ``d`` on the
    osculating circle of normal curvature ``kappa`` (positive: bends against the normal ``n``).

    Uses ``sin(x)/kappa = s sinc(x)`` and ``(1 - cos x)/kappa = s sin(x/2) sinc(x/2)``,
    ``x = kappa s``, with ``sinc(x) = sin(x)/x`` (1 at 0), so ``kappa = 0`` is no special case."""
    return np.array(_arc(*_f3(p), *_f3(n), *_f3(d), float(kappa), float(s)))


def _arc(
    px: float, py: float, pz: float, nx: float, ny: float, nz: float,
    dx: float, dy: float, dz: float, kappa: float, s: float,
) -> Vec3:  # fmt: skip
    """:func:`osculating_arc` on floats."""
    x = kappa * s
    along = s * _sinc(x)
    across = s * math.sin(0.5 * x) * _sinc(0.5 * x)
    return (
        px + along * dx - across * nx,
        py + along * dy - across * ny,
        pz + along * dz - across * nz,
    )


def _sinc(x: float) -> float:
    """Unnormalized sinc, ``sin(x)/x``; series below 1e-4 (error < 1e-17)."""
    return 1.0 - x * x / 6.0 if abs(x) < 1e-4 else math.sin(x) / x


def transport_frame(frame: ArrayLike, n_new: ArrayLike) -> Array:
    """Rotate ``frame`` (columns n, y, z) by the smallest rotation taking its normal to
    ``n_new``; re-orthonormalize so the result is exactly ``[n_new, y, n_new x y]``."""
    (n0, y0, _), (n1, y1, _), (n2, y2, _) = _rows3(frame)
    return _frame(*_transport((n0, n1, n2), (y0, y1, y2), *_f3(n_new)))


def _transport(n: Vec3, y: Vec3, mx: float, my: float, mz: float) -> tuple[Vec3, Vec3, Vec3]:
    """:func:`transport_frame` on floats: old normal ``n`` and tangent ``y``, new normal ``m``;
    returns the new columns ``(n, y, z)``."""
    nx, ny, nz = n
    yx, yy, yz = y
    c = nx * mx + ny * my + nz * mz
    kx, ky, kz = ny * mz - nz * my, nz * mx - nx * mz, nx * my - ny * mx  # axis = n x m
    sn = math.sqrt(kx * kx + ky * ky + kz * kz)
    if sn > 1e-12:
        kx, ky, kz = kx / sn, ky / sn, kz / sn
        # Rodrigues: R y = y c + (k x y) s + k (k.y)(1 - c)
        ky_ = (kx * yx + ky * yy + kz * yz) * (1.0 - c)
        yx, yy, yz = (
            yx * c + (ky * yz - kz * yy) * sn + kx * ky_,
            yy * c + (kz * yx - kx * yz) * sn + ky * ky_,
            yz * c + (kx * yy - ky * yx) * sn + kz * ky_,
        )
    # (normal reversed, c = -1: no unique smallest rotation; y is kept and projected)
    return _tangent_basis_f(mx, my, mz, (yx, yy, yz))


def _trace(
    surface: Surface,
    p: Vec3,
    n: Vec3,
    y: Vec3,
    z: Vec3,
    g0: float,
    g1: float,
    dt: float,
    face: int,
    max_turn: float,
    max_substeps: int,
) -> tuple[Vec3, Vec3, Vec3, Vec3, int]:
    """One tracer step on floats (see :func:`trace_geodesic_face`); needs ``|g| dt > 0``.

    :func:`_arc` and :func:`_transport` are inlined: a Python call costs ~0.3 us here."""
    speed = math.sqrt(g0 * g0 + g1 * g1)
    s_total = speed * dt
    # Direction in the tangent plane, carried along from substep to substep in (y, z).
    u0, u1 = g0 / speed, g1 / speed
    s_left = s_total
    px, py, pz = p
    nx, ny, nz = n
    yx, yy, yz = y
    zx, zy, zz = z
    normal_curvature, snap = surface._normal_curvature_f, surface._snap
    for _ in range(max_substeps):
        dx, dy, dz = yx * u0 + zx * u1, yy * u0 + zy * u1, yz * u0 + zz * u1
        kappa = normal_curvature(px, py, pz, face, dx, dy, dz)
        s = s_left
        if abs(kappa) * s > max_turn:
            s = max_turn / abs(kappa)
        x = kappa * s  # osculating arc (eq. 4)
        along = s * _sinc(x)
        across = s * math.sin(0.5 * x) * _sinc(0.5 * x)
        q = (
            px + along * dx - across * nx,
            py + along * dy - across * ny,
            pz + along * dz - across * nz,
        )
        px, py, pz, _, _, _, mx, my, mz, face, _ = snap(np.array((q,)))
        # transport: smallest rotation n -> m applied to y, then y projected and normalized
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
        else:  # y along the new normal (cannot happen for a turn below pi/2): a fresh basis
            (nx, ny, nz), (yx, yy, yz), (zx, zy, zz) = _tangent_basis_f(nx, ny, nz, None)
        s_left -= s
        if s_left <= 1e-15 * s_total:
            break
    return (px, py, pz), (nx, ny, nz), (yx, yy, yz), (zx, zy, zz), face


def trace_geodesic_face(
    surface: Surface,
    p: ArrayLike,
    frame: ArrayLike,
    g_dot: ArrayLike,
    dt: float,
    face: int | None = None,
    max_turn: float = 0.2,
    max_substeps: int = 32,
) -> tuple[Array, Array, int]:
    """One tracer step (paper eq. 4); returns ``(p_new, frame_new, face_new)``.

    ``p`` is on the surface with outward-normal frame ``frame`` (columns n, y, z, body
    coordinates); ``g_dot`` is the geodesic velocity in the frame's (y, z) basis. ``face`` is
    the face holding ``p`` when known (it saves one closest-point query; so does passing
    the ``p_new`` of the previous step on the same surface, see ``Surface._face_of``)."""
    p = np.asarray(p, dtype=float)
    frame = np.asarray(frame, dtype=float)
    g0, g1 = _f2(g_dot)
    pf = _f3(p)
    if face is None:
        face = surface._face_of(*pf)
    if math.sqrt(g0 * g0 + g1 * g1) * dt <= 0.0:
        return p, frame, face
    (n0, y0, z0), (n1, y1, z1), (n2, y2, z2) = _rows3(frame)
    q, n, y, z, face = _trace(
        surface, pf, (n0, n1, n2), (y0, y1, y2), (z0, z1, z2), g0, g1, dt, face,
        max_turn, max_substeps,
    )  # fmt: skip
    return np.array(q), _frame(n, y, z), face


def _frame(n: Vec3, y: Vec3, z: Vec3) -> Array:
    """3x3 array with columns ``n, y, z`` (flat then reshaped: the fastest construction)."""
    return np.array((n[0], y[0], z[0], n[1], y[1], z[1], n[2], y[2], z[2])).reshape(3, 3)


def trace_geodesic(
    surface: Surface, p: ArrayLike, frame: ArrayLike, g_dot: ArrayLike, dt: float
) -> tuple[Array, Array]:
    """``trace_geodesic(p, g_dot dt)`` of paper eq. 4: ``(p_new, frame_new)``."""
    p_new, frame_new, _ = trace_geodesic_face(surface, p, frame, g_dot, dt)
    return p_new, frame_new
