"""A parametric precision screwdriver: the non-convex tool of the paper's fourth experiment.

The paper (Results D, Fig. 1) picks up, loads and wields a precision screwdriver: it lies on
the table, is pinched by fingers 1 and 3, swings to vertical, is pressed down on its swivel cap
by finger 2 and turned about its long axis. This module builds that object from a few
dimensions (:class:`ScrewdriverSpec`; the defaults give a 131 mm, ~13 g screwdriver):

* a **flat blade tip**: the shaft's circle clipped by two planes that close from the shaft
  diameter to ``tip_thickness`` at the blade end (a ground wedge, ``tip_length`` long; its
  width stays the shaft's diameter);
* a thin **steel shaft**;
* a **fluted handle**: a short conical nose, then a cylinder with ``n_flutes`` shallow
  sinusoidal flutes (crests at the handle radius, grooves ``flute_depth`` deeper), the flutes
  fading in along the nose;
* a **swivel cap** at the back: a short cylinder no wider than the flute grooves with a
  rounded top edge (a torus fillet) and a flat top, the face finger 2 presses on. It is part of
  the same rigid body.

Body frame B: origin at the centre of the blade end, z along the long axis from the tip to the
cap; the blade's flat faces are normal to ±y; a flute crest lies on +x.

:meth:`ScrewdriverSpec.mesh` is one closed, outward, evenly tessellated triangle mesh of the
whole tool: rings along the axis (spacing about ``edge_length``) joined by quad strips, or by
an angle-ordered zipper where two rings differ in vertex count, with a strip across the blade
end and a fan at the cap's centre. The contact estimator (paper Methods C, eqs. 4-6) reads
closest points, normals and libigl curvature off it (:meth:`surface`); Drake touches the
CoACD convex parts of it (:meth:`convex_parts`, :mod:`hom.geometry.convex_parts`) as compliant
hydroelastic ``Convex`` shapes (:meth:`register`), cut into slabs at most ``part_aspect`` times
as long as wide: Drake's pressure field in a ``Convex`` rises from its faces to its centroid,
so an uncut 60 mm shaft part would let the blade sink ~2 mm into the table under 1 N. The
steel parts get a stiffer modulus than the plastic ones for the same reason (blade on the
table under 1 N: 0.04 mm). Mass properties come from the same solids with steel (tip, shaft
and the shaft's end inserted in the handle) and plastic (handle, cap) densities.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from functools import cached_property
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from hom.cache import content_key, entry_dir, write_atomic
from hom.errors import HomError

__all__ = ["ScrewdriverSpec", "MassProperties"]

Array = NDArray[np.float64]
Faces = NDArray[np.int64]

VERSION = "1"  # bump when the mesh construction changes (it keys the cached files)
HANDLE_RGBA = (0.85, 0.27, 0.10, 1.0)  # red-orange
# Tessellation floors for libigl's curvature fit (two-ring quadrics, DESIGN.md): at least
# MIN_AROUND vertices around any ring (a 16-gon reads a 1.5 mm shaft's curvature ~14 % high,
# a 24-gon ~5 %) and FLUTE_VERTICES per flute period.
MIN_AROUND = 24
FLUTE_VERTICES = 12


@dataclass(frozen=True)
class MassProperties:
    """Mass (kg), centre of mass (body frame, m) and inertia about the COM (kg m^2)."""

    mass: float
    com: Array
    inertia_about_com: Array


@dataclass(frozen=True)
class ScrewdriverSpec:
    """A precision screwdriver (SI units; see the module docstring for the shape and frame).

    Lengths along the axis add up: ``tip_length + shaft_length + handle_length + cap_length``.
    ``handle_length`` includes the nose; ``shaft_insert_length`` is the part of the steel shaft
    hidden inside the handle (it only changes the mass properties).
    """

    name: str = "screwdriver"
    tip_length: float = 0.005
    tip_thickness: float = 0.0006
    shaft_diameter: float = 0.003
    shaft_length: float = 0.055
    shaft_insert_length: float = 0.020
    handle_diameter: float = 0.012
    handle_length: float = 0.065
    nose_diameter: float = 0.006
    nose_length: float = 0.005
    n_flutes: int = 6
    flute_depth: float = 0.0004
    # nearly as wide as the flute grooves, with a small fillet: a flat top 5 mm in radius,
    # where the pads of fingers 2 that cannot reach the centre land (4-5 mm off the axis on
    # wuji and custom_a); on the rim of a 10.5 mm cap with a 1.5 mm fillet their press
    # pushed the standing tool over
    cap_diameter: float = 0.011
    cap_length: float = 0.006
    cap_fillet: float = 0.0005
    plastic_density: float = 1150.0  # kg/m^3 (cellulose acetate / ABS)
    steel_density: float = 7850.0
    friction: float = 1.0
    hydroelastic_modulus: float = 5.0e6  # Pa, the plastic handle and cap
    steel_hydroelastic_modulus: float = 1.0e8  # Pa, the shaft and blade
    resolution_hint: float = 0.002  # m (Drake's compliant hydroelastic hint)
    edge_length: float = 0.001  # target edge of mesh(), m
    coacd_threshold: float = 0.02  # CoACD concavity threshold (fraction of the size)
    max_parts: int = -1  # CoACD's limit on the number of parts (-1: none)
    part_aspect: float = 2.0  # convex parts are cut to at most this length / width
    # Drake's contact parts: the convex parts with the vertices their shape does not need
    # dropped, the surface kept within this distance (hom.geometry.hull_simplify); 0 (the
    # default) keeps the CoACD hulls as they are. Fewer faces make fewer contact polygons and
    # a cheaper plant step (the screwdriver's: 1.15x at 20 um, 1.4x at 50 um), but a coarser
    # contact patch (one SAP quadrature point per polygon): at 20 and 50 um three of the four
    # hands failed the screwdriver's checks (README, "Speed"), so the experiments keep 0.
    contact_tolerance: float = 0.0  # m

    def __post_init__(self) -> None:
        _validate(self)

    # ------------------------------------------------------------------ derived sizes
    @property
    def length(self) -> float:
        """Overall length, blade end to cap top (m)."""
        return self.tip_length + self.shaft_length + self.handle_length + self.cap_length

    @property
    def z_handle(self) -> float:
        """Body z of the handle's front face (where the visible shaft ends)."""
        return self.tip_length + self.shaft_length

    @property
    def z_cap(self) -> float:
        """Body z of the cap's front face (the handle's back end)."""
        return self.z_handle + self.handle_length

    # ------------------------------------------------------------------ geometry
    def mesh(self) -> tuple[Array, Faces]:
        """The whole screwdriver as one closed, outward triangle mesh ``(V, F)`` in B (m)."""
        return self._mesh.V.copy(), self._mesh.F.copy()

    @cached_property
    def _mesh(self) -> _RingMesh:
        return _build_mesh(self)

    def convex_parts(self) -> list[tuple[Array, Faces]]:
        """Convex hulls (outward faces, body frame) of a CoACD decomposition of :meth:`mesh`
        cut to ``part_aspect``, ordered from the tip; CoACD runs once (~8 s), then the user
        cache answers."""
        return [(V.copy(), F.copy()) for V, F in self._parts]

    @cached_property
    def _parts(self) -> list[tuple[Array, Faces]]:
        from hom.geometry.convex_parts import convex_decomposition, split_long_parts

        V, F = self._mesh.V, self._mesh.F
        parts = convex_decomposition(V, F, threshold=self.coacd_threshold,
                                     max_parts=self.max_parts)
        return split_long_parts(parts, self.part_aspect, axis=(0.0, 0.0, 1.0))

    def contact_parts(self) -> list[tuple[Array, Faces]]:
        """The convex parts as Drake touches them: :meth:`convex_parts` simplified to
        ``contact_tolerance`` (:func:`hom.geometry.hull_simplify.simplified_parts`)."""
        return [(V.copy(), F.copy()) for V, F in self._contact_parts]

    @cached_property
    def _contact_parts(self) -> list[tuple[Array, Faces]]:
        from hom.geometry.hull_simplify import simplified_parts

        return simplified_parts(self._parts, float(self.contact_tolerance))

    def part_is_steel(self) -> list[bool]:
        """For each convex part: does it lie in front of the handle (blade and shaft)?"""
        return [bool(V[:, 2].mean() < self.z_handle) for V, _ in self._parts]

    def surface(self):
        """A new :class:`hom.estimation.surface.Surface` of :meth:`mesh` (curvature by libigl,
        ~0.13 s for its 16k faces). Not kept on the spec: the run that asks owns it and drops
        it (its libigl tree) when it closes."""
        from hom.estimation.surface import Surface

        return Surface(self._mesh.V, self._mesh.F)

    # ------------------------------------------------------------------ mass properties
    @cached_property
    def mass_properties(self) -> MassProperties:
        """Steel tip + shaft (+ the insert inside the handle) and plastic handle + cap."""
        return _mass_properties(self)

    @property
    def mass(self) -> float:
        return self.mass_properties.mass

    @property
    def com(self) -> Array:
        return self.mass_properties.com.copy()

    @property
    def inertia_about_com(self) -> Array:
        return self.mass_properties.inertia_about_com.copy()

    def spatial_inertia(self):
        """Drake ``SpatialInertia`` about the body origin Bo (the blade end), expressed in B."""
        from pydrake.multibody.tree import RotationalInertia, SpatialInertia

        mp = self.mass_properties
        I = mp.inertia_about_com  # noqa: E741
        rot = RotationalInertia(I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2])
        return SpatialInertia.MakeFromCentralInertia(mp.mass, mp.com, rot)

    # ------------------------------------------------------------------ Drake
    def register(self, plant, body, *, dissipation: float, relaxation_time: float) -> list:
        """Register the convex parts on ``body`` (before ``Finalize``) as compliant
        hydroelastic ``Convex`` collision geometries, and the full mesh as one visual; returns
        the collision ``GeometryId``s."""
        from pydrake.geometry import Convex, Mesh
        from pydrake.math import RigidTransform

        from hom.sim.materials import hydro_props

        files = self._drake_files()
        ids = []
        for i, (path, steel) in enumerate(zip(files["parts"], self.part_is_steel(), strict=True)):
            E = self.steel_hydroelastic_modulus if steel else self.hydroelastic_modulus
            props = hydro_props(E, self.friction, dissipation, relaxation_time,
                                resolution=self.resolution_hint)
            ids.append(plant.RegisterCollisionGeometry(
                body, RigidTransform(), Convex(str(path)), f"{self.name}_part{i}", props))
        plant.RegisterVisualGeometry(body, RigidTransform(), Mesh(str(files["visual"])),
                                     self.name, np.array(HANDLE_RGBA))
        return ids

    def geometry_key(self) -> str:
        """A content key of the geometry Drake and the estimator get: the mesh and its contact
        parts (:meth:`contact_parts`; with ``contact_tolerance`` 0 the convex parts). Caches
        of what is solved against the tool (its pregrasps) include it: the parameters alone
        miss a change in how the mesh is built."""
        return content_key("screwdriver-obj", VERSION, self._mesh.V.tobytes(),
                           self._mesh.F.tobytes(),
                           *[p.tobytes() for part in self._contact_parts for p in part])

    def _drake_files(self) -> dict:
        """OBJ files of the convex parts and of the visual mesh, in the user cache."""
        from hom.geometry.collision import write_obj

        parts = self._contact_parts
        V, F = self._mesh.V, self._mesh.F
        d = entry_dir("screwdriver", self.geometry_key())
        out: dict = {"parts": [], "visual": d / "visual.obj"}
        for i, (Vp, Fp) in enumerate(parts):
            path = d / f"part_{i:03d}.obj"
            if not path.is_file():
                write_atomic(path, lambda p, Vp=Vp, Fp=Fp: write_obj(p, Vp, Fp))
            out["parts"].append(path)
        if not out["visual"].is_file():
            N = self._mesh.vertex_normals()
            write_atomic(out["visual"], lambda p: _write_obj_normals(p, V, F, N))
        return out

    # ------------------------------------------------------------------ poses
    def rest_pose(self, table_z: float = 0.0):
        """Lying on the table: B's z (tip -> cap) along world -x, so the tip points to +x; a
        flute groove faces straight down (the lowest, so stable, way for a fluted handle to
        lie: on the groove's two flanks); the lowest mesh point on ``table_z``; the COM at
        world x = y = 0."""
        from pydrake.math import RigidTransform, RotationMatrix

        R = self._rest_rotation()
        V = self._hull_vertices @ R.T
        com_W = R @ self.mass_properties.com
        p = np.array([-com_W[0], -com_W[1], table_z - V[:, 2].min()])
        return RigidTransform(RotationMatrix(R), p)

    def _rest_rotation(self) -> Array:
        n = self.n_flutes
        th = math.pi / n if n > 0 else 0.0
        u = np.array([math.cos(th), math.sin(th), 0.0])  # groove direction in B
        ez = np.array([0.0, 0.0, 1.0])
        B = np.column_stack((u, ez, np.cross(u, ez)))
        W = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]).T  # -z, -x, y
        return W @ B.T

    def lowest_point_z(self, X_WO) -> float:
        """The lowest world height of the screwdriver at pose ``X_WO`` (4x4 or RigidTransform),
        exact for the mesh (the minimum over its convex hull's vertices)."""
        X = X_WO.GetAsMatrix4() if hasattr(X_WO, "GetAsMatrix4") else np.asarray(X_WO)
        return float((self._hull_vertices @ X[2, :3]).min() + X[2, 3])

    @cached_property
    def _hull_vertices(self) -> Array:
        from scipy.spatial import ConvexHull

        V = self._mesh.V
        return V[ConvexHull(V).vertices]

    def to_dict(self) -> dict:
        """The parameters as a plain dict (name first), for recordings."""
        return asdict(self)


