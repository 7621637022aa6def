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

Closest point is vectorized numpy over candidate triangles, pre-filtered with per-triangle
bounding spheres (centroid, radius): the distance to the nearest centroid bounds the answer
from above, ``|p - c_i| - rho_i`` bounds triangle i from below, and only triangles whose lower
bound beats the upper bound are tested exactly.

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


def cross3(a: Array, b: Array) -> Array:
    """Cross product of two 3-vectors (``np.cross`` costs ~20x more on single vectors)."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0))


def tangent_basis(n: ArrayLike, y_hint: ArrayLike | None = None) -> Array:
    """Frame ``[n, y, z]`` (3x3, columns) with ``y`` the projection of ``y_hint`` on the plane
    normal to ``n`` (an arbitrary tangent when the hint is absent or parallel to ``n``) and
    ``z = n x y``."""
    n = np.asarray(n, dtype=float)
    n = n / math.sqrt(n @ n)
    y = None
    if y_hint is not None:
        y = np.asarray(y_hint, dtype=float)
        y = y - (y @ n) * n
        ny = math.sqrt(y @ y)
        y = y / ny if ny > 1e-9 else None
    if y is None:
        a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        y = a - (a @ n) * n
        y /= math.sqrt(y @ y)
    return np.column_stack((n, y, cross3(n, y)))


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
    def _precompute(self, leaf_size: int = 24) -> None:
        V, F = self.vertices, self.faces
        a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
        ab, ac = b - a, c - a
        cent = (a + b + c) / 3.0
        rho = np.sqrt(np.max([np.sum((x - cent) ** 2, axis=1) for x in (a, b, c)], axis=0))
        # Leaves of a median-split tree over triangle centroids; triangles sorted by leaf.
        leaves = _median_split(cent, np.arange(len(F)), leaf_size)
        order = np.concatenate(leaves)
        self._order = order
        self._a, self._ab, self._ac = a[order], ab[order], ac[order]
        self._centroid, self._rho = cent[order], rho[order]
        nrm = np.cross(self._ab, self._ac)
        unit_normal = nrm / np.linalg.norm(nrm, axis=1, keepdims=True)
        self._affine = _affine_rows(self._a, self._ab, self._ac, unit_normal)
        bc = self._ac - self._ab
        self._edge_sq = np.column_stack(
            [np.einsum("ij,ij->i", u, u) for u in (self._ab, self._ac, bc)]
        )
        self._corners = V[F[order]]  # (M, 3, 3): rows a, b, c
        self._corner_normals = _safe_corner_normals(self.vertex_normals[F[order]], unit_normal)
        self._sorted_part = self.face_part[order]
        self._centroid_sq = np.einsum("ij,ij->i", self._centroid, self._centroid)
        starts = np.cumsum([0] + [len(leaf) for leaf in leaves])
        self._leaf_ranges = [np.arange(s, e) for s, e in zip(starts[:-1], starts[1:], strict=True)]
        centers, radii, reps = [], [], []
        for s, e in zip(starts[:-1], starts[1:], strict=True):
            cc = self._centroid[s:e]
            center = cc.mean(axis=0)
            dist = np.linalg.norm(cc - center, axis=1)
            centers.append(center)
            radii.append(np.max(dist + self._rho[s:e]))
            reps.append(cc[np.argmin(dist)])  # a point on the surface: an upper bound
        self._leaf_center = np.array(centers)
        self._leaf_radius = np.array(radii)
        self._leaf_rep = np.array(reps)
        self._leaf_center_sq = np.einsum("ij,ij->i", self._leaf_center, self._leaf_center)
        self._leaf_rep_sq = np.einsum("ij,ij->i", self._leaf_rep, self._leaf_rep)

    def closest_point(self, p: ArrayLike) -> SurfacePoint:
        """Closest point on the union of the parts to ``p``, with outward normal and face.

        Exact (same answer as :meth:`closest_point_bruteforce`); bounding spheres of leaf
        groups and of triangles only prune triangles that cannot be nearest. Squared distances
        are expanded as ``|p|^2 - 2 c.p + |c|^2`` so each level is one matrix-vector product."""
        p = np.asarray(p, dtype=float)
        pp = p @ p
        dl = np.sqrt(np.maximum(pp - 2.0 * (self._leaf_center @ p) + self._leaf_center_sq, 0.0))
        upper = np.sqrt(max(pp + (self._leaf_rep_sq - 2.0 * (self._leaf_rep @ p)).min(), 0.0))
        near = np.flatnonzero(dl - self._leaf_radius <= upper)
        if len(near) == 1:
            idx = self._leaf_ranges[near[0]]
        else:
            idx = np.concatenate([self._leaf_ranges[i] for i in near])
        dc = np.sqrt(np.maximum(pp - 2.0 * (self._centroid[idx] @ p) + self._centroid_sq[idx], 0.0))
        idx = idx[dc - self._rho[idx] <= min(upper, dc.min())]
        return self._nearest_of(p, idx)

    def closest_point_bruteforce(self, p: ArrayLike) -> SurfacePoint:
        """Reference closest point over all faces (no pruning, Ericson's region tests)."""
        p = np.asarray(p, dtype=float)
        q, bary = _closest_on_triangles(p, self._a, self._ab, self._ac)
        d2 = np.sum((q - p) ** 2, axis=1)
        k = int(np.argmin(d2))
        n = bary[k] @ self._corner_normals[k]
        return SurfacePoint(
            q[k], n / np.linalg.norm(n), int(self._order[k]), int(self._sorted_part[k]),
            bary[k], float(np.sqrt(d2[k])),
        )  # fmt: skip

    def _nearest_of(self, p: Array, idx: NDArray[np.int64]) -> SurfacePoint:
        """Exact nearest triangle among sorted-triangle indices ``idx``.

        Squared distance: ``h^2`` (plane) when the projection is inside the triangle, else the
        least of the three clamped edge projections. Every quantity before clamping is affine
        in ``p`` (see :func:`_affine_rows`), so one gathered matrix-vector product gives them
        all and a dozen array operations finish the job."""
        ph = np.ones(4)
        ph[:3] = p
        X = (self._affine[idx].reshape(-1, 4) @ ph).reshape(-1, 15)
        pp = p @ p
        inside = X[:, 3:6].min(axis=1) >= 0.0
        T = np.minimum(np.maximum(X[:, 6:9], 0.0), 1.0)
        E = X[:, 9:12] - T * (2.0 * X[:, 12:15] - T * self._edge_sq[idx])
        dist2 = np.where(inside, X[:, 2] * X[:, 2], E.min(axis=1) + pp)
        k = int(np.argmin(dist2))
        if inside[k]:
            bary = X[k, [5, 3, 4]]
        else:
            j = int(np.argmin(E[k]))
            tk = float(T[k, j])
            bary = np.array(((1.0 - tk, tk, 0.0), (1.0 - tk, 0.0, tk), (0.0, 1.0 - tk, tk))[j])
        i = int(idx[k])
        n = bary @ self._corner_normals[i]
        return SurfacePoint(
            bary @ self._corners[i],
            n / math.sqrt(n @ n),
            int(self._order[i]),
            int(self._sorted_part[i]),
            bary,
            math.sqrt(max(float(dist2[k]), 0.0)),
        )

    # ------------------------------------------------------------------ curvature
    def barycentric(self, point: ArrayLike, face: int) -> Array:
        """Barycentric coordinates of ``point`` projected on ``face`` (clamped to the face)."""
        a, b, c = self.vertices[self.faces[face]]
        v0, v1, v2 = b - a, c - a, np.asarray(point, dtype=float) - a
        d00, d01, d11 = v0 @ v0, v0 @ v1, v1 @ v1
        d20, d21 = v2 @ v0, v2 @ v1
        den = d00 * d11 - d01 * d01
        v = (d11 * d20 - d01 * d21) / den
        w = (d00 * d21 - d01 * d20) / den
        bary = np.maximum(np.array([1.0 - v - w, v, w]), 0.0)
        return bary / bary.sum()

    def normal_at(self, point: ArrayLike, face: int) -> Array:
        """Interpolated outward unit normal at ``point`` on ``face``."""
        n = self.barycentric(point, face) @ self.vertex_normals[self.faces[face]]
        return n / math.sqrt(n @ n)

    def shape_tensor(self, point: ArrayLike, face: int) -> tuple[Array, Array]:
        """Interpolated 3x3 shape tensor ``S`` (projected on the tangent plane) and normal ``n``
        at ``point`` on ``face``. The normal curvature along a unit tangent d is ``d^T S d``."""
        w = self.barycentric(point, face)
        idx = self.faces[face]
        n = w @ self.vertex_normals[idx]
        n /= math.sqrt(n @ n)
        S = (w @ self.vertex_shape_tensors[idx].reshape(3, 9)).reshape(3, 3)
        P = np.eye(3) - np.outer(n, n)
        S = P @ S @ P
        return 0.5 * (S + S.T), n

    def normal_curvature(self, point: ArrayLike, face: int, d: Array) -> float:
        """Normal curvature ``d^T S d`` along the unit tangent ``d`` at ``point`` on ``face``."""
        w = self.barycentric(point, face)
        S = (w @ self.vertex_shape_tensors[self.faces[face]].reshape(3, 9)).reshape(3, 3)
        return float(d @ S @ d)

    def curvature_tensor(self, point: ArrayLike, face: int, frame: ArrayLike) -> Array:
        """2x2 curvature tensor ``K`` in the tangent basis ``(y, z)`` of ``frame`` (columns
        ``n, y, z``): ``K = [y z]^T S [y z]``, positive for convex surfaces."""
        S, _ = self.shape_tensor(point, face)
        T = np.asarray(frame, dtype=float)[:, 1:3]
        K = T.T @ S @ T
        return 0.5 * (K + K.T)

    def curvature_at(self, point: ArrayLike, face: int) -> PrincipalCurvature:
        """Vertex-interpolated principal curvatures ``k1 >= k2`` and directions at ``point``."""
        S, n = self.shape_tensor(point, face)
        T = tangent_basis(n)[:, 1:3]
        lam, vec = np.linalg.eigh(T.T @ S @ T)
        d1, d2 = T @ vec[:, 1], T @ vec[:, 0]
        return PrincipalCurvature(float(lam[1]), float(lam[0]), d1, d2, n)


def _safe_corner_normals(N: Array, face_normal: Array) -> Array:
    """Corner vertex normals per face; where their average vanishes (opposite normals at a
    knife edge), the face normal replaces all three."""
    bad = np.linalg.norm(N.sum(axis=1), axis=1) < 1e-9
    N = N.copy()
    N[bad] = face_normal[bad, None, :]
    return N


def _affine_rows(a: Array, ab: Array, ac: Array, n: Array) -> Array:
    """Per triangle, 15 affine maps ``r . [p, 1]`` (shape (M, 15, 4)) used by the exact
    point-triangle distance: d1 = ab.(p-a), d2 = ac.(p-a), h = n.(p-a); barycentric
    (v, w, u = 1-v-w) of the plane projection; unclamped edge parameters on ab, ac, bc;
    ``|p - o|^2 - |p|^2`` for the edge origins (a, a, b); and ``(p - o).u`` for the edges."""
    M = len(a)
    one = np.zeros((M, 4))
    one[:, 3] = 1.0

    def lin(u: Array) -> Array:  # u.(p - a)
        return np.column_stack((u, -np.einsum("ij,ij->i", u, a)))

    aa = np.einsum("ij,ij->i", ab, ab)[:, None]
    bc = np.einsum("ij,ij->i", ab, ac)[:, None]
    cc = np.einsum("ij,ij->i", ac, ac)[:, None]
    ee = aa - 2.0 * bc + cc
    det = aa * cc - bc**2
    d1, d2, h = lin(ab), lin(ac), lin(n)
    v = (cc * d1 - bc * d2) / det
    w = (aa * d2 - bc * d1) / det
    u = one - v - w
    bpe = d2 - d1 + (aa - bc) * one  # (p - b).(c - b)
    q0 = np.column_stack((-2.0 * a, np.einsum("ij,ij->i", a, a)))  # |p - a|^2 - |p|^2
    qb = q0 - 2.0 * d1 + aa * one  # |p - b|^2 - |p|^2
    rows = (d1, d2, h, v, w, u, d1 / aa, d2 / cc, bpe / ee, q0, q0, qb, d1, d2, bpe)
    return np.ascontiguousarray(np.stack(rows, axis=1))


def _median_split(cent: Array, idx: NDArray[np.int64], leaf_size: int) -> list[NDArray[np.int64]]:
    """Split triangle indices at the median centroid along the longest axis, recursively."""
    if len(idx) <= leaf_size:
        return [idx]
    pts = cent[idx]
    axis = int(np.argmax(np.ptp(pts, axis=0)))
    order = idx[np.argsort(pts[:, axis], kind="stable")]
    half = len(order) // 2
    return _median_split(cent, order[:half], leaf_size) + _median_split(
        cent, order[half:], leaf_size
    )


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
