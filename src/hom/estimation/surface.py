"""A body's triangle-mesh surface for contact estimation (paper Methods C).

The complementary filter (paper eqs. 4-6) moves the action point ``{C_j}`` on body j's
surface. It needs three things from the surface, all in body-frame coordinates:

- the closest point on the surface to a query point (the "snap" of the geodesic tracer), on the
  *union* of the body's convex parts, so a traced geodesic can cross from one part to the next;
- the outward unit normal there: the **barycentric interpolation of angle-weighted vertex
  normals**, renormalized (continuous across edges, so the contact frame does not jump when
  the point crosses an edge; on a flat face it equals the face normal);
- the curvature there: the shape operator interpolated from per-vertex principal curvatures
  computed once with ``igl.principal_curvature(V, F, radius=2)`` (DESIGN.md: the default radius
  is biased on thin features). Principal directions have no sign, and on umbilic regions (a
  sphere) no direction at all, so the vertex values are stored as the sign-free tensor
  ``S_v = k1 d1 d1^T + k2 d2 d2^T`` and it is the tensor that is interpolated. Its restriction to
  a tangent basis ``(y, z)`` is the 2x2 curvature tensor ``K`` of the surface Jacobian.

Sign convention: ``K`` is positive for convex surfaces with outward normals. libigl gives that
sign when the faces are counter-clockwise seen from outside (checked: an outward icosphere of
radius r gives ``+1/r``, the same mesh with flipped faces ``-1/r``); every part is therefore
oriented outward here (positive signed volume about its vertex centroid) before libigl runs.

Convex decompositions: a part is closed, so where two parts meet each has a "cut" face lying on
the other one. Those faces are not on the body's surface; ``from_parts`` finds faces whose
centroid lies inside or on the convex hull of another part and leaves them out of the closest
point query, the vertex normals and the curvature fit (``cull_internal=True``).

Closest point: libigl's AABB tree (``igl.AABB``), built once in the constructor over every
kept face of every part, so one query returns the nearest face of the union; the barycentric
coordinates of its point then interpolate the vertex normals. The call into libigl costs about
12 us whatever the mesh size (nanobind converts three inputs and three outputs), the rest of
a query ~3 us of float arithmetic on one precomputed row per face. The vectorized numpy
brute force (Ericson's region tests over all faces) is kept as the reference.

The mesh generators at the end (icosphere, UV sphere, capped cylinder, capsule and split-sphere
parts) make evenly tessellated analytic shapes for tests and examples.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import igl
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import ConvexHull, QhullError

from hom.spatial import cross3

__all__ = [
    "Surface",
    "SurfacePoint",
    "PrincipalCurvature",
    "tangent_basis",
    "cross3",
    "icosphere",
    "uv_sphere",
    "capped_cylinder",
    "capsule_parts",
    "hemisphere_parts",
]

Array = NDArray[np.float64]


class SurfacePoint(NamedTuple):
    """Result of :meth:`Surface.closest_point` (body-frame coordinates)."""

    point: Array  # (3,) closest point on the union of parts
    normal: Array  # (3,) outward unit normal (interpolated vertex normal)
    face: int  # global face index (into Surface.faces)
    part: int  # index of the convex part holding the face
    bary: Array  # (3,) barycentric coordinates of `point` in `face`
    distance: float  # unsigned distance from the query point


class PrincipalCurvature(NamedTuple):
    """Principal curvatures (``k1 >= k2``, 1/m) and unit directions (3D, tangent) at a point."""

    k1: float
    k2: float
    d1: Array
    d2: Array
    normal: Array


def tangent_basis(n: ArrayLike, y_hint: ArrayLike | None = None) -> Array:
    """Frame ``[n, y, z]`` (3x3, columns) with ``y`` the projection of ``y_hint`` on the plane
    normal to ``n`` (an arbitrary tangent when the hint is absent or parallel to ``n``) and
    ``z = n x y``."""
    hint = None if y_hint is None else _f3(y_hint)
    (n0, n1, n2), (y0, y1, y2), (z0, z1, z2) = _tangent_basis_f(*_f3(n), hint)
    return np.array(((n0, y0, z0), (n1, y1, z1), (n2, y2, z2)))


def _tangent_basis_f(
    nx: float, ny: float, nz: float, y_hint: Sequence[float] | None
) -> tuple[tuple[float, float, float], ...]:
    """:func:`tangent_basis` on floats; returns the columns ``(n, y, z)``."""
    s = math.sqrt(nx * nx + ny * ny + nz * nz)
    nx, ny, nz = nx / s, ny / s, nz / s
    ok = False
    if y_hint is not None:
        yx, yy, yz = y_hint
        t = yx * nx + yy * ny + yz * nz
        yx, yy, yz = yx - t * nx, yy - t * ny, yz - t * nz
        s = math.sqrt(yx * yx + yy * yy + yz * yz)
        if s > 1e-9:
            yx, yy, yz = yx / s, yy / s, yz / s
            ok = True
    if not ok:
        yx, yy, yz = (1.0, 0.0, 0.0) if abs(nx) < 0.9 else (0.0, 1.0, 0.0)
        t = yx * nx + yy * ny + yz * nz
        yx, yy, yz = yx - t * nx, yy - t * ny, yz - t * nz
        s = math.sqrt(yx * yx + yy * yy + yz * yz)
        yx, yy, yz = yx / s, yy / s, yz / s
    return (
        (nx, ny, nz),
        (yx, yy, yz),
        (ny * yz - nz * yy, nz * yx - nx * yz, nx * yy - ny * yx),
    )


def _oriented_outward(V: Array, F: NDArray[np.int64]) -> NDArray[np.int64]:
    """Flip all faces if the signed volume about the vertex centroid is negative."""
    c = V.mean(axis=0)
    a, b, d = V[F[:, 0]] - c, V[F[:, 1]] - c, V[F[:, 2]] - c
    vol = np.einsum("ij,ij->", a, np.cross(b, d))
    return F[:, ::-1].copy() if vol < 0.0 else F


def _vertex_normals(V: Array, F: NDArray[np.int64]) -> Array:
    """Angle-weighted vertex normals (unit; zero for vertices in no face)."""
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    fn = np.cross(b - a, c - a)
    fn /= np.linalg.norm(fn, axis=1, keepdims=True)
    N = np.zeros_like(V)
    for i, (p, q, r) in enumerate(((a, b, c), (b, c, a), (c, a, b))):
        e1, e2 = q - p, r - p
        cosang = np.einsum("ij,ij->i", e1, e2) / (
            np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1)
        )
        ang = np.arccos(np.clip(cosang, -1.0, 1.0))
        np.add.at(N, F[:, i], fn * ang[:, None])
    nn = np.linalg.norm(N, axis=1, keepdims=True)
    return np.divide(N, nn, out=np.zeros_like(N), where=nn > 0)


def _curvature_tensors(V: Array, F: NDArray[np.int64], radius: int) -> Array:
    """Per-vertex shape tensors ``k1 d1 d1^T + k2 d2 d2^T`` (N,3,3) from libigl.

    Vertices that libigl reports as bad, or that are in no face, get a zero tensor."""
    S = np.zeros((len(V), 3, 3))
    used = np.unique(F)
    if len(F) < 4 or len(used) < 5:
        return S
    remap = -np.ones(len(V), dtype=np.int64)
    remap[used] = np.arange(len(used))
    Vu = np.ascontiguousarray(V[used])
    Fu = np.ascontiguousarray(remap[F])
    try:
        pd1, pd2, pv1, pv2, bad = igl.principal_curvature(Vu, Fu, radius=radius)
    except Exception:  # noqa: BLE001 - libigl raises on degenerate neighbourhoods
        return S
    Su = pv1[:, None, None] * pd1[:, :, None] * pd1[:, None, :] + pv2[:, None, None] * (
        pd2[:, :, None] * pd2[:, None, :]
    )
    Su[~np.isfinite(Su).all(axis=(1, 2))] = 0.0
    if len(bad):
        Su[np.asarray(bad, dtype=np.int64)] = 0.0
    S[used] = Su
    return S


class Surface:
    """Triangle-mesh surface of one body, possibly the union of several (convex) parts.

    ``Surface(V, F)`` is a one-part body; ``Surface.from_parts([(V0, F0), (V1, F1), ...])`` a
    convex decomposition. Faces are oriented outward per part; curvature is computed per part.
    """

    def __init__(
        self,
        vertices: ArrayLike,
        faces: ArrayLike,
        *,
        curvature_radius: int = 2,
        _parts: Sequence[tuple[Array, NDArray[np.int64]]] | None = None,
        _cull_internal: bool = False,
    ) -> None:
        if _parts is None:
            _parts = [(np.asarray(vertices, dtype=float), np.asarray(faces, dtype=np.int64))]
        Vs, Fs, Ps, keep_all = [], [], [], []
        offset = 0
        hulls = []
        for V, F in _parts:
            V = np.ascontiguousarray(V, dtype=float).reshape(-1, 3)
            F = np.ascontiguousarray(F, dtype=np.int64).reshape(-1, 3)
            a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
            area2 = np.linalg.norm(np.cross(b - a, c - a), axis=1)
            scale = max(np.ptp(V, axis=0).max(), 1e-12)
            F = _oriented_outward(V, F[area2 > 1e-12 * scale * scale])
            Vs.append(V)
            Fs.append(F)
            hulls.append(_hull_equations(V) if _cull_internal else None)
        for i, (V, F) in enumerate(zip(Vs, Fs, strict=True)):
            keep = np.ones(len(F), dtype=bool)
            if _cull_internal and len(Vs) > 1:
                cent = V[F].mean(axis=1)
                scale = max(np.ptp(V, axis=0).max(), 1e-12)
                for j, eq in enumerate(hulls):
                    if j == i or eq is None:
                        continue
                    inside = (cent @ eq[:, :3].T + eq[:, 3]).max(axis=1) <= 1e-6 * scale
                    keep &= ~inside
            if not keep.any():  # a part entirely inside others: keep it rather than lose it
                keep[:] = True
            keep_all.append(keep)
        self.part_count = len(Vs)
        normals, tensors, faces, face_part = [], [], [], []
        for i, (V, F, keep) in enumerate(zip(Vs, Fs, keep_all, strict=True)):
            Fk = F[keep]
            normals.append(_vertex_normals(V, Fk))
            tensors.append(_curvature_tensors(V, Fk, curvature_radius))
            faces.append(Fk + offset)
            face_part.append(np.full(len(Fk), i, dtype=np.int64))
            Ps.append(offset)
            offset += len(V)
        self.vertices: Array = np.concatenate(Vs)
        self.faces: NDArray[np.int64] = np.concatenate(faces)
        self.face_part: NDArray[np.int64] = np.concatenate(face_part)
        self.vertex_normals: Array = np.concatenate(normals)
        self.vertex_shape_tensors: Array = np.concatenate(tensors)
        self._precompute()

    @classmethod
    def from_parts(
        cls,
        parts: Sequence[tuple[ArrayLike, ArrayLike]],
        *,
        curvature_radius: int = 2,
        cull_internal: bool = True,
    ) -> Surface:
        """A body made of several (convex) parts; queries run on the union of their surfaces.

        With ``cull_internal`` faces whose centroid is inside or on another part's convex hull
        (the cut faces of a convex decomposition) are dropped."""
        P = [(np.asarray(V, dtype=float), np.asarray(F, dtype=np.int64)) for V, F in parts]
        return cls(
            None, None, curvature_radius=curvature_radius, _parts=P, _cull_internal=cull_internal
        )

    # ------------------------------------------------------------------ closest point
    def _precompute(self) -> None:
        """Per-face tables (global face order) and libigl's AABB tree over all kept faces.

        One tree over the union of the parts gives the nearest face of the union in one
        query (one tree per part would cost one Python -> libigl round trip, ~12 us, per part).
        The per-face rows hold, as plain floats fetched with one ``tolist()``, what turns
        libigl's closest point into barycentric coordinates, the interpolated normal and the
        interpolated shape tensor without further numpy calls."""
        V, F = self.vertices, self.faces
        a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
        ab, ac = b - a, c - a
        nrm = np.cross(ab, ac)
        unit_normal = nrm / np.linalg.norm(nrm, axis=1, keepdims=True)
        self._a, self._ab, self._ac = a, ab, ac
        self._face_part_list: list[int] = self.face_part.tolist()
        self._corner_normals = _safe_corner_normals(self.vertex_normals[F], unit_normal)
        d00 = np.einsum("ij,ij->i", ab, ab)
        d01 = np.einsum("ij,ij->i", ab, ac)
        d11 = np.einsum("ij,ij->i", ac, ac)
        gram = np.column_stack((d00, d01, d11, 1.0 / (d00 * d11 - d01 * d01)))
        tri = np.column_stack((a, ab, ac, gram))  # 13: a, ab, ac, d00, d01, d11, 1/det
        # snap rows: triangle, safe corner normals (9), face normal (3)
        self._snap_rows = np.ascontiguousarray(
            np.column_stack((tri, self._corner_normals.reshape(-1, 9), unit_normal))
        )
        # curvature rows: triangle, raw corner normals (9), corner shape tensors (3 x 6:
        # xx, yy, zz, xy, xz, yz; libigl's tensors are symmetric by construction)
        S = self.vertex_shape_tensors[F]  # (M, 3, 3, 3)
        sym = S[:, :, [0, 1, 2, 0, 0, 1], [0, 1, 2, 1, 2, 2]].reshape(-1, 18)
        self._curv_rows = np.ascontiguousarray(
            np.column_stack((tri, self.vertex_normals[F].reshape(-1, 9), sym))
        )
        self._last_snap: tuple[float, float, float, int] = (math.nan, math.nan, math.nan, -1)
        self._build_tree()

    def _build_tree(self) -> None:
        # private copies: the tree indexes into exactly these arrays (kept writable: nanobind
        # takes ~2.5 us longer per call to accept read-only ones)
        self._tree_V = np.array(self.vertices, dtype=np.float64, order="C")
        self._tree_F = np.array(self.faces, dtype=np.int64, order="C")
        self._tree = igl.AABB()
        self._tree.init(self._tree_V, self._tree_F)

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        for k in ("_tree", "_tree_V", "_tree_F"):
            state.pop(k, None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._build_tree()

    def _snap(self, P: Array) -> tuple:
        """Closest point to ``P`` (shape (1, 3)) as floats:
        ``(qx, qy, qz, u, v, w, nx, ny, nz, face, squared distance)``.

        libigl's AABB tree gives the face and the point; the barycentric coordinates of the
        point (clamped to the face, renormalized) then weight the corner normals."""
        sqr_d, face_idx, C = self._tree.squared_distance(self._tree_V, self._tree_F, P)
        f = face_idx.item()
        qx, qy, qz = C.ravel().tolist()
        row = self._snap_rows[f].tolist()
        (ax, ay, az, bx, by, bz, cx, cy, cz, d00, d01, d11, inv,
         n0x, n0y, n0z, n1x, n1y, n1z, n2x, n2y, n2z, fx, fy, fz) = row  # fmt: skip
        px, py, pz = qx - ax, qy - ay, qz - az  # _bary, inlined (one call less per query)
        d20 = px * bx + py * by + pz * bz
        d21 = px * cx + py * cy + pz * cz
        v = (d11 * d20 - d01 * d21) * inv
        w = (d00 * d21 - d01 * d20) * inv
        u = 1.0 - v - w
        if u < 0.0 or v < 0.0 or w < 0.0:  # on an edge, up to rounding
            u, v, w = max(u, 0.0), max(v, 0.0), max(w, 0.0)
            t = u + v + w
            u, v, w = u / t, v / t, w / t
        nx = u * n0x + v * n1x + w * n2x
        ny = u * n0y + v * n1y + w * n2y
        nz = u * n0z + v * n1z + w * n2z
        nn = math.sqrt(nx * nx + ny * ny + nz * nz)
        if nn > 1e-12:
            nx, ny, nz = nx / nn, ny / nn, nz / nn
        else:  # corner normals cancel at this point (knife edge): the face normal
            nx, ny, nz = fx, fy, fz
        self._last_snap = (qx, qy, qz, f)
        return qx, qy, qz, u, v, w, nx, ny, nz, f, sqr_d.item()

    def _face_of(self, px: float, py: float, pz: float) -> int:
        """Face holding the surface point ``p``: the face of the last snap when ``p`` is that
        snap's point (a tracer fed its own output, no query), else a closest-point query.
        On a shared edge either face is right: every interpolated quantity is continuous."""
        qx, qy, qz, f = self._last_snap
        if px == qx and py == qy and pz == qz:
            return f
        return self._snap(np.array(((px, py, pz),)))[9]

    def closest_point(self, p: ArrayLike) -> SurfacePoint:
        """Closest point on the union of the parts to ``p``, with outward normal and face.

        Exact (same answer as :meth:`closest_point_bruteforce`, to rounding): libigl's AABB
        tree, built once over every kept face of every part."""
        P = np.asarray(p, dtype=np.float64).reshape(1, 3)
        qx, qy, qz, u, v, w, nx, ny, nz, f, d2 = self._snap(P)
        x = np.array((qx, qy, qz, nx, ny, nz, u, v, w))  # one allocation, three views
        return SurfacePoint(x[0:3], x[3:6], f, self._face_part_list[f], x[6:9], math.sqrt(d2))

    def closest_point_bruteforce(self, p: ArrayLike) -> SurfacePoint:
        """Reference closest point over all faces: vectorized numpy, no pruning, Ericson's
        region tests (RTCD 5.1.5). ~0.4 ms on 1280 faces; for tests."""
        p = np.asarray(p, dtype=float)
        q, bary = _closest_on_triangles(p, self._a, self._ab, self._ac)
        d2 = np.sum((q - p) ** 2, axis=1)
        k = int(np.argmin(d2))
        n = bary[k] @ self._corner_normals[k]
        return SurfacePoint(
            q[k], n / np.linalg.norm(n), k, int(self.face_part[k]), bary[k],
            float(np.sqrt(d2[k])),
        )  # fmt: skip

    # ------------------------------------------------------------------ curvature
    def _curv_row(self, point: ArrayLike, face: int) -> tuple[list[float], float, float, float]:
        """The face's curvature row and the clamped barycentric coordinates of ``point``."""
        r = self._curv_rows[face].tolist()
        px, py, pz = _f3(point)
        u, v, w = _bary(px - r[0], py - r[1], pz - r[2], *r[3:13])
        return r, u, v, w

    def _normal_curvature_f(
        self, px: float, py: float, pz: float, face: int, dx: float, dy: float, dz: float
    ) -> float:
        """:meth:`normal_curvature` on floats (the tracer's inner loop; helpers inlined)."""
        (ax, ay, az, bx, by, bz, cx, cy, cz, d00, d01, d11, inv,
         _, _, _, _, _, _, _, _, _,
         xx0, yy0, zz0, xy0, xz0, yz0, xx1, yy1, zz1, xy1, xz1, yz1,
         xx2, yy2, zz2, xy2, xz2, yz2) = self._curv_rows[face].tolist()  # fmt: skip
        px, py, pz = px - ax, py - ay, pz - az
        d20 = px * bx + py * by + pz * bz
        d21 = px * cx + py * cy + pz * cz
        v = (d11 * d20 - d01 * d21) * inv
        w = (d00 * d21 - d01 * d20) * inv
        u = 1.0 - v - w
        if u < 0.0 or v < 0.0 or w < 0.0:
            u, v, w = max(u, 0.0), max(v, 0.0), max(w, 0.0)
            t = u + v + w
            u, v, w = u / t, v / t, w / t
        # d^T S_i d per corner, then interpolated (S is linear in the corner tensors)
        xx, yy, zz = dx * dx, dy * dy, dz * dz
        xy, xz, yz = 2.0 * dx * dy, 2.0 * dx * dz, 2.0 * dy * dz
        return (
            u * (xx0 * xx + yy0 * yy + zz0 * zz + xy0 * xy + xz0 * xz + yz0 * yz)
            + v * (xx1 * xx + yy1 * yy + zz1 * zz + xy1 * xy + xz1 * xz + yz1 * yz)
            + w * (xx2 * xx + yy2 * yy + zz2 * zz + xy2 * xy + xz2 * xz + yz2 * yz)
        )

    def barycentric(self, point: ArrayLike, face: int) -> Array:
        """Barycentric coordinates of ``point`` projected on ``face`` (clamped to the face)."""
        _, u, v, w = self._curv_row(point, face)
        return np.array((u, v, w))

    def normal_at(self, point: ArrayLike, face: int) -> Array:
        """Interpolated outward unit normal at ``point`` on ``face``."""
        r, u, v, w = self._curv_row(point, face)
        return np.array(_unit(*_mix3(r, 13, u, v, w)))

    def shape_tensor(self, point: ArrayLike, face: int) -> tuple[Array, Array]:
        """Interpolated 3x3 shape tensor ``S`` (projected on the tangent plane) and normal ``n``
        at ``point`` on ``face``. The normal curvature along a unit tangent d is ``d^T S d``."""
        r, u, v, w = self._curv_row(point, face)
        n = np.array(_unit(*_mix3(r, 13, u, v, w)))
        xx, yy, zz, xy, xz, yz = _mix6(r, 22, u, v, w)
        S = np.array(((xx, xy, xz), (xy, yy, yz), (xz, yz, zz)))
        P = np.eye(3) - np.outer(n, n)
        S = P @ S @ P
        return 0.5 * (S + S.T), n

    def normal_curvature(self, point: ArrayLike, face: int, d: ArrayLike) -> float:
        """Normal curvature ``d^T S d`` along the unit tangent ``d`` at ``point`` on ``face``."""
        px, py, pz = _f3(point)
        return self._normal_curvature_f(px, py, pz, face, *_f3(d))

    def curvature_tensor(self, point: ArrayLike, face: int, frame: ArrayLike) -> Array:
        """2x2 curvature tensor ``K`` in the tangent basis ``(y, z)`` of ``frame`` (columns
        ``n, y, z``): ``K = [y z]^T P S P [y z]``, ``P = I - n n^T`` with n the interpolated
        normal, positive for convex surfaces. Plain float arithmetic (~5 us)."""
        r, u, v, w = self._curv_row(point, face)
        nx, ny, nz = _unit(*_mix3(r, 13, u, v, w))
        xx, yy, zz, xy, xz, yz = _mix6(r, 22, u, v, w)
        (_, y0, z0), (_, y1, z1), (_, y2, z2) = _rows3(frame)
        t = y0 * nx + y1 * ny + y2 * nz  # project y and z on the tangent plane
        y0, y1, y2 = y0 - t * nx, y1 - t * ny, y2 - t * nz
        t = z0 * nx + z1 * ny + z2 * nz
        z0, z1, z2 = z0 - t * nx, z1 - t * ny, z2 - t * nz
        sy0 = xx * y0 + xy * y1 + xz * y2  # S y
        sy1 = xy * y0 + yy * y1 + yz * y2
        sy2 = xz * y0 + yz * y1 + zz * y2
        sz0 = xx * z0 + xy * z1 + xz * z2  # S z
        sz1 = xy * z0 + yy * z1 + yz * z2
        sz2 = xz * z0 + yz * z1 + zz * z2
        k01 = 0.5 * (y0 * sz0 + y1 * sz1 + y2 * sz2 + z0 * sy0 + z1 * sy1 + z2 * sy2)
        return np.array(
            ((y0 * sy0 + y1 * sy1 + y2 * sy2, k01), (k01, z0 * sz0 + z1 * sz1 + z2 * sz2))
        )

    def curvature_at(self, point: ArrayLike, face: int) -> PrincipalCurvature:
        """Vertex-interpolated principal curvatures ``k1 >= k2`` and directions at ``point``."""
        S, n = self.shape_tensor(point, face)
        T = tangent_basis(n)[:, 1:3]
        lam, vec = np.linalg.eigh(T.T @ S @ T)
        d1, d2 = T @ vec[:, 1], T @ vec[:, 0]
        return PrincipalCurvature(float(lam[1]), float(lam[0]), d1, d2, n)


