"""Contact estimation in the loop: body surfaces, closest points and the action points.

For each finger body (with the bodies welded to it) and for the object, a triangle surface
of the shape Drake uses for contact (the hull of a mesh, or the primitive) in the body
frame. In contact they give the GCF origins (the surface points closest to the centre of
pressure, Methods B), and two complementary filters per finger (eqs. 4-6) track the
impedance controller's action point ``C1`` on the finger and ``C0`` on the object.

By default (``fast=True``) the closest points and the filter periods run as compiled kernels
(:mod:`hom.estimation.kernels`: one call per closest point, one per finger and period, the
filters' states as float vectors); ``fast=False`` is the reference path on
:class:`~hom.estimation.filter.ComplementaryFilter` objects and libigl's AABB trees. Both give
the same estimates to rounding (``tests/estimation/test_estimation_kernels.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hom.estimation import kernels as ek
from hom.estimation.filter import ComplementaryFilter
from hom.estimation.kinematics import roll_slide_gdot
from hom.geometry.body_surface import body_surface
from hom.sim.scene import SceneInfo
from hom.spatial import inv_T


@dataclass(frozen=True)
class FilterGains:
    """Complementary filter gains ``k_min``, ``k_max`` (1/s) and ``α`` (m/s), eq. 6."""

    k_min: float = 40.0
    k_max: float = 200.0
    alpha: float = 0.02


class ContactEstimator:
    """Closest points on the finger and object surfaces, and the action-point filters."""

    def __init__(self, sim: SceneInfo, fingers: list[int], gains: FilterGains | None = None,
                 target_edge: float = 0.002, fast: bool = True):
        plant, sg = sim.plant, sim.scene_graph
        inspector = sg.model_inspector()
        self.gains = gains or FilterGains()
        self.finger_surface = {}
        for k in fingers:
            body = plant.GetBodyByName(sim.fingers[k - 1].body_name, sim.hand)
            bodies = [b for b in plant.GetBodiesWeldedTo(body) if b.model_instance() == sim.hand
                      and plant.GetCollisionGeometriesForBody(b)]
            self.finger_surface[k] = body_surface(plant, inspector, bodies, body, target_edge)
        obj = sim.object_body
        own = sim.obj_spec.surface()  # a non-convex object brings its own (true) surface
        self.object_surface = own if own is not None else \
            body_surface(plant, inspector, [obj], obj, target_edge)
        self._setup(fast)

    @classmethod
    def from_surfaces(cls, finger_surface: dict, object_surface, gains: FilterGains | None = None,
                      fast: bool = True) -> ContactEstimator:
        """An estimator on given surfaces (finger number -> Surface; the object's), no scene."""
        self = cls.__new__(cls)
        self.gains = gains or FilterGains()
        self.finger_surface = dict(finger_surface)
        self.object_surface = object_surface
        self._setup(fast)
        return self

    def _setup(self, fast: bool) -> None:
        self.filters: dict[int, tuple[ComplementaryFilter, ComplementaryFilter]] = {}
        self.fast = fast
        if fast:
            self._finger_arrays = {k: ek.surface_arrays(s) for k, s in self.finger_surface.items()}
            self._object_arrays = ek.surface_arrays(self.object_surface)
            # [k_min, k_max, alpha, max_turn, max_substeps, damping]: ComplementaryFilter's
            # and roll_slide_gdot's defaults
            g = self.gains
            self._kernel_gains = np.array([g.k_min, g.k_max, g.alpha, 0.2, 32.0, 1e-2])
            self._states: dict[int, tuple[np.ndarray, np.ndarray]] = {}
            self._warm_up()

    def _warm_up(self) -> None:
        """Load (or compile, once per machine) the kernels now, not in the first contact."""
        if not self.finger_surface:
            return
        k = next(iter(self.finger_surface))
        X, p = np.eye(4), np.zeros(3)
        p1, p0 = self.closest_points(k, p, X, X)
        n = np.array([1.0, 0.0, 0.0])
        self.contact_frame(k, p, n, X, X)
        self.start(k, p1, p0, X, X, n)
        self.step(k, np.zeros(2), np.zeros(2), p1, p0, X, X, 0.002)
        self.contact_step(k, p, n, np.zeros(2), np.zeros(2), X, X, 0.002)
        self.stop(k)

    # -------------------------------------------------------------- closest points
    def closest_points(self, k: int, p_W: np.ndarray, X_WB1: np.ndarray, X_WB0: np.ndarray):
        """World points on finger ``k``'s surface and on the object's, closest to ``p_W``."""
        if self.fast:
            p_W = np.array(p_W, float)
            p1, p0 = np.empty(3), np.empty(3)
            ek.closest_world(p_W, _c(X_WB1), *self._finger_arrays[k], p1)
            ek.closest_world(p_W, _c(X_WB0), *self._object_arrays, p0)
            return p1, p0
        p1 = _closest_world(self.finger_surface[k], p_W, X_WB1)
        p0 = _closest_world(self.object_surface, p_W, X_WB0)
        return p1, p0

    def contact_frame(self, k: int, cop_W: np.ndarray, nrm_W: np.ndarray, X_WB1: np.ndarray,
                      X_WB0: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The GCF origins and normal in contact (Methods B): ``(p1, p0, n1)``, world frame.

        The points of finger ``k``'s surface and of the object's closest to the centre of
        pressure ``cop_W``; the normal points from the CoP to the finger's point, or is the
        contact surface's (``-nrm_W``, ``nrm_W`` out of the object) at (near) zero
        penetration or where the CoP's offset points against it. The fast path is one
        compiled call (:func:`hom.estimation.kernels.contact_frame`), to the bit the same.
        """
        if self.fast:
            out = np.empty((3, 3))
            ek.contact_frame(np.asarray(cop_W, float), np.asarray(nrm_W, float), _c(X_WB1),
                             _c(X_WB0), *self._finger_arrays[k], *self._object_arrays, out)
            return out[0], out[1], out[2]
        p1, p0 = self.closest_points(k, cop_W, X_WB1, X_WB0)
        n_s = -np.asarray(nrm_W, float)
        d1 = p1 - cop_W
        nd = float(np.linalg.norm(d1))
        n1 = d1 / nd if nd > ek.MIN_NORMAL_OFFSET else n_s
        if n1 @ n_s < 0.0:  # numerical edge: keep the finger's normal inward
            n1 = n_s
        return p1, p0, n1

    # -------------------------------------------------------------- action points
    def start(self, k: int, p_L1_W, p_L0_W, X_WB1, X_WB0, y_hint_W) -> None:
        """Start finger ``k``'s filters at the measured GCF origins (contact made)."""
        g = self.gains
        if self.fast:
            st1, st0 = np.empty(ek.STATE_SIZE), np.empty(ek.STATE_SIZE)
            hint = np.asarray(y_hint_W, float)
            fa, oa = self._finger_arrays[k], self._object_arrays
            ek.filter_reset(st1, _to_body(X_WB1, p_L1_W), X_WB1[:3, :3].T @ hint, True,
                            *fa, g.k_min)
            ek.filter_reset(st0, _to_body(X_WB0, p_L0_W), X_WB0[:3, :3].T @ hint, True,
                            *oa, g.k_min)
            self._states[k] = (st1, st0)
            return
        f1 = ComplementaryFilter(self.finger_surface[k], g.k_min, g.k_max, g.alpha,
                                 p0=_to_body(X_WB1, p_L1_W), y_hint=X_WB1[:3, :3].T @ y_hint_W)
        f0 = ComplementaryFilter(self.object_surface, g.k_min, g.k_max, g.alpha,
                                 p0=_to_body(X_WB0, p_L0_W), y_hint=X_WB0[:3, :3].T @ y_hint_W)
        self.filters[k] = (f1, f0)

    def stop(self, k: int) -> None:
        """Contact lost: forget finger ``k``'s estimates."""
        self.filters.pop(k, None)
        if self.fast:
            self._states.pop(k, None)

    def active(self, k: int) -> bool:
        return k in (self._states if self.fast else self.filters)

    def action_points(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Finger ``k``'s current estimates in the bodies: ``(p_B1C1, frame_1, p_B0C0,
        frame_0)`` (frames: columns n, y, z)."""
        if self.fast:
            st1, st0 = self._states[k]
            return st1[:3].copy(), st1[3:12].reshape(3, 3).copy(), st0[:3].copy(), \
                st0[3:12].reshape(3, 3).copy()
        f1, f0 = self.filters[k]
        return f1.p_BC.copy(), f1.frame.copy(), f0.p_BC.copy(), f0.frame.copy()

    def step(self, k: int, v_roll_ref, v_slide_ref, p_L1_W, p_L0_W, X_WB1, X_WB0, dt: float):
        """One filter period (eqs. 4-6); returns ``C1``'s world position and normal.

        ``ġ_ref`` comes from roll-slide contact kinematics with the surface Jacobians at the
        current estimates; the measured GCF origins correct the estimates.
        """
        if self.fast:
            st1, st0 = self._states[k]
            out = np.empty(9)
            fa, oa = self._finger_arrays[k], self._object_arrays
            # (copies: writable C arrays, the kernels' one signature; commands' are read-only)
            ek.estimator_step(st1, st0, _c(X_WB1), _c(X_WB0), np.array(p_L1_W, float),
                              np.array(p_L0_W, float), np.array(v_roll_ref, float),
                              np.array(v_slide_ref, float), dt, self._kernel_gains,
                              *fa, *oa, out)
            return out[0:3], out[3:6], out[6:9]
        f1, f0 = self.filters[k]
        T_WC1 = X_WB1 @ f1.T_BC
        T_WC0 = X_WB0 @ f0.T_BC
        T_C1C0 = inv_T(T_WC1) @ T_WC0
        g0, g1 = roll_slide_gdot(f0.curvature_tensor(), f1.curvature_tensor(), T_C1C0,
                                 v_roll_ref, v_slide_ref)
        f1.step(g1, _to_body(X_WB1, p_L1_W), dt)
        f0.step(g0, _to_body(X_WB0, p_L0_W), dt)
        c1_W = X_WB1[:3, :3] @ f1.p_BC + X_WB1[:3, 3]
        n1_W = X_WB1[:3, :3] @ f1.frame[:, 0]
        c0_W = X_WB0[:3, :3] @ f0.p_BC + X_WB0[:3, 3]
        return c1_W, n1_W, c0_W

    def contact_step(self, k: int, cop_W: np.ndarray, nrm_W: np.ndarray, v_roll_ref,
                     v_slide_ref, X_WB1: np.ndarray, X_WB0: np.ndarray, dt: float):
        """:meth:`contact_frame`, then :meth:`step` on the GCF origins it gives, for finger
        ``k`` whose filters run (:meth:`active`): ``(p1, p0, n1, C1, n_C1)``, world frame.
        The fast path is one compiled call (:func:`hom.estimation.kernels.contact_step`),
        the two methods' arithmetic to the bit."""
        if not self.fast:
            p1, p0, n1 = self.contact_frame(k, cop_W, nrm_W, X_WB1, X_WB0)
            c1, nc1, _ = self.step(k, v_roll_ref, v_slide_ref, p1, p0, X_WB1, X_WB0, dt)
            return p1, p0, n1, c1, nc1
        st1, st0 = self._states[k]
        out = np.empty((6, 3))
        ek.contact_step(st1, st0, np.asarray(cop_W, float), np.asarray(nrm_W, float),
                        _c(X_WB1), _c(X_WB0), np.array(v_roll_ref, float),
                        np.array(v_slide_ref, float), dt, self._kernel_gains,
                        *self._finger_arrays[k], *self._object_arrays, out)
        return out[0], out[1], out[2], out[3], out[4]


def _c(X: np.ndarray) -> np.ndarray:
    """A pose as a C-ordered float array (the kernels' one signature)."""
    return np.ascontiguousarray(X, dtype=np.float64)


def _to_body(X_WB: np.ndarray, p_W) -> np.ndarray:
    return X_WB[:3, :3].T @ (np.asarray(p_W, float) - X_WB[:3, 3])


def _closest_world(surface, p_W, X_WB: np.ndarray) -> np.ndarray:
    hit = surface.closest_point(_to_body(X_WB, p_W))
    return X_WB[:3, :3] @ hit.point + X_WB[:3, 3]
