"""Body surfaces as Drake uses them for contact and distance (paper Methods C).

The complementary filter and geodesic tracer (paper eqs. 4-6) move each finger's action point
on the surface of the finger body, and the relative contact twist (eq. 1) is expressed in a
GCF built from that surface's normal and curvature. That surface must be the one Drake actually
touches with:

* primitives (Sphere, Capsule, Cylinder, Box, Ellipsoid) exactly, evenly tessellated;
* a compliant hydroelastic ``Mesh`` is replaced by its convex hull (see ``hom.sim.scene``), and
  signed distance also uses the hull; ``Convex`` is a hull by definition. The hull comes from
  Drake itself (``shape.GetConvexHull()``, scale applied) and is re-tessellated evenly by
  :func:`hom.geometry.remesh.remesh_convex`, because libigl's ``principal_curvature(radius=2)``
  gives garbage on the long slivers of a CAD hull.

:func:`shape_mesh` makes one closed outward mesh in the geometry frame G;
:func:`body_surface_parts` gives one part per collision geometry in the body frame B
(``X_BG`` from the SceneGraph inspector); :func:`body_surface` joins the parts of a finger body
and the bodies welded to it, in one body's frame, as an :class:`hom.estimation.surface.Surface`.
The meshes are cached in the user cache keyed by the content of their inputs (mesh file bytes,
scale, shape parameters, target edge, :data:`VERSION`); the pose is applied after loading.
Offline work: ~0.2 s for a fingertip hull, milliseconds when cached.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from pydrake.geometry import Box, Capsule, Convex, Cylinder, Ellipsoid, Mesh, Shape, Sphere
from pydrake.math import RigidTransform
from scipy.spatial import ConvexHull

from hom.cache import content_key, entry_dir, write_atomic
from hom.errors import HomError
from hom.estimation.surface import Surface
from hom.geometry.remesh import (
    convex_triangulation,
    delaunay_flips,
    poisson_select,
    remesh_convex,
    star_triangulation,
    triangulate_convex_polygon,
)

__all__ = [
    "VERSION",
    "CacheStats",
    "cache_stats",
    "shape_mesh",
    "body_surface_parts",
    "body_surface",
    "shape_key",
]

Array = NDArray[np.float64]
Faces = NDArray[np.int64]
Part = tuple[Array, Faces]

VERSION = "body-surface-1"  # bump when the meshing changes: old cache entries are ignored


@dataclass
class CacheStats:
    """Counters of the mesh cache (per process)."""

    hits: int = 0
    misses: int = 0


cache_stats = CacheStats()


# --------------------------------------------------------------------- primitives
def _fibonacci_sphere(n: int) -> Array:
    """``n`` nearly evenly spread unit vectors (golden-angle spiral)."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    rho = np.sqrt(np.maximum(1.0 - z * z, 0.0))
    phi = math.pi * (3.0 - math.sqrt(5.0)) * k
    return np.column_stack((rho * np.cos(phi), rho * np.sin(phi), z))


def sphere_mesh(radius: float, h: float) -> Part:
    """Sphere about the origin: a golden-spiral point set, triangulated by its hull (the
    spherical Delaunay triangulation); mean edge about ``h``."""
    # a closed mesh with N vertices has ~2N triangles of area (sqrt(3)/4) h^2 each
    n = max(12, round(4.0 * math.pi * radius**2 / (2.0 * math.sqrt(3.0) / 4.0 * h * h)))
    V = radius * _fibonacci_sphere(n)
    return V, star_triangulation(V, np.zeros(3))


