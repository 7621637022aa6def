"""Fewer vertices for a convex contact part, within a stated distance of its surface.

A hydroelastic contact surface has one polygon per pair of crossing elements of the two
meshes, so a part with many small faces makes many polygons, and the plant's time per step
grows with them (README, "Speed"). :func:`simplify_hull` drops the hull vertices that the
shape does not need: greedily, the vertex whose removal moves the surface least first,
while every vertex of the *original* hull stays within ``tol`` of the new hull. The new
hull lies inside the old (its vertices are a subset), so ``tol`` bounds the Hausdorff
distance between the two surfaces: the farthest point of a convex polytope from a convex
set is one of its vertices.

Unlike the farthest-point rule used for hand links (:mod:`hom.geometry.collision`, a vertex
budget), this keeps the shape to a distance: a prism (two equal rings) keeps its ring
vertices where the cross-section bends, and loses those on its nearly straight runs.
"""

from __future__ import annotations

import heapq

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import ConvexHull, QhullError

Array = NDArray[np.float64]

__all__ = ["simplify_hull", "simplified_parts", "distance_to_hull"]

VERSION = "1"  # bump when the simplification changes (it keys the cached parts)


def distance_to_hull(points: ArrayLike, hull_points: ArrayLike) -> Array:
    """Euclidean distance (m) of each of ``points`` to the convex hull of ``hull_points``;
    0 inside. Exact: the distance to the nearest hull triangle for points outside."""
    P = np.asarray(points, float).reshape(-1, 3)
    h = ConvexHull(np.asarray(hull_points, float))
    plane = P @ h.equations[:, :3].T + h.equations[:, 3]  # signed, outward normals
    out = np.zeros(len(P))
    outside = plane.max(axis=1) > 0.0
    if outside.any():
        T = h.points[h.simplices]  # (m, 3, 3)
        out[outside] = _point_triangle_distance(P[outside], T).min(axis=1)
    return out


def simplify_hull(V: ArrayLike, tol: float, min_vertices: int = 8) -> Array:
    """A subset of the hull vertices of ``V`` whose hull is within ``tol`` (m) of every
    original hull vertex (so of the whole original surface), with as few vertices as the
    greedy order finds; never fewer than ``min_vertices``. Deterministic."""
    if tol < 0.0:
        raise ValueError(f"tol must be >= 0, got {tol}")
    P = np.asarray(V, float).reshape(-1, 3)
    P = P[ConvexHull(P).vertices]
    P = P[np.lexsort(P.T[::-1])]  # a fixed order: the result does not depend on V's
    n = len(P)
    keep = np.ones(n, bool)
    if tol == 0.0 or n <= min_vertices:
        return P

    def cost(i: int) -> float:
        # how far vertex i (and every vertex removed so far) lies from the hull without i
        trial = keep.copy()
        trial[i] = False
        try:
            return float(distance_to_hull(P[~trial], P[trial]).max())
        except (QhullError, ValueError):  # the rest is flat: i must stay
            return np.inf

    heap = [(cost(i), i) for i in range(n)]
    heapq.heapify(heap)
    while heap and keep.sum() > min_vertices:
        c, i = heapq.heappop(heap)
        if c > tol:
            break
        fresh = cost(i)  # removals since c was computed may have raised it
        if fresh > c + 1e-15:
            if fresh <= tol:
                heapq.heappush(heap, (fresh, i))
            continue
        keep[i] = False
    return P[keep]


def simplified_parts(parts: list, tol: float) -> list:
    """Each convex part ``(V, F)`` of ``parts`` as the hull of :func:`simplify_hull` (``tol``,
    m): ``[(V, F)]``, faces outward. ``tol == 0`` returns ``parts``. A few seconds for a tool's
    parts, once: the user cache keeps them, keyed by the parts' content and ``tol``."""
    from hom.cache import content_key, entry_dir
    from hom.geometry.convex_parts import convex_hull, read_parts, write_parts

    if tol == 0.0:
        return parts
    key = content_key("hull-simplify", VERSION, repr(float(tol)),
                      *[np.ascontiguousarray(a).tobytes() for part in parts for a in part])
    path = entry_dir("contact_parts", key) / "parts.npz"
    cached = read_parts(path)
    if cached is not None and len(cached) == len(parts):
        return cached
    out = [convex_hull(simplify_hull(V, tol)) for V, _ in parts]
    write_parts(path, out)
    return out


def _point_triangle_distance(P: Array, T: Array) -> Array:
    """Distances (len(P), len(T)) from points to triangles (Ericson, Real-Time Collision
    Detection, 5.1.5), vectorized."""
    a, b, c = T[:, 0][None], T[:, 1][None], T[:, 2][None]
    p = P[:, None, :]
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = _dot(ab, ap), _dot(ac, ap)
    bp = p - b
    d3, d4 = _dot(ab, bp), _dot(ac, bp)
    cp = p - c
    d5, d6 = _dot(ab, cp), _dot(ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    denom = va + vb + vc
    with np.errstate(divide="ignore", invalid="ignore"):
        v = vb / denom
        w = vc / denom
        q = a + ab * v[..., None] + ac * w[..., None]  # interior
        # edges
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    e_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
    e_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
    e_bc = (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0)
    q = np.where(e_bc[..., None], b + (c - b) * t_bc[..., None], q)
    q = np.where(e_ac[..., None], a + ac * t_ac[..., None], q)
    q = np.where(e_ab[..., None], a + ab * t_ab[..., None], q)
    # vertices
    q = np.where(((d6 >= 0) & (d5 <= d6))[..., None], c, q)
    q = np.where(((d3 >= 0) & (d4 <= d3))[..., None], b, q)
    q = np.where(((d1 <= 0) & (d2 <= 0))[..., None], a, q)
    return np.linalg.norm(p - q, axis=-1)


def _dot(x: Array, y: Array) -> Array:
    return np.einsum("...k,...k->...", x, y)