# ---------------------------------------------------------------------- validation
def _validate(s: ScrewdriverSpec) -> None:
    def bad(param: str, why: str, fix: str) -> HomError:
        return HomError(f"ScrewdriverSpec.{param}: {why}; {fix}")

    for f in fields(s):
        v = getattr(s, f.name)
        if f.name in ("name", "n_flutes", "max_parts", "contact_tolerance"):
            continue
        if not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
            raise bad(f.name, f"must be a positive finite number, got {v!r}",
                      "give a value > 0 (SI units: metres, kg/m^3, Pa)")
    if not isinstance(s.name, str) or not s.name:
        raise bad("name", f"must be a non-empty string, got {s.name!r}", "name the object")
    if not isinstance(s.n_flutes, int) or s.n_flutes < 0:
        raise bad("n_flutes", f"must be an integer >= 0, got {s.n_flutes!r}",
                  "use 0 for a smooth handle, or 6-8 flutes")
    tol = s.contact_tolerance
    if not isinstance(tol, int | float) or not math.isfinite(tol) or tol < 0:
        raise bad("contact_tolerance", f"must be a finite distance >= 0, got {tol!r}",
                  "give metres, e.g. 5e-5, or 0 to keep the convex parts as they are")
    if not isinstance(s.max_parts, int) or (s.max_parts < 1 and s.max_parts != -1):
        raise bad("max_parts", f"must be -1 (no limit) or >= 1, got {s.max_parts!r}",
                  "use -1 or a part count")
    R = s.handle_diameter / 2
    if s.shaft_diameter >= s.nose_diameter:
        raise bad("shaft_diameter", f"{s.shaft_diameter} is not narrower than the handle's nose "
                  f"({s.nose_diameter})", "make the shaft thinner or nose_diameter larger")
    if s.nose_diameter > s.handle_diameter:
        raise bad("nose_diameter", f"{s.nose_diameter} is wider than the handle "
                  f"({s.handle_diameter})", "make it at most handle_diameter")
    if s.tip_thickness >= s.shaft_diameter:
        raise bad("tip_thickness", f"{s.tip_thickness} is not thinner than the shaft "
                  f"({s.shaft_diameter})", "a flat blade is thinner than the shaft")
    if s.flute_depth >= 0.25 * R:
        raise bad("flute_depth", f"{s.flute_depth} is more than a quarter of the handle radius",
                  "use shallow flutes (a few tenths of a millimetre)")
    groove = R - (s.flute_depth if s.n_flutes > 0 else 0.0)
    if s.cap_diameter / 2 >= groove:
        raise bad("cap_diameter", f"{s.cap_diameter} is not narrower than the handle at the "
                  f"bottom of its flutes ({2 * groove:.6g})",
                  "make the cap a little narrower than handle_diameter - 2 * flute_depth")
    if s.nose_length >= s.handle_length:
        raise bad("nose_length", f"{s.nose_length} is not shorter than the handle "
                  f"({s.handle_length})", "shorten the nose or lengthen the handle")
    if s.shaft_insert_length > s.handle_length:
        raise bad("shaft_insert_length", f"{s.shaft_insert_length} is longer than the handle "
                  f"({s.handle_length})", "the shaft's hidden end must fit in the handle")
    if s.cap_fillet >= min(s.cap_length, s.cap_diameter / 2):
        raise bad("cap_fillet", f"{s.cap_fillet} does not fit the cap (length {s.cap_length}, "
                  f"radius {s.cap_diameter / 2})", "use a smaller fillet radius")
    if s.edge_length > min(s.shaft_diameter, s.tip_length):
        raise bad("edge_length", f"{s.edge_length} is coarser than the shaft and tip",
                  "use about 1 mm (0.001) or finer")


