"""Approximate geodesic tracer: osculating-circle arcs, snapping, crossing between parts."""

from __future__ import annotations

import numpy as np
import pytest

from hom.estimation.geodesic import (
    osculating_arc,
    trace_geodesic,
    trace_geodesic_face,
    transport_frame,
)
from hom.estimation.kinematics import surface_jacobian
from hom.estimation.surface import (
    Surface,
    capped_cylinder,
    capsule_parts,
    hemisphere_parts,
    icosphere,
    tangent_basis,
)
from hom.spatial import inv_T, make_T

R = 0.02


@pytest.fixture(scope="module")
def sphere() -> Surface:
    return Surface(*icosphere(R, 3))


@pytest.fixture(scope="module")
def cylinder() -> Surface:
    return Surface(*capped_cylinder(0.01, 0.04, n_around=32))


def trace(surface, p, frame, g, T, n):
    face = None
    for _ in range(n):
        p, frame, face = trace_geodesic_face(surface, p, frame, g, T / n, face)
    return p, frame, face


def test_osculating_arc_lies_on_the_circle_and_tends_to_a_line():
    p, n, d = np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0])
    for s in (0.1, 1.0, 3.0):
        q = osculating_arc(p, n, d, 1.0, s)  # unit circle about the origin
        assert np.allclose(q, [np.sin(s), 0.0, np.cos(s)])
    assert np.allclose(osculating_arc(p, n, d, 0.0, 0.3), p + 0.3 * d)
    assert np.allclose(osculating_arc(p, n, d, 1e-9, 0.3), p + 0.3 * d, atol=1e-9)
    q = osculating_arc(p, n, d, -2.0, 0.5)  # concave: bends toward the normal
    assert q[2] > 1.0


def test_transport_frame_is_rotation_about_the_common_perpendicular():
    F = np.eye(3)
    a = 0.3
    n_new = np.array([np.cos(a), np.sin(a), 0.0])
    G = transport_frame(F, n_new)
    assert np.allclose(G[:, 0], n_new)
    assert np.allclose(G[:, 1], [-np.sin(a), np.cos(a), 0.0])
    assert np.allclose(G[:, 2], [0.0, 0.0, 1.0])
    assert np.allclose(G.T @ G, np.eye(3)) and np.linalg.det(G) == pytest.approx(1.0)


def test_great_circle_lands_on_the_analytic_point(sphere):
    hit = sphere.closest_point([R, 0.001, 0.002])
    frame0 = tangent_basis(hit.normal, [0.2, 1.0, 0.4])
    L, v = np.pi * R / 2, 0.05
    g = v * np.array([np.cos(0.3), np.sin(0.3)])
    d0 = frame0[:, 1:] @ g / v
    expected = R * (np.cos(L / R) * hit.normal + np.sin(L / R) * d0)
    errors = []
    for n in (8, 32, 128):
        p, frame, _ = trace(sphere, hit.point, frame0, g, L / v, n)
        errors.append(np.linalg.norm(p - expected))
        # transported direction of travel is the great circle's tangent there: -n0
        assert frame[:, 1:] @ g / v @ (-hit.normal) > 0.999
    assert errors[-1] < 4e-3 * R  # the mesh's own error (facets, interpolated normals)
    assert errors[0] > errors[1] > errors[-1]


