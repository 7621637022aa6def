"""The fast paths (libigl AABB closest point, float arithmetic in the tracer, the filter and the
roll-slide solve) against plain numpy references written from the same equations."""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest

from hom.estimation.filter import ComplementaryFilter
from hom.estimation.geodesic import (
    osculating_arc,
    trace_geodesic,
    trace_geodesic_face,
    transport_frame,
)
from hom.estimation.kinematics import ROLL_SLIDE_ROWS, roll_slide_gdot, roll_slide_matrix
from hom.estimation.surface import (
    Surface,
    capsule_parts,
    hemisphere_parts,
    icosphere,
    tangent_basis,
    uv_sphere,
)

R = 0.02


def bumpy(n_lat: int = 16, n_lon: int = 24) -> Surface:
    """A non-convex closed mesh: a UV sphere with radial bumps."""
    V, F = uv_sphere(1.0, n_lat, n_lon)
    lat = np.arcsin(np.clip(V[:, 2], -1, 1))
    lon = np.arctan2(V[:, 1], V[:, 0])
    r = R * (1 + 0.15 * np.sin(3 * lon) * np.cos(lat) ** 2 * np.sin(2 * lat + 0.3))
    return Surface(V * r[:, None], F)


@pytest.fixture(scope="module")
def sphere() -> Surface:
    return Surface(*icosphere(R, 3))


SURFACES = {
    "bumpy": bumpy,
    "capsule": lambda: Surface.from_parts(capsule_parts(0.01, 0.04, 24, 6)),
    "closed hemispheres": lambda: Surface.from_parts(hemisphere_parts(R, 8, 24, closed=True)),
}


@pytest.mark.parametrize("name", list(SURFACES))
def test_aabb_closest_point_matches_bruteforce_on_nonconvex_and_multipart(name):
    s = SURFACES[name]()
    rng = np.random.default_rng(4)
    lo, hi = s.vertices.min(axis=0), s.vertices.max(axis=0)
    pts = rng.uniform(lo - 0.3 * (hi - lo), hi + 0.3 * (hi - lo), size=(120, 3))
    on = [s.closest_point(q).point + 1e-5 * rng.normal(size=3) for q in pts[:40]]
    for p in np.concatenate((pts, on)):
        a, b = s.closest_point(p), s.closest_point_bruteforce(p)
        assert a.distance == pytest.approx(b.distance, abs=1e-12)
        assert np.linalg.norm(a.point - p) == pytest.approx(a.distance, abs=1e-12)
        f = s.faces[a.face]
        assert np.allclose(a.bary @ s.vertices[f], a.point, atol=1e-12)
        assert a.bary.min() >= 0.0 and a.bary.sum() == pytest.approx(1.0)
        assert a.part == s.face_part[a.face]
        assert np.linalg.norm(a.normal) == pytest.approx(1.0)
        if a.face == b.face:  # (ties, e.g. at a vertex, may pick another face)
            assert np.allclose(a.normal, b.normal, atol=1e-12)
            assert np.allclose(a.bary, b.bary, atol=1e-9)


def test_pickle_and_deepcopy_rebuild_the_tree(sphere):
    rng = np.random.default_rng(5)
    for s2 in (pickle.loads(pickle.dumps(sphere)), copy.deepcopy(sphere)):
        for p in rng.normal(size=(20, 3)) * R:
            a, b = sphere.closest_point(p), s2.closest_point(p)
            assert a.face == b.face and np.array_equal(a.point, b.point)


def test_float_curvature_matches_numpy_formulas(sphere):
    """K = [y z]^T P S P [y z] and kappa = d^T S d from the interpolated vertex tensors."""
    s = bumpy()
    rng = np.random.default_rng(6)
    for q in rng.normal(size=(40, 3)) * R:
        hit = s.closest_point(q)
        idx = s.faces[hit.face]
        w = hit.bary
        S = np.einsum("i,ijk->jk", w, s.vertex_shape_tensors[idx])
        n = w @ s.vertex_normals[idx]
        n /= np.linalg.norm(n)
        P = np.eye(3) - np.outer(n, n)
        frame = tangent_basis(hit.normal, rng.normal(size=3))
        T = frame[:, 1:]
        assert np.allclose(
            s.curvature_tensor(hit.point, hit.face, frame), T.T @ P @ S @ P @ T, rtol=1e-12,
            atol=1e-9,
        )  # fmt: skip
        d = T @ rng.normal(size=2)
        d /= np.linalg.norm(d)
        assert s.normal_curvature(hit.point, hit.face, d) == pytest.approx(d @ S @ d, rel=1e-12)
        assert np.allclose(s.barycentric(hit.point, hit.face), w, atol=1e-9)
        assert np.allclose(s.normal_at(hit.point, hit.face), n, atol=1e-12)