# ---------------------------------------------------------------------- the ring mesh
@dataclass
class _RingMesh:
    V: Array
    F: Faces
    split_ring: Array  # vertex indices of the shaft ring at the handle's front face
    n_steel_faces: int  # faces [0, n) are the tip and shaft, the rest handle and cap

    def vertex_normals(self) -> Array:
        import trimesh

        return np.asarray(trimesh.Trimesh(self.V, self.F, process=False).vertex_normals)


def _smoothstep(u: float) -> float:
    u = min(max(u, 0.0), 1.0)
    return u * u * (3.0 - 2.0 * u)


def _circle_count(r: float, h: float, minimum: int = 8) -> int:
    """Vertices around a circle of radius ``r`` for spacing ``h`` (a multiple of 4)."""
    n = max(minimum, math.ceil(2 * math.pi * r / h))
    return 4 * math.ceil(n / 4)


def _blend_count(n0: int, n1: int, t: float) -> int:
    """A ring count between ``n0`` (t = 0) and ``n1`` (t = 1), a multiple of 4."""
    return 4 * math.ceil(((1 - t) * n0 + t * n1) / 4)


def _ring(r: Array | float, z: float, n: int) -> Array:
    th = 2 * np.pi * np.arange(n) / n
    return np.column_stack((r * np.cos(th), r * np.sin(th), np.full(n, z)))