def test_cylinder_around_returns_and_along_moves_straight(cylinder):
    r = 0.01
    hit = cylinder.closest_point([0.02, 0.0, 0.001])
    frame0 = tangent_basis(hit.normal, [0.0, 0.0, 1.0])  # y along the axis, z around it
    v = 0.05
    errors = []
    for n in (32, 128):
        p, frame, _ = trace(cylinder, hit.point, frame0, [0.0, v], 2 * np.pi * r / v, n)
        errors.append(np.linalg.norm(p - hit.point))
        assert np.allclose(frame[:, 1], frame0[:, 1], atol=1e-9)  # y stays along the axis
    # 32 facets around: the error floor is the mesh's (facet perimeter 0.16% short of 2 pi r,
    # facets tilted up to 5.6 deg against the interpolated normal), not the step
    assert max(errors) < 2e-2 * r
    p, frame, _ = trace(cylinder, hit.point, frame0, [v, 0.0], 0.015 / v, 20)
    assert np.allclose(p, hit.point + [0.0, 0.0, 0.015], atol=1e-9)
    assert np.allclose(frame, frame0, atol=1e-9)
    # half way round at 45 deg to the axis: a helix, rising by pi r (cylinder: |z| <= 0.02)
    hit = cylinder.closest_point([0.02, 0.0, -0.016])
    frame0 = tangent_basis(hit.normal, [0.0, 0.0, 1.0])
    g = v * np.array([1.0, 1.0]) / np.sqrt(2)
    T = np.pi * r * np.sqrt(2) / v
    p, _, _ = trace(cylinder, hit.point, frame0, g, T, 64)
    assert np.allclose(p, [-r, 0.0, -0.016 + np.pi * r], atol=2e-2 * r)


def test_crossing_from_the_tube_onto_a_capsule_cap():
    r, length = 0.01, 0.04
    s = Surface.from_parts(capsule_parts(r, length, 48, 12))
    hit = s.closest_point([0.02, 0.0, 0.0])
    frame0 = tangent_basis(hit.normal, [0.0, 0.0, 1.0])
    v, L = 0.05, length / 2 + np.pi * r / 4  # to the tube's end, then 45 deg over the cap
    p, frame, face = trace(s, hit.point, frame0, [v, 0.0], L / v, 100)
    expected = [r * np.cos(np.pi / 4), 0.0, length / 2 + r * np.sin(np.pi / 4)]
    assert s.face_part[face] == 1
    assert np.allclose(p, expected, atol=5e-3 * r)
    assert np.allclose(
        frame[:, 0], np.array(expected - np.array([0, 0, length / 2])) / r, atol=1e-2
    )


def test_crossing_between_closed_hemispheres():
    s = Surface.from_parts(hemisphere_parts(R, 12, 48, closed=True))
    lat0 = np.radians(30)
    hit = s.closest_point(R * np.array([np.cos(lat0), 0.0, np.sin(lat0)]))
    assert hit.part == 0
    frame0 = tangent_basis(hit.normal, [0.0, 0.0, -1.0])  # y points south along the meridian
    v = 0.05
    p, _, face = trace(s, hit.point, frame0, [v, 0.0], R * np.radians(60) / v, 60)
    assert s.face_part[face] == 1
    assert np.allclose(p, R * np.array([np.cos(lat0), 0.0, -np.sin(lat0)]), atol=5e-3 * R)


def test_one_step_body_twist_matches_surface_jacobian():
    """The tracer and G(K) agree: the frame's body twist over one small step is G(K) g, up to
    the mesh (libigl's curvature, facets tilted against the interpolated normal)."""
    sphere = Surface(*icosphere(R, 4))
    hit = sphere.closest_point([0.3, -0.2, 1.0])
    frame = tangent_basis(hit.normal, [1.0, 0.0, 0.0])
    g, dt = np.array([0.03, -0.02]), 1e-4
    p1, frame1 = trace_geodesic(sphere, hit.point, frame, g, dt)
    T0, T1 = make_T(frame, hit.point), make_T(frame1, p1)
    M = inv_T(T0) @ T1
    V = np.array([M[2, 1], M[0, 2], M[1, 0], M[0, 3], M[1, 3], M[2, 3]]) / dt
    K = sphere.curvature_tensor(hit.point, hit.face, frame)
    expected = surface_jacobian(K) @ g
    assert np.allclose(K, np.eye(2) / R, atol=0.03 / R)
    assert np.allclose(V[:3], expected[:3], atol=0.05 * np.linalg.norm(g) / R)
    assert np.allclose(V[3:], expected[3:], atol=0.05 * np.linalg.norm(g))


def test_zero_velocity_is_identity(sphere):
    hit = sphere.closest_point([0.0, 0.0, 1.0])
    frame = tangent_basis(hit.normal)
    p, f = trace_geodesic(sphere, hit.point, frame, [0.0, 0.0], 0.002)
    assert np.array_equal(p, hit.point) and np.array_equal(f, frame)