def ellipsoid_mesh(a: float, b: float, c: float, h: float) -> Part:
    """Ellipsoid with semi-axes (a, b, c) along x, y, z: Poisson-disk points (spacing 0.9 h) on
    the exact surface (candidates uniform by area, their count from Thomsen's area formula),
    star triangulation about the center, Delaunay edge flips."""
    axes = np.array([a, b, c], dtype=float)
    r = 0.9 * h
    # uniform-by-area candidates: directions u uniform on the sphere, mapped to axes * u, kept
    # with probability proportional to the area stretch abc * |u / axes|
    rng = np.random.default_rng(0)
    area = 4.0 * math.pi * ((a**1.6 * b**1.6 + a**1.6 * c**1.6 + b**1.6 * c**1.6) / 3) ** 0.625
    want = int(min(2e5, 10.0 * area / (r * r))) + 50
    g_max = 1.0 / axes.min()
    cand = []
    while sum(len(x) for x in cand) < want:
        u = rng.normal(size=(2 * want, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        g = np.linalg.norm(u / axes, axis=1)
        cand.append((u * axes)[rng.random(len(u)) * g_max < g])
    cand = np.concatenate(cand)[:want]
    V = poisson_select([cand], [r])
    F = star_triangulation(V, np.zeros(3))
    return V, delaunay_flips(V, F, np.zeros(3), max_dent=0.05 * h)


def _ring(radius: float, z: float, n: int, offset: float) -> Array:
    ang = (np.arange(n) + offset) * (2.0 * math.pi / n)
    return np.column_stack((radius * np.cos(ang), radius * np.sin(ang), np.full(n, z)))


def _tube(radius: float, length: float, h: float) -> tuple[Array, list[list[int]], int, int]:
    """Side of a cylinder about z (|z| <= length/2): staggered rings (alternate rings turned by
    half a step) spaced so that the triangles are nearly equilateral. Returns vertices, faces,
    vertices per ring and number of rings; ring k starts at ``k * n``."""
    n = max(8, math.ceil(2.0 * math.pi * radius / h))
    step = 2.0 * radius * math.sin(math.pi / n)  # chord between ring neighbours
    rings = max(2, round(length / (step * math.sqrt(3.0) / 2.0)) + 1)
    zs = np.linspace(-length / 2.0, length / 2.0, rings)
    V = np.concatenate([_ring(radius, z, n, 0.5 * (k % 2)) for k, z in enumerate(zs)])
    F: list[list[int]] = []
    for k in range(rings - 1):
        lo, up = k * n, (k + 1) * n
        for i in range(n):
            j = (i + 1) % n
            if k % 2 == 0:  # upper ring turned by +half a step
                F += [[lo + i, lo + j, up + i], [up + i, lo + j, up + j]]
            else:  # upper ring turned by -half a step
                F += [[lo + i, lo + j, up + j], [up + i, lo + i, up + j]]
    return V, F, n, rings


def cylinder_mesh(radius: float, length: float, h: float) -> Part:
    """Closed cylinder about z centered at the origin (Drake's ``Cylinder``): staggered rings
    on the side, flat caps triangulated from a hexagonal lattice inside the rim."""
    V, F, n, rings = _tube(radius, length, h)
    step = 2.0 * radius * math.sin(math.pi / n)
    pts = [V]
    base = len(V)
    for top in (True, False):
        start = (rings - 1) * n if top else 0
        loop = list(range(start, start + n))
        normal = np.array([0.0, 0.0, 1.0 if top else -1.0])
        if not top:
            loop = loop[::-1]
        Vall = np.concatenate(pts)
        new, Fc = triangulate_convex_polygon(Vall, loop, normal, step, base)
        pts.append(new)
        base += len(new)
        F += Fc.tolist()
    return np.concatenate(pts), np.array(F, dtype=np.int64)


def capsule_mesh(radius: float, length: float, h: float) -> Part:
    """Closed capsule about z (Drake's ``Capsule``: ``length`` between the cap centers):
    staggered tube rings and hemispherical caps of latitude rings, each cap triangulated by its
    convex hull (base disk removed) and sharing the tube's end ring."""
    V, F, n, rings = _tube(radius, length, h)
    step = 2.0 * radius * math.sin(math.pi / n)
    m = max(2, round((math.pi / 2.0) * radius / (step * math.sqrt(3.0) / 2.0)))
    parts = [V]
    base = len(V)
    for top in (True, False):
        sgn = 1.0 if top else -1.0
        zc = sgn * length / 2.0
        rim_idx = np.arange((rings - 1) * n, rings * n) if top else np.arange(n)
        dome = []
        for j in range(1, m):
            phi = (math.pi / 2.0) * (1.0 - j / m)  # polar angle from the pole
            nj = max(3, round(2.0 * math.pi * radius * math.sin(phi) / step))
            ring = _ring(radius * math.sin(phi), zc + sgn * radius * math.cos(phi), nj,
                         0.37 * j)
            dome.append(ring)
        dome.append(np.array([[0.0, 0.0, zc + sgn * radius]]))
        D = np.concatenate(dome)
        P = np.concatenate((V[rim_idx], D))
        S = ConvexHull(P).simplices.astype(np.int64)
        S = S[~(S < n).all(axis=1)]  # drop the base disk (three rim vertices)
        cen = np.array([0.0, 0.0, zc])
        a, b, c = P[S[:, 0]] - cen, P[S[:, 1]] - cen, P[S[:, 2]] - cen
        flip = np.einsum("ij,ij->i", a, np.cross(b, c)) < 0
        S[flip] = S[flip][:, ::-1]
        glob = np.concatenate((rim_idx, base + np.arange(len(D))))
        F += glob[S].tolist()
        parts.append(D)
        base += len(D)
    Vc = np.concatenate(parts)
    Fc = np.array(F, dtype=np.int64)
    return Vc, delaunay_flips(Vc, Fc, np.zeros(3), max_dent=0.05 * h)


def box_mesh(x: float, y: float, z: float, h: float) -> Part:
    """Box centered at the origin: corners and edge samples (spacing <= h), each face
    triangulated from a hexagonal lattice (:func:`convex_triangulation`); area and volume exact."""
    half = np.array([x, y, z], dtype=float) / 2.0
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)],
                       dtype=float) * half
    pts = [corners]
    for i in range(8):
        for j in range(i + 1, 8):
            d = corners[j] - corners[i]
            if np.count_nonzero(d) != 1:
                continue
            k = math.ceil(np.linalg.norm(d) / h)
            t = np.arange(1, k)[:, None] / k
            pts.append(corners[i] + t * d)
    return convex_triangulation(np.concatenate(pts), h)