# ---------------------------------------------------------------------- float helpers
def _f3(x: ArrayLike) -> list[float]:
    """A 3-vector as three Python floats (lists and tuples of floats pass through numpy)."""
    if type(x) is np.ndarray:
        return x.reshape(3).tolist()
    return np.asarray(x, dtype=float).reshape(3).tolist()


def _f2(x: ArrayLike) -> list[float]:
    """A 2-vector as two Python floats."""
    if type(x) is np.ndarray:
        return x.reshape(2).tolist()
    return np.asarray(x, dtype=float).reshape(2).tolist()


def _rows3(M: ArrayLike) -> list[list[float]]:
    """A 3x3 matrix as nested Python lists (rows)."""
    if type(M) is np.ndarray:
        return M.reshape(3, 3).tolist()
    return np.asarray(M, dtype=float).reshape(3, 3).tolist()


def _unit(x: float, y: float, z: float) -> tuple[float, float, float]:
    s = math.sqrt(x * x + y * y + z * z)
    return x / s, y / s, z / s


def _bary(
    px: float, py: float, pz: float,
    bx: float, by: float, bz: float, cx: float, cy: float, cz: float,
    d00: float, d01: float, d11: float, inv: float,
) -> tuple[float, float, float]:  # fmt: skip
    """Barycentric coordinates ``(u, v, w)`` of the projection of ``a + p`` on the triangle
    ``(a, a + b, a + c)`` (Gram entries and ``1/det`` given), clamped to it, renormalized."""
    d20 = px * bx + py * by + pz * bz
    d21 = px * cx + py * cy + pz * cz
    v = (d11 * d20 - d01 * d21) * inv
    w = (d00 * d21 - d01 * d20) * inv
    u = 1.0 - v - w
    if u < 0.0 or v < 0.0 or w < 0.0:
        u, v, w = max(u, 0.0), max(v, 0.0), max(w, 0.0)
        s = u + v + w
        u, v, w = u / s, v / s, w / s
    return u, v, w


