"""Complementary filter for the impedance controller's action point (paper eqs. 4-6).

For body j (0 = object, 1 = finger body) the state is ``p_BC``, the origin of ``{C_j}`` on the
body's surface in body coordinates, with its frame (columns n, y, z; n the outward normal).
Each step

    g_dot = g_dot_ref + k_j E (p_BL - p_BC)                                     (eq. 5)
    k_j   = k_min + (k_max - k_min) (1 - exp(-3 |g_dot_ref| / alpha))          (eq. 6)
    p_BC  <- trace_geodesic(p_BC, g_dot dt)                                     (eq. 4)

with ``E = [y z]^T`` taking the two tangent components, in C's basis, of the measured GCF
origin's offset ``p_BL - p_BC``. ``g_dot_ref`` comes from the roll-slide contact kinematics
(:func:`hom.estimation.kinematics.roll_slide_gdot`) in C's (y, z) basis; the curvature it needs
at C is :meth:`ComplementaryFilter.curvature_tensor`. Small reference speeds give the small gain
``k_min`` (smooth action point); above ``alpha`` the gain exceeds 95% of ``k_max`` (the
estimate stays near the instantaneous contact point).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hom.estimation.geodesic import _frame, _trace
from hom.estimation.surface import Surface, _f2, _f3, tangent_basis

__all__ = ["ComplementaryFilter", "filter_gain"]

Array = NDArray[np.float64]


def filter_gain(speed_ref: float, k_min: float, k_max: float, alpha: float) -> float:
    """Gain schedule of paper eq. 6 for the reference geodesic speed ``|g_dot_ref|`` (m/s)."""
    return k_min + (k_max - k_min) * (1.0 - math.exp(-3.0 * speed_ref / alpha))


class ComplementaryFilter:
    """Action-point estimate ``{C_j}`` on one body's surface (paper eqs. 4-6).

    ``k_min``, ``k_max`` in 1/s; ``alpha`` in m/s (geodesic speed threshold); ``max_turn``
    (rad) and ``max_substeps`` split a tracer step as in :func:`trace_geodesic_face`."""

    def __init__(
        self,
        surface: Surface,
        k_min: float,
        k_max: float,
        alpha: float,
        p0: ArrayLike | None = None,
        y_hint: ArrayLike | None = None,
        *,
        max_turn: float = 0.2,
        max_substeps: int = 32,
    ) -> None:
        if not (0.0 <= k_min <= k_max) or alpha <= 0.0:
            raise ValueError("need 0 <= k_min <= k_max and alpha > 0")
        self.surface = surface
        self.k_min, self.k_max, self.alpha = float(k_min), float(k_max), float(alpha)
        self.max_turn, self.max_substeps = float(max_turn), int(max_substeps)
        self.p_BC: Array = np.zeros(3)
        self.frame: Array = np.eye(3)
        self.face: int = 0
        self.gain: float = self.k_min
        self.reset(surface.vertices[surface.faces[0, 0]] if p0 is None else p0, y_hint)

    def reset(self, p: ArrayLike, y_hint: ArrayLike | None = None) -> Array:
        """Put C at the surface point closest to ``p``; its y axis is ``y_hint`` projected on
        the tangent plane (an arbitrary tangent without a hint). Returns ``p_BC``."""
        hit = self.surface.closest_point(p)
        self.p_BC, self.face = hit.point, hit.face
        self.frame = tangent_basis(hit.normal, y_hint)
        return self.p_BC

    @property
    def T_BC(self) -> Array:
        """4x4 pose of ``{C}`` in the body frame."""
        T = np.eye(4)
        T[:3, :3] = self.frame
        T[:3, 3] = self.p_BC
        return T

    def curvature_tensor(self) -> Array:
        """2x2 curvature tensor K at C in C's (y, z) basis (input to the surface Jacobian)."""
        return self.surface.curvature_tensor(self.p_BC, self.face, self.frame)

    def step(self, g_dot_ref: ArrayLike, p_BL_measured: ArrayLike, dt: float) -> Array:
        """Advance one control period ``dt`` (paper eqs. 4-6); returns the new ``p_BC``.

        Plain float arithmetic around one tracer step (:func:`trace_geodesic_face`)."""
        r0, r1 = _f2(g_dot_ref)
        self.gain = k = filter_gain(
            math.sqrt(r0 * r0 + r1 * r1), self.k_min, self.k_max, self.alpha
        )
        lx, ly, lz = _f3(p_BL_measured)
        px, py, pz = self.p_BC.tolist()
        (n0, y0, z0), (n1, y1, z1), (n2, y2, z2) = self.frame.tolist()
        ox, oy, oz = lx - px, ly - py, lz - pz
        g0 = r0 + k * (y0 * ox + y1 * oy + y2 * oz)  # eq. 5: E = [y z]^T
        g1 = r1 + k * (z0 * ox + z1 * oy + z2 * oz)
        if math.sqrt(g0 * g0 + g1 * g1) * dt <= 0.0:
            return self.p_BC
        q, n, y, z, self.face = _trace(
            self.surface, (px, py, pz), (n0, n1, n2), (y0, y1, y2), (z0, z1, z2), g0, g1, dt,
            self.face, self.max_turn, self.max_substeps,
        )  # fmt: skip
        self.p_BC = np.array(q)
        self.frame = _frame(n, y, z)
        return self.p_BC