def _mesh_hull_points(shape: Mesh | Convex) -> Array:
    """Vertices of the convex hull Drake computes for a Mesh/Convex (scale applied)."""
    try:
        H = shape.GetConvexHull()
    except RuntimeError as e:
        raise HomError(f"Drake cannot compute the convex hull of {_source_name(shape)}: "
                       f"{str(e).splitlines()[0]}") from None
    return np.array([H.vertex(i) for i in range(H.num_vertices())], dtype=float)


def _source_name(shape: Mesh | Convex) -> str:
    src = shape.source()
    return str(src.path()) if src.is_path() else f"in-memory mesh {src.description()}"


def _source_bytes(shape: Mesh | Convex) -> bytes:
    src = shape.source()
    if src.is_path():
        try:
            return Path(src.path()).read_bytes()
        except OSError as e:
            raise HomError(f"{src.path()}: cannot read mesh ({e.strerror})") from None
    data = src.in_memory().mesh_file.contents()
    return data if isinstance(data, bytes) else str(data).encode("utf-8", "surrogateescape")


def shape_mesh(shape: Shape, target_edge: float) -> Part:
    """Closed, outward (counter-clockwise seen from outside) triangle mesh of a Drake shape in
    its geometry frame, edges about ``target_edge``.

    Sphere, Ellipsoid, Cylinder, Capsule, Box: the exact shape (vertices on the surface, flat
    faces flat). Mesh, Convex: the convex hull Drake uses for compliant hydroelastic contact and
    signed distance, re-tessellated evenly (vertices on the hull's surface)."""
    h = float(target_edge)
    if not h > 0.0:
        raise HomError(f"target_edge must be positive, got {target_edge}")
    if isinstance(shape, Sphere):
        return sphere_mesh(shape.radius(), h)
    if isinstance(shape, Ellipsoid):
        return ellipsoid_mesh(shape.a(), shape.b(), shape.c(), h)
    if isinstance(shape, Cylinder):
        return cylinder_mesh(shape.radius(), shape.length(), h)
    if isinstance(shape, Capsule):
        return capsule_mesh(shape.radius(), shape.length(), h)
    if isinstance(shape, Box):
        return box_mesh(shape.width(), shape.depth(), shape.height(), h)
    if isinstance(shape, Mesh | Convex):
        return remesh_convex(_mesh_hull_points(shape), h)
    raise HomError(f"no surface mesh for Drake shape {type(shape).__name__} (supported: Sphere, "
                   "Ellipsoid, Cylinder, Capsule, Box, Mesh, Convex)")