def _mix3(r: list[float], i: int, u: float, v: float, w: float) -> tuple[float, float, float]:
    """``u r[i:i+3] + v r[i+3:i+6] + w r[i+6:i+9]``."""
    return (
        u * r[i] + v * r[i + 3] + w * r[i + 6],
        u * r[i + 1] + v * r[i + 4] + w * r[i + 7],
        u * r[i + 2] + v * r[i + 5] + w * r[i + 8],
    )


def _mix6(r: list[float], i: int, u: float, v: float, w: float) -> tuple[float, ...]:
    """``u r[i:i+6] + v r[i+6:i+12] + w r[i+12:i+18]`` (interpolated symmetric tensor)."""
    j, k = i + 6, i + 12
    return (
        u * r[i] + v * r[j] + w * r[k],
        u * r[i + 1] + v * r[j + 1] + w * r[k + 1],
        u * r[i + 2] + v * r[j + 2] + w * r[k + 2],
        u * r[i + 3] + v * r[j + 3] + w * r[k + 3],
        u * r[i + 4] + v * r[j + 4] + w * r[k + 4],
        u * r[i + 5] + v * r[j + 5] + w * r[k + 5],
    )


def _safe_corner_normals(N: Array, face_normal: Array) -> Array:
    """Corner vertex normals per face; where their average vanishes (opposite normals at a
    knife edge), the face normal replaces all three."""
    bad = np.linalg.norm(N.sum(axis=1), axis=1) < 1e-9
    N = N.copy()
    N[bad] = face_normal[bad, None, :]
    return N


