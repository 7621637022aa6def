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

from hom.estimation.surface import Surface, cross3, tangent_basis

__all__ = ["osculating_arc", "transport_frame", "trace_geodesic", "trace_geodesic_face"]

Array = NDArray[np.float64]


def osculating_arc(p: Array, n: Array, d: Array, kappa: float, s: float) -> Array:
    """End point of the arc of length ``s`` leaving ``p`` along unit tangent ``d`` on the
    osculating circle of normal curvature ``kappa`` (positive: bends against the normal ``n``).

    Uses ``sin(x)/kappa = s sinc(x)`` and ``(1 - cos x)/kappa = s sin(x/2) sinc(x/2)``,
    ``x = kappa s``, with ``sinc(x) = sin(x)/x`` (1 at 0), so ``kappa = 0`` is no special case."""
    x = kappa * s
    along = s * _sinc(x)
    across = s * math.sin(0.5 * x) * _sinc(0.5 * x)
    return p + along * d - across * n


def _sinc(x: float) -> float:
    """Unnormalized sinc, ``sin(x)/x``; series below 1e-4 (error < 1e-17)."""
    return 1.0 - x * x / 6.0 if abs(x) < 1e-4 else math.sin(x) / x


def transport_frame(frame: Array, n_new: Array) -> Array:
    """Rotate ``frame`` (columns n, y, z) by the smallest rotation taking its normal to
    ``n_new``; re-orthonormalize so the result is exactly ``[n_new, y, n_new x y]``."""
    n = frame[:, 0]
    c = float(n @ n_new)
    axis = cross3(n, n_new)
    sn = math.sqrt(axis @ axis)
    y = frame[:, 1]
    if sn > 1e-12:
        k = axis / sn
        # Rodrigues: R y = y c + (k x y) s + k (k.y)(1 - c)
        y = y * c + cross3(k, y) * sn + k * (k @ y) * (1.0 - c)
    # (normal reversed, c = -1: no unique smallest rotation; y is kept and projected)
    return tangent_basis(n_new, y)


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
    the face holding ``p`` when known (it saves one closest-point query)."""
    p = np.asarray(p, dtype=float)
    frame = np.asarray(frame, dtype=float)
    g_dot = np.asarray(g_dot, dtype=float)
    speed = math.sqrt(g_dot @ g_dot)
    if face is None:
        face = surface.closest_point(p).face
    s_total = speed * dt
    if s_total <= 0.0:
        return p, frame, face
    # Direction in the tangent plane, carried along from substep to substep in (y, z).
    u = g_dot / speed
    s_left = s_total
    for _ in range(max_substeps):
        d = frame[:, 1:3] @ u
        kappa = surface.normal_curvature(p, face, d)
        s = s_left
        if abs(kappa) * s > max_turn:
            s = max_turn / abs(kappa)
        p_arc = osculating_arc(p, frame[:, 0], d, kappa, s)
        hit = surface.closest_point(p_arc)
        frame = transport_frame(frame, hit.normal)
        p, face = hit.point, hit.face
        s_left -= s
        if s_left <= 1e-15 * s_total:
            break
    return p, frame, face


def trace_geodesic(
    surface: Surface, p: ArrayLike, frame: ArrayLike, g_dot: ArrayLike, dt: float
) -> tuple[Array, Array]:
    """``trace_geodesic(p, g_dot dt)`` of paper eq. 4: ``(p_new, frame_new)``."""
    p_new, frame_new, _ = trace_geodesic_face(surface, p, frame, g_dot, dt)
    return p_new, frame_new