def shape_key(shape: Shape, target_edge: float) -> str:
    """Cache key of :func:`shape_mesh`: shape type and parameters, the mesh file's bytes and
    scale, the target edge and :data:`VERSION`."""
    name = type(shape).__name__
    if isinstance(shape, Sphere):
        params = [shape.radius()]
    elif isinstance(shape, Ellipsoid):
        params = [shape.a(), shape.b(), shape.c()]
    elif isinstance(shape, Cylinder | Capsule):
        params = [shape.radius(), shape.length()]
    elif isinstance(shape, Box):
        params = [shape.width(), shape.depth(), shape.height()]
    elif isinstance(shape, Mesh | Convex):
        params = list(shape.scale3())
        return content_key(VERSION, name, repr(params), repr(float(target_edge)),
                           shape.extension(), _source_bytes(shape))
    else:
        raise HomError(f"no surface mesh for Drake shape {name}")
    return content_key(VERSION, name, repr([float(p) for p in params]), repr(float(target_edge)))


def cached_shape_mesh(shape: Shape, target_edge: float) -> Part:
    """:func:`shape_mesh` through the user cache (``.npz``, no pickle)."""
    key = shape_key(shape, target_edge)
    path = entry_dir("body_surface", key) / "mesh.npz"
    if path.is_file():
        try:
            with np.load(path, allow_pickle=False) as z:
                V, F = np.array(z["V"], dtype=float), np.array(z["F"], dtype=np.int64)
            cache_stats.hits += 1
            return V, F
        except (OSError, KeyError, ValueError):
            pass  # a broken entry: rebuild it
    cache_stats.misses += 1
    V, F = shape_mesh(shape, target_edge)
    write_atomic(path, lambda tmp: np.savez(tmp, V=V, F=F), suffix=".npz")
    return V, F


def _transform(X: RigidTransform, V: Array) -> Array:
    return V @ X.rotation().matrix().T + X.translation()


def body_surface_parts(plant, scene_graph_inspector, body, target_edge: float = 0.002
                       ) -> list[Part]:
    """One closed mesh per collision geometry of ``body``, in the body frame B.

    ``X_BG`` is ``inspector.GetPoseInFrame(gid)`` (MultibodyPlant registers a body's geometry in
    the body's frame)."""
    parts = []
    for gid in plant.GetCollisionGeometriesForBody(body):
        shape = scene_graph_inspector.GetShape(gid)
        X_BG = scene_graph_inspector.GetPoseInFrame(gid)
        V, F = cached_shape_mesh(shape, target_edge)
        parts.append((_transform(X_BG, V), F))
    return parts


def body_surface(plant, inspector, bodies: Sequence, frame_body, target_edge: float = 0.002
                 ) -> Surface:
    """The surface of a rigid group of bodies (a finger body and the bodies welded to it, e.g.
    a fixed fingertip link), every part expressed in ``frame_body``'s frame, as
    ``Surface.from_parts`` (faces inside another part's hull are culled).

    The plant must be finalized; every body must be welded to ``frame_body`` (their relative
    pose is then the same in every configuration, read from a default context)."""
    if not plant.is_finalized():
        raise HomError("body_surface needs a finalized plant")
    welded = {b.index() for b in plant.GetBodiesWeldedTo(frame_body)} | {frame_body.index()}
    ctx = plant.CreateDefaultContext()
    parts: list[Part] = []
    for body in bodies:
        if body.index() not in welded:
            raise HomError(f"body {body.name()!r} is not welded to {frame_body.name()!r}: "
                           "their relative pose changes with the joints")
        X_FB = plant.CalcRelativeTransform(ctx, frame_body.body_frame(), body.body_frame())
        for V, F in body_surface_parts(plant, inspector, body, target_edge):
            parts.append((_transform(X_FB, V), F))
    if not parts:
        names = ", ".join(b.name() for b in bodies)
        raise HomError(f"no collision geometry on {names}: nothing to build a surface from")
    return Surface.from_parts(parts)