def _blade_ring(rs: float, half_t: float, z: float, n: int) -> Array:
    """The circle of radius ``rs`` clipped to ``|y| <= half_t``: the shaft's ``n`` ring points,
    those outside the slab moved straight onto its faces (same ``x``), so every point stays on
    the line along z through a shaft vertex and the blade faces are exactly planar."""
    ring = _ring(rs, z, n)
    ring[:, 1] = np.clip(ring[:, 1], -half_t, half_t)
    return ring


def _fluted_ring(r_env: float, depth: float, n_flutes: int, z: float, n: int) -> Array:
    """Crests at ``r_env`` (one on +x), grooves ``depth`` deeper, sinusoidal in between."""
    th = 2 * np.pi * np.arange(n) / n
    r = r_env - depth * 0.5 * (1.0 - np.cos(n_flutes * th))
    return np.column_stack((r * np.cos(th), r * np.sin(th), np.full(n, z)))


def _stations(s: ScrewdriverSpec) -> tuple[list[Array], int]:
    """The rings from the blade end to the cap top (the pole is added by the caller) and the
    index of the ring where the shaft meets the handle."""
    h = s.edge_length
    rs = s.shaft_diameter / 2
    R = s.handle_diameter / 2
    rn = s.nose_diameter / 2
    rc = s.cap_diameter / 2
    nf = s.n_flutes
    d = s.flute_depth if nf > 0 else 0.0
    rings: list[Array] = []

    # blade tip: finer rings (the section changes fast), same count as the shaft
    n_s = _circle_count(rs, h, minimum=MIN_AROUND)
    around_s = 2 * math.pi * rs / n_s
    k = max(4, math.ceil(s.tip_length / min(around_s, 0.5 * h)))
    for z in np.linspace(0.0, s.tip_length, k + 1):
        half_t = 0.5 * (s.tip_thickness + (2 * rs - s.tip_thickness) * z / s.tip_length)
        rings.append(_blade_ring(rs, half_t, float(z), n_s))
    # shaft
    step = min(max(around_s, 0.5 * h), h)
    k = max(1, math.ceil(s.shaft_length / step))
    for z in np.linspace(s.tip_length, s.z_handle, k + 1)[1:]:
        rings.append(_ring(rs, float(z), n_s))
    split = len(rings) - 1
    zh = s.z_handle
    # the handle's flat front face, shaft -> nose radius (counts grow gradually)
    n_n = _circle_count(rn, h, minimum=MIN_AROUND)
    k = max(1, math.ceil((rn - rs) / around_s))
    for j in range(1, k + 1):
        t = j / k
        rings.append(_ring(rs + (rn - rs) * t, zh, _blend_count(n_s, n_n, t)))
    # the handle: full vertex count a multiple of the flutes, >= 8 vertices per flute
    if nf > 0:
        per = max(FLUTE_VERTICES, math.ceil(2 * math.pi * R / (nf * h)))
        n_h = nf * per
    else:
        n_h = _circle_count(R, h)
    slant = math.hypot(s.nose_length, R - rn)
    k = max(2, math.ceil(slant / h))
    for u in np.linspace(0.0, 1.0, k + 1)[1:]:  # the nose: cone, flutes fading in
        w = _smoothstep(u)
        r_env = rn + (R - rn) * u
        n = max(_circle_count(r_env, h, minimum=MIN_AROUND), math.ceil(w * n_h))
        if nf > 0 and n % nf:
            n += nf - n % nf
        rings.append(_fluted_ring(r_env, d * w, nf, zh + s.nose_length * u, n))
    body = s.handle_length - s.nose_length
    k = max(1, math.ceil(body / h))
    for z in np.linspace(zh + s.nose_length, s.z_cap, k + 1)[1:]:
        rings.append(_fluted_ring(R, d, nf, float(z), n_h))
    # the handle's back face down to the cap: rings blend the fluted outline to a circle (at
    # least half the handle's count: the step is only tenths of a millimetre at a groove).
    # Flat, unless the cap is nearly as wide as the grooves: the face is then only tenths of
    # a millimetre wide there, and it rises by ``lift`` to the cap (a shallow shoulder), so
    # the triangles across it are not slivers (5.6 deg at 0.1 mm, flat).
    n_c = max(_circle_count(rc, h, minimum=MIN_AROUND), _blend_count(n_h, 0, 0.5))
    zf = s.z_cap + s.cap_length - s.cap_fillet
    lift = float(np.clip(0.5 * h - ((R - d) - rc), 0.0, 0.5 * (zf - s.z_cap)))
    r_out = np.linalg.norm(rings[-1][:, :2], axis=1)
    k = max(1, math.ceil((r_out.max() - rc) / (2 * math.pi * R / n_h)))
    for j in range(1, k):
        t = j / k
        rings.append(_fluted_ring(rc + (R - rc) * (1 - t), d * (1 - t), nf, s.z_cap + lift * t,
                                  _blend_count(n_h, n_c, t)))
    rings.append(_ring(rc, s.z_cap + lift, n_c))
    # the cap's side, then the fillet, then the flat top
    side = zf - s.z_cap - lift
    if side > 1e-9:
        k = max(1, math.ceil(side / h))
        for z in np.linspace(s.z_cap + lift, zf, k + 1)[1:]:
            rings.append(_ring(rc, float(z), n_c))
    k = max(2, math.ceil(0.5 * math.pi * s.cap_fillet / (0.7 * h)))
    for phi in np.linspace(0.0, 0.5 * math.pi, k + 1)[1:]:
        r = rc - s.cap_fillet + s.cap_fillet * math.cos(phi)
        rings.append(_ring(r, zf + s.cap_fillet * math.sin(phi), n_c))
    r_top = rc - s.cap_fillet  # the flat top: rings with counts shrinking with the radius
    z_top = s.z_cap + s.cap_length
    k = max(1, math.ceil(r_top / (2 * math.pi * r_top / n_c)))
    for j in range(1, k):
        t = j / k
        rings.append(_ring(r_top * (1 - t), z_top, max(8, _blend_count(n_c, 0, t))))
    return rings, split


