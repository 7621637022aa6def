"""Hull simplification within a distance: analytic cases (box, prism of a circle, sphere)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from hom.geometry.hull_simplify import (
    _point_triangle_distance,
    distance_to_hull,
    simplified_parts,
    simplify_hull,
)


def _box(n_edge: int = 1) -> np.ndarray:
    """The unit cube's corners, with ``n_edge - 1`` extra points along every edge."""
    pts = []
    for axis in range(3):
        for a in (0.0, 1.0):
            for b in (0.0, 1.0):
                for t in np.linspace(0.0, 1.0, n_edge + 1):
                    p = np.empty(3)
                    p[axis] = t
                    p[(axis + 1) % 3], p[(axis + 2) % 3] = a, b
                    pts.append(p)
    return np.unique(np.round(np.array(pts), 12), axis=0)


def _prism(n: int, r: float, h: float) -> np.ndarray:
    th = 2 * np.pi * np.arange(n) / n
    ring = np.column_stack((r * np.cos(th), r * np.sin(th)))
    return np.vstack((np.column_stack((ring, np.zeros(n))), np.column_stack((ring, np.full(n, h)))))


def test_distance_to_a_cube_face_edge_and_corner():
    cube = _box()
    P = np.array([[0.5, 0.5, 0.5], [2.0, 0.5, 0.5], [2.0, 2.0, 0.5], [2.0, 2.0, 2.0],
                  [-0.25, 0.5, 0.5], [1.0, 1.0, 1.0]])
    d = distance_to_hull(P, cube)
    np.testing.assert_allclose(d, [0.0, 1.0, math.sqrt(2), math.sqrt(3), 0.25, 0.0], atol=1e-12)


def _reference_point_triangle(p, a, b, c) -> float:
    n = np.cross(b - a, c - a)
    n = n / np.linalg.norm(n)
    q = p - (p - a) @ n * n  # projection onto the plane
    # inside the triangle: same side of every edge
    inside = all(np.cross(v1 - v0, q - v0) @ n >= 0 for v0, v1 in ((a, b), (b, c), (c, a)))
    if inside:
        return abs((p - a) @ n)

    def seg(p, u, v):
        t = np.clip((p - u) @ (v - u) / ((v - u) @ (v - u)), 0.0, 1.0)
        return np.linalg.norm(p - (u + t * (v - u)))

    return min(seg(p, a, b), seg(p, b, c), seg(p, c, a))


def test_point_triangle_distance_matches_a_plain_reference():
    rng = np.random.default_rng(3)
    T = rng.normal(size=(20, 3, 3))
    P = rng.normal(size=(30, 3)) * 2.0
    D = _point_triangle_distance(P, T)
    ref = np.array([[_reference_point_triangle(p, *t) for t in T] for p in P])
    np.testing.assert_allclose(D, ref, atol=1e-12)


def test_points_bulging_off_the_edges_go_within_their_bulge():
    box = _box(n_edge=5)  # 8 corners + 4 points on each of 12 edges
    assert len(box) == 8 + 48
    corner = np.all((box == 0.0) | (box == 1.0), axis=1)
    e = box[~corner]
    along = (e != 0.0) & (e != 1.0)  # the coordinate that runs along the point's edge
    t = e[along]
    bulge = 1e-7 * 4 * t * (1 - t)  # a strictly convex arc, 1e-7 at the middle
    e += np.where(along, 0.0, np.sign(e - 0.5)) * bulge[:, None]
    box[~corner] = e
    assert len(ConvexHull(box).vertices) == len(box)  # each bulging point is a hull vertex
    assert len(simplify_hull(box, tol=1e-8)) == len(box)  # the bulge (1e-7) is over tol
    out = simplify_hull(box, tol=2e-7)
    assert len(out) == 8
    np.testing.assert_allclose(np.sort(out, axis=0), np.sort(_box(), axis=0), atol=0)


def test_zero_tolerance_keeps_every_hull_vertex():
    P = _prism(24, 0.006, 0.02)
    out = simplify_hull(P, 0.0)
    assert len(out) == 48
    assert distance_to_hull(P, out).max() == 0.0


@pytest.mark.parametrize("tol", [2e-5, 5e-5, 2e-4])
def test_circle_prism_within_tolerance_and_near_the_fewest_vertices(tol):
    """A 96-gon prism of radius 6 mm: a regular m-gon inscribed in it is within
    ``r (1 - cos(pi/m))`` of it, so any valid ring needs at least the m where that reaches
    ``tol``; the greedy result stays within ``tol`` and within twice that count."""
    r, n = 0.006, 96
    P = _prism(n, r, 0.02)
    out = simplify_hull(P, tol)
    assert distance_to_hull(P, out).max() <= tol + 1e-15
    m_min = math.ceil(math.pi / math.acos(1.0 - tol / r))
    for z in (0.0, 0.02):  # each ring on its own
        ring = int(np.sum(out[:, 2] == z))
        assert m_min <= ring <= max(2 * m_min, 8), (z, ring, m_min)


def test_sphere_within_tolerance_and_order_independent():
    rng = np.random.default_rng(0)
    P = rng.normal(size=(150, 3))
    P = 0.01 * P / np.linalg.norm(P, axis=1, keepdims=True)
    out = simplify_hull(P, 5e-4)
    assert len(out) < 0.8 * len(P)
    assert distance_to_hull(P, out).max() <= 5e-4 + 1e-15
    # the new hull is inside the old one: every new vertex is an old one
    assert all(np.any(np.all(P == v, axis=1)) for v in out)
    again = simplify_hull(P[rng.permutation(len(P))], 5e-4)
    np.testing.assert_array_equal(out, again)


def test_min_vertices_and_bad_tolerance():
    P = _prism(64, 0.006, 0.02)
    assert len(simplify_hull(P, 1.0, min_vertices=12)) == 12
    with pytest.raises(ValueError, match="tol"):
        simplify_hull(P, -1e-6)


def test_simplified_parts_are_cached_hulls(tmp_path, monkeypatch):
    monkeypatch.setenv("HOM_CACHE_DIR", str(tmp_path))
    parts = [(_prism(48, 0.006, 0.02), None), (_box(3) + 2.0, None)]
    parts = [(P, ConvexHull(P).simplices) for P, _ in parts]
    out = simplified_parts(parts, 5e-5)
    assert len(out) == 2
    for (P, _), (V, F) in zip(parts, out, strict=True):
        assert distance_to_hull(P, V).max() <= 5e-5 + 1e-15
        # outward faces: positive volume
        a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
        assert np.einsum("ij,ij->", a, np.cross(b, c)) > 0
    assert len(list(tmp_path.rglob("parts.npz"))) == 1
    again = simplified_parts(parts, 5e-5)  # from the cache
    for (V0, F0), (V1, F1) in zip(out, again, strict=True):
        np.testing.assert_array_equal(V0, V1)
        np.testing.assert_array_equal(F0, F1)
    assert simplified_parts(parts, 0.0) is parts