def _hull_equations(V: Array) -> Array | None:
    """Outward half-space equations ``A x + b <= 0`` (rows ``[A, b]``) of the convex hull."""
    try:
        return ConvexHull(V).equations
    except (QhullError, ValueError):
        return None


def _closest_on_triangles(p: Array, a: Array, ab: Array, ac: Array) -> tuple[Array, Array]:
    """Closest points of ``p`` on triangles ``(a, a+ab, a+ac)`` (vectorized Ericson, RTCD 5.1.5).

    Returns the points (n,3) and their barycentric coordinates (n,3)."""
    ap = p - a
    d1 = np.einsum("ij,ij->i", ab, ap)
    d2 = np.einsum("ij,ij->i", ac, ap)
    bp = ap - ab
    d3 = np.einsum("ij,ij->i", ab, bp)
    d4 = np.einsum("ij,ij->i", ac, bp)
    cp = ap - ac
    d5 = np.einsum("ij,ij->i", ab, cp)
    d6 = np.einsum("ij,ij->i", ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        den = va + vb + vc
        v = vb / den
        w = vc / den
        # Regions in reverse order of Ericson's early returns, so the first one wins.
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        m = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)
        v = np.where(m, 1.0 - t_bc, v)
        w = np.where(m, t_bc, w)
        t_ac = d2 / (d2 - d6)
        m = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        v = np.where(m, 0.0, v)
        w = np.where(m, t_ac, w)
        m = (d6 >= 0) & (d5 <= d6)
        v = np.where(m, 0.0, v)
        w = np.where(m, 1.0, w)
        t_ab = d1 / (d1 - d3)
        m = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        v = np.where(m, t_ab, v)
        w = np.where(m, 0.0, w)
        m = (d3 >= 0) & (d4 <= d3)
        v = np.where(m, 1.0, v)
        w = np.where(m, 0.0, w)
        m = (d1 <= 0) & (d2 <= 0)
        v = np.where(m, 0.0, v)
        w = np.where(m, 0.0, w)
    q = a + v[:, None] * ab + w[:, None] * ac
    return q, np.column_stack((1.0 - v - w, v, w))