def _angles(ring: Array) -> Array:
    a = np.arctan2(ring[:, 1], ring[:, 0])
    a = np.mod(a, 2 * np.pi)
    a[0] = 0.0
    return a


def _band(a0: int, na: int, b0: int, nb: int, ang_a: Array, ang_b: Array) -> list[list[int]]:
    """Triangles joining ring A (``na`` vertices from index ``a0``) to the next ring B,
    outward for rings ordered tip -> cap and counter-clockwise about +z."""
    F = []
    if na == nb:
        for k in range(na):
            k1 = (k + 1) % na
            F += [[a0 + k, a0 + k1, b0 + k1], [a0 + k, b0 + k1, b0 + k]]
        return F
    A = np.append(ang_a, 2 * np.pi)
    B = np.append(ang_b, 2 * np.pi)
    i = j = 0
    while i < na or j < nb:
        if j == nb or (i < na and A[i + 1] <= B[j + 1]):
            F.append([a0 + i, a0 + (i + 1) % na, b0 + j % nb])
            i += 1
        else:
            F.append([a0 + i % na, b0 + (j + 1) % nb, b0 + j])
            j += 1
    return F


def _build_mesh(s: ScrewdriverSpec) -> _RingMesh:
    rings, split = _stations(s)
    starts = np.cumsum([0] + [len(r) for r in rings])
    V = np.concatenate(rings + [np.array([[0.0, 0.0, s.length]])])
    pole = len(V) - 1
    # the blade end: a strip across the flat face (faces -z); vertex k and n - k are mirrors
    n0 = len(rings[0])
    F: list[list[int]] = []
    half = n0 // 2
    if n0 % 4 or half < 2:
        raise HomError("internal: the blade ring needs a vertex count divisible by 4")
    F.append([0, n0 - 1, 1])
    for k in range(1, half - 1):
        F += [[k, n0 - k, n0 - k - 1], [k, n0 - k - 1, k + 1]]
    F.append([half - 1, half + 1, half])
    angs = [_angles(r) for r in rings]
    n_steel = None
    for i in range(len(rings) - 1):
        F += _band(starts[i], len(rings[i]), starts[i + 1], len(rings[i + 1]), angs[i], angs[i + 1])
        if i + 1 == split:
            n_steel = len(F)
    last = len(rings) - 1
    nl = len(rings[last])
    F += [[starts[last] + k, starts[last] + (k + 1) % nl, pole] for k in range(nl)]
    split_ring = np.arange(starts[split], starts[split + 1])
    assert n_steel is not None
    return _RingMesh(V=V, F=np.array(F, dtype=np.int64), split_ring=split_ring,
                     n_steel_faces=n_steel)