def test_tracer_step_is_arc_snap_and_transport(sphere):
    """A step that needs no split is osculating_arc -> closest_point -> transport_frame."""
    rng = np.random.default_rng(7)
    for q in rng.normal(size=(20, 3)):
        hit = sphere.closest_point(q)
        frame = tangent_basis(hit.normal, rng.normal(size=3))
        g, dt = rng.normal(size=2) * 0.03, 0.002
        p1, frame1, face1 = trace_geodesic_face(sphere, hit.point, frame, g, dt, hit.face)
        speed = np.linalg.norm(g)
        d = frame[:, 1:] @ g / speed
        kappa = sphere.normal_curvature(hit.point, hit.face, d)
        ref = sphere.closest_point(osculating_arc(hit.point, frame[:, 0], d, kappa, speed * dt))
        assert np.allclose(p1, ref.point, atol=1e-15)
        assert face1 == ref.face
        assert np.allclose(frame1, transport_frame(frame, ref.normal), atol=1e-14)


def test_trace_geodesic_reuses_the_face_of_its_own_output(sphere):
    hit = sphere.closest_point([0.3, 0.2, 1.0])
    frame = tangent_basis(hit.normal, [1.0, 0.0, 0.0])
    g = np.array([0.04, -0.01])
    p_a, f_a, face = hit.point, frame, hit.face
    p_b, f_b = hit.point, frame
    for _ in range(30):  # face carried explicitly vs looked up (memo or query)
        p_a, f_a, face = trace_geodesic_face(sphere, p_a, f_a, g, 0.002, face)
        p_b, f_b = trace_geodesic(sphere, p_b, f_b, g, 0.002)
        sphere.closest_point([1.0, 0.0, 0.0])  # another query in between: memo miss
        assert np.array_equal(p_a, p_b) and np.array_equal(f_a, f_b)


def test_filter_step_is_eq5_then_one_tracer_step(sphere):
    rng = np.random.default_rng(8)
    f = ComplementaryFilter(sphere, 5.0, 50.0, 0.01, p0=[0.0, 0.0, 1.0])
    for _ in range(20):
        g_ref = rng.normal(size=2) * 0.01
        meas = sphere.closest_point(f.p_BC + rng.normal(size=3) * 1e-3).point
        k = 5.0 + 45.0 * (1 - np.exp(-3 * np.linalg.norm(g_ref) / 0.01))
        g = g_ref + k * (f.frame[:, 1:].T @ (meas - f.p_BC))
        ref = trace_geodesic_face(sphere, f.p_BC, f.frame, g, 0.002, f.face)
        f.step(g_ref, meas, 0.002)
        assert f.gain == pytest.approx(k, rel=1e-14)
        assert np.allclose(f.p_BC, ref[0], atol=1e-16) and np.allclose(f.frame, ref[1])
        assert f.face == ref[2]


def test_roll_slide_solve_matches_numpy():
    rng = np.random.default_rng(9)
    for _ in range(50):
        K0 = rng.normal(size=(2, 2)) * 50
        K0 = K0 + K0.T
        K1 = np.eye(2) * rng.uniform(10, 200)
        T = np.eye(4)
        T[:3, :3] = tangent_basis(rng.normal(size=3), rng.normal(size=3))
        T[:3, 3] = rng.normal(size=3) * 0.01
        b = rng.normal(size=4)
        for damping in (1e-2, 1e-3):
            A = roll_slide_matrix(K0, K1, T)[ROLL_SLIDE_ROWS, :]
            x = np.linalg.solve(A.T @ A + damping**2 * np.eye(4), A.T @ b)
            g0, g1 = roll_slide_gdot(K0, K1, T, b[:2], b[2:], damping)
            assert np.allclose(np.concatenate((g0, g1)), x, rtol=1e-8, atol=1e-12)