# ---------------------------------------------------------------------- mesh generators
def icosphere(radius: float = 1.0, subdivisions: int = 3) -> tuple[Array, NDArray[np.int64]]:
    """Icosphere (outward faces): 20 * 4**subdivisions nearly equal triangles."""
    t = (1.0 + 5.0**0.5) / 2.0
    V = [
        [-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0],
        [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
        [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1],
    ]  # fmt: skip
    F = [
        [0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11],
        [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8],
        [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9],
        [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1],
    ]  # fmt: skip
    verts = [np.array(v, dtype=float) / np.linalg.norm(v) for v in V]
    for _ in range(subdivisions):
        cache: dict[tuple[int, int], int] = {}

        def mid(i: int, j: int, cache: dict[tuple[int, int], int] = cache) -> int:
            key = (min(i, j), max(i, j))
            if key not in cache:
                m = verts[i] + verts[j]
                verts.append(m / np.linalg.norm(m))
                cache[key] = len(verts) - 1
            return cache[key]

        newF = []
        for a, b, c in F:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            newF += [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
        F = newF
    return radius * np.array(verts), np.array(F, dtype=np.int64)


def _ring(radius: float, z: float, n: int) -> Array:
    """``n`` points on the circle of ``radius`` at height ``z``, counter-clockwise about +z."""
    ang = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return np.column_stack((radius * np.cos(ang), radius * np.sin(ang), np.full(n, z)))


def _grid_faces(rows: int, cols: int, wrap: bool = True) -> list[list[int]]:
    """Quads (split in two) between consecutive rings of ``cols`` vertices; ring r starts at
    r * cols. Counter-clockwise seen from outside when rings go from -z to +z and vertices turn
    counter-clockwise about +z."""
    F = []
    for r in range(rows - 1):
        for k in range(cols if wrap else cols - 1):
            k1 = (k + 1) % cols
            a, b = r * cols + k, r * cols + k1
            c, d = (r + 1) * cols + k1, (r + 1) * cols + k
            F += [[a, b, c], [a, c, d]]
    return F


def uv_sphere(
    radius: float = 1.0,
    n_lat: int = 16,
    n_lon: int = 32,
    lat_range: tuple[float, float] = (-np.pi / 2, np.pi / 2),
    close_poles: bool = True,
) -> tuple[Array, NDArray[np.int64]]:
    """UV sphere (outward faces) with ``n_lat`` latitude bands between ``lat_range``.

    A band that reaches a pole is closed with a pole vertex when ``close_poles``."""
    lo, hi = lat_range
    south = close_poles and np.isclose(lo, -np.pi / 2)
    north = close_poles and np.isclose(hi, np.pi / 2)
    lats = np.linspace(lo, hi, n_lat + 1)
    if south:
        lats = lats[1:]
    if north:
        lats = lats[:-1]
    V = list(np.concatenate([_ring(math.cos(la), math.sin(la), n_lon) for la in lats]))
    F = _grid_faces(len(lats), n_lon)
    if south:
        V.append(np.array([0.0, 0.0, -1.0]))
        s = len(V) - 1
        F += [[s, (k + 1) % n_lon, k] for k in range(n_lon)]
    if north:
        V.append(np.array([0.0, 0.0, 1.0]))
        t = len(V) - 1
        top = (len(lats) - 1) * n_lon
        F += [[t, top + k, top + (k + 1) % n_lon] for k in range(n_lon)]
    return radius * np.array(V), np.array(F, dtype=np.int64)


def _disk(radius: float, z: float, n_around: int, n_rings: int, up: bool) -> tuple[Array, list]:
    """Flat disk at height z with concentric rings (center vertex last); faces up or down."""
    rings = [_ring(r, z, n_around) for r in np.linspace(radius, radius / n_rings, n_rings)]
    V = list(np.concatenate(rings))
    F = _grid_faces(n_rings, n_around)  # outer -> inner rings: normal up
    V.append(np.array([0.0, 0.0, z]))
    c = len(V) - 1
    inner = (n_rings - 1) * n_around
    F += [[inner + k, inner + (k + 1) % n_around, c] for k in range(n_around)]
    if not up:
        F = [f[::-1] for f in F]
    return np.array(V), F


def capped_cylinder(
    radius: float = 0.01,
    height: float = 0.05,
    n_around: int = 48,
    n_rings: int | None = None,
    n_cap_rings: int | None = None,
) -> tuple[Array, NDArray[np.int64]]:
    """Closed cylinder about the z axis, centered at the origin, evenly tessellated: rings
    along the axis spaced about like the vertices around it, flat caps with concentric rings."""
    spacing = 2 * np.pi * radius / n_around
    if n_rings is None:
        n_rings = max(2, round(height / spacing) + 1)
    if n_cap_rings is None:
        n_cap_rings = max(1, round(radius / spacing))
    zs = np.linspace(-height / 2, height / 2, n_rings)
    side = np.concatenate([_ring(radius, z, n_around) for z in zs])
    F = _grid_faces(n_rings, n_around)
    V = [side]
    off = len(side)
    for z, up in ((height / 2, True), (-height / 2, False)):
        Vd, Fd = _disk(radius, z, n_around, n_cap_rings, up)
        # share the rim ring with the side (the disk's first ring is the rim)
        rim = (n_rings - 1) * n_around if up else 0
        Vd = Vd[n_around:]
        idx = np.concatenate((rim + np.arange(n_around), off + np.arange(len(Vd))))
        F += [list(idx[np.array(f)]) for f in Fd]
        V.append(Vd)
        off += len(Vd)
    return np.concatenate(V), np.array(F, dtype=np.int64)


def capsule_parts(
    radius: float = 0.01, length: float = 0.04, n_around: int = 48, n_lat: int = 12
) -> list[tuple[Array, NDArray[np.int64]]]:
    """A capsule about the z axis as three open parts: the tube (|z| <= length/2) and two
    hemispherical caps. Their union is the capsule surface; rims coincide."""
    spacing = 2 * np.pi * radius / n_around
    n_rings = max(2, round(length / spacing) + 1)
    zs = np.linspace(-length / 2, length / 2, n_rings)
    tube = np.concatenate([_ring(radius, z, n_around) for z in zs])
    parts = [(tube, np.array(_grid_faces(n_rings, n_around), dtype=np.int64))]
    Vn, Fn = uv_sphere(radius, n_lat, n_around, (0.0, np.pi / 2))
    Vs, Fs = uv_sphere(radius, n_lat, n_around, (-np.pi / 2, 0.0))
    parts.append((Vn + [0.0, 0.0, length / 2], Fn))
    parts.append((Vs - [0.0, 0.0, length / 2], Fs))
    return parts


def hemisphere_parts(
    radius: float = 0.02, n_lat: int = 12, n_lon: int = 48, closed: bool = True
) -> list[tuple[Array, NDArray[np.int64]]]:
    """A sphere split at z = 0 into two hemispheres: closed with flat disks (like a convex
    decomposition, cut faces included) or open shells."""
    parts = []
    for lat_range, up in (((0.0, np.pi / 2), False), ((-np.pi / 2, 0.0), True)):
        V, F = uv_sphere(radius, n_lat, n_lon, lat_range)
        if closed:
            Vd, Fd = _disk(radius, 0.0, n_lon, max(1, n_lat // 2), up)
            # equator ring: the first ring of the north part, the last ring (before the pole
            # vertex) of the south part
            rim = 0 if lat_range[0] == 0.0 else len(V) - 1 - n_lon
            idx = np.concatenate((rim + np.arange(n_lon), len(V) + np.arange(len(Vd) - n_lon)))
            F = np.concatenate((F, idx[np.array(Fd)]))
            V = np.concatenate((V, Vd[n_lon:]))
        parts.append((V, F))
    return parts