# ---------------------------------------------------------------------- mass properties
def _closed_part_props(V: Array, F: Faces, density: float) -> tuple[float, Array, Array]:
    import trimesh

    tm = trimesh.Trimesh(V, F, process=False)
    tm.density = density
    mp = tm.mass_properties
    return float(mp.mass), np.array(mp.center_mass), np.array(mp.inertia)


def _mass_properties(s: ScrewdriverSpec) -> MassProperties:
    """Each solid closed at the plane where the shaft enters the handle (a fan on the shaft's
    last ring), integrated with its density; the shaft's hidden end adds ``(steel - plastic)``
    density over a solid cylinder inside the handle."""
    m = s._mesh
    V = np.vstack((m.V, [[0.0, 0.0, s.z_handle]]))
    c = len(V) - 1
    ring = m.split_ring
    n = len(ring)
    fan = np.array([[ring[k], ring[(k + 1) % n], c] for k in range(n)], dtype=np.int64)
    steel = np.vstack((m.F[: m.n_steel_faces], fan))
    plastic = np.vstack((m.F[m.n_steel_faces:], fan[:, ::-1]))
    parts = [_closed_part_props(V, steel, s.steel_density),
             _closed_part_props(V, plastic, s.plastic_density)]
    # the hidden shaft end: a solid cylinder of excess density
    rs, L = s.shaft_diameter / 2, s.shaft_insert_length
    m_ins = (s.steel_density - s.plastic_density) * math.pi * rs * rs * L
    Ixx = m_ins * (3 * rs * rs + L * L) / 12
    parts.append((m_ins, np.array([0.0, 0.0, s.z_handle + L / 2]),
                  np.diag([Ixx, Ixx, 0.5 * m_ins * rs * rs])))
    mass = sum(p[0] for p in parts)
    com = sum(p[0] * p[1] for p in parts) / mass
    inertia = np.zeros((3, 3))
    for mi, ci, Ii in parts:
        dv = ci - com
        inertia += Ii + mi * (dv @ dv * np.eye(3) - np.outer(dv, dv))
    inertia = 0.5 * (inertia + inertia.T)
    return MassProperties(mass=float(mass), com=com, inertia_about_com=inertia)


# ---------------------------------------------------------------------- files
def _write_obj_normals(path: Path, V: Array, F: Faces, N: Array) -> None:
    lines = [f"v {x:.9f} {y:.9f} {z:.9f}" for x, y, z in V]
    lines += [f"vn {x:.6f} {y:.6f} {z:.6f}" for x, y, z in N]
    lines += [f"f {a + 1}//{a + 1} {b + 1}//{b + 1} {c + 1}//{c + 1}" for a, b, c in F]
    path.write_text("\n".join(lines) + "\n")
