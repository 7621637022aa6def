"""Surface: mesh generators, exact closest point, interpolated normals and curvature."""

from __future__ import annotations

import numpy as np
import pytest

from hom.estimation.surface import (
    Surface,
    capped_cylinder,
    capsule_parts,
    hemisphere_parts,
    icosphere,
    tangent_basis,
    uv_sphere,
)

R_SPHERE = 0.02
R_CYL = 0.01


@pytest.fixture(scope="module")
def sphere() -> Surface:
    return Surface(*icosphere(R_SPHERE, 3))


@pytest.fixture(scope="module")
def cylinder() -> Surface:
    return Surface(*capped_cylinder(R_CYL, 0.04, n_around=32))


def _edge_use_counts(F: np.ndarray) -> np.ndarray:
    E = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    return np.unique(E, axis=0, return_counts=True)[1]


@pytest.mark.parametrize(
    "mesh",
    [icosphere(1.0, 2), uv_sphere(1.0, 8, 16), capped_cylinder(0.01, 0.03, 24)]
    + hemisphere_parts(1.0, 6, 16, closed=True),
)
def test_generated_closed_meshes_are_watertight_and_outward(mesh):
    V, F = mesh
    assert np.all(_edge_use_counts(F) == 2)
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    n = np.cross(b - a, c - a)
    out = (a + b + c) / 3 - V.mean(axis=0)
    assert np.all(np.einsum("ij,ij->i", n, out) > 0)


def test_capsule_parts_are_open_and_rims_coincide():
    tube, north, south = capsule_parts(0.01, 0.04, 24, 6)
    for _, F in (tube, north, south):
        assert set(_edge_use_counts(F)) == {1, 2}
    top_tube = tube[0][np.isclose(tube[0][:, 2], 0.02)]
    rim_north = north[0][np.isclose(north[0][:, 2], 0.02)]
    assert np.allclose(np.sort(top_tube, axis=0), np.sort(rim_north, axis=0))


def test_closest_point_matches_bruteforce(cylinder):
    rng = np.random.default_rng(1)
    pts = np.concatenate(
        (
            rng.normal(size=(150, 3)) * 0.02,  # inside, outside, far
            [
                cylinder.closest_point(q).point + 1e-4 * rng.normal(size=3)
                for q in rng.normal(size=(50, 3)) * 0.02
            ],
        )
    )
    for p in pts:
        a, b = cylinder.closest_point(p), cylinder.closest_point_bruteforce(p)
        assert a.distance == pytest.approx(b.distance, abs=1e-12)
        assert np.linalg.norm(a.point - p) == pytest.approx(a.distance, abs=1e-12)
        f = cylinder.faces[a.face]
        assert np.allclose(a.bary @ cylinder.vertices[f], a.point, atol=1e-12)
        assert a.bary.min() >= -1e-12 and a.bary.sum() == pytest.approx(1.0)


def test_closest_point_on_sphere_is_radial(sphere):
    rng = np.random.default_rng(2)
    dirs = rng.normal(size=(100, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    for u, scale in zip(dirs, rng.uniform(0.3, 3.0, size=100), strict=True):
        hit = sphere.closest_point(scale * R_SPHERE * u)
        # facets of a level-3 icosphere lie within 0.5% of r inside the sphere
        assert np.linalg.norm(hit.point) == pytest.approx(R_SPHERE, rel=5e-3)
        assert np.linalg.norm(hit.normal) == pytest.approx(1.0)
        assert hit.normal @ u > np.cos(np.radians(3.0))
        assert hit.distance == pytest.approx(abs(scale - 1) * R_SPHERE, abs=1e-4)


def test_flipped_faces_are_reoriented_outward():
    V, F = icosphere(R_SPHERE, 3)
    s = Surface(V, F[:, ::-1])
    hit = s.closest_point([0.0, 0.0, 0.05])
    assert hit.normal[2] > 0.99
    k = s.curvature_at(hit.point, hit.face)
    assert k.k1 > 0 and k.k2 > 0


def test_sphere_curvature_is_identity_over_r(sphere):
    rng = np.random.default_rng(3)
    for u in rng.normal(size=(30, 3)):
        hit = sphere.closest_point(u)
        frame = tangent_basis(hit.normal, rng.normal(size=3))
        K = sphere.curvature_tensor(hit.point, hit.face, frame)
        # libigl's quadric fit on a level-3 icosphere is 2% high
        assert np.allclose(K, np.eye(2) / R_SPHERE, rtol=0, atol=0.04 / R_SPHERE)
        pc = sphere.curvature_at(hit.point, hit.face)
        assert pc.k1 >= pc.k2
        assert abs(pc.d1 @ hit.normal) < 1e-9 and abs(pc.d1 @ pc.d2) < 1e-9


def test_cylinder_curvature_across_and_along(cylinder):
    for ang, z in ((0.3, 0.0), (2.0, 0.008), (4.0, -0.01)):
        p = np.array([R_CYL * np.cos(ang), R_CYL * np.sin(ang), z])
        hit = cylinder.closest_point(1.2 * p * [1, 1, 1 / 1.2])
        pc = cylinder.curvature_at(hit.point, hit.face)
        # 32 vertices around: libigl's fit reads 3% high
        assert pc.k1 == pytest.approx(1 / R_CYL, rel=0.05)
        assert pc.k2 == pytest.approx(0.0, abs=0.03 / R_CYL)
        circ = np.array([-np.sin(ang), np.cos(ang), 0.0])
        assert abs(pc.d1 @ circ) > 0.99
        assert abs(pc.d2[2]) > 0.99
        # in a basis turned by 30 deg from the axis: K = (1/r) c c^T, c = circumferential part
        y = np.cos(np.radians(30)) * np.array([0, 0, 1.0]) + np.sin(np.radians(30)) * circ
        frame = tangent_basis(hit.normal, y)
        K = cylinder.curvature_tensor(hit.point, hit.face, frame)
        c = frame[:, 1:].T @ circ
        assert np.allclose(K, np.outer(c, c) / R_CYL, atol=0.05 / R_CYL)


def test_closed_hemispheres_drop_cut_faces_and_keep_normals_radial():
    s = Surface.from_parts(hemisphere_parts(R_SPHERE, 12, 48, closed=True))
    assert s.part_count == 2
    cent = s.vertices[s.faces].mean(axis=1)
    assert np.all(np.linalg.norm(cent, axis=1) > 0.95 * R_SPHERE)  # no disk face left
    # a point just inside the sphere at the equator snaps to the sphere, not to a cut disk
    hit = s.closest_point([0.9 * R_SPHERE, 0.0, 1e-4])
    assert np.linalg.norm(hit.point) == pytest.approx(R_SPHERE, rel=5e-3)
    assert hit.normal[0] > 0.99
    for z, part in ((0.01, 0), (-0.01, 1)):
        assert s.closest_point([0.03, 0.0, z]).part == part
    kept = Surface.from_parts(hemisphere_parts(R_SPHERE, 12, 48, closed=True), cull_internal=False)
    # without culling, the cut disks are part of the surface
    assert abs(kept.closest_point([0.5 * R_SPHERE, 0.0, 1e-4]).normal[2]) == pytest.approx(1.0)


def test_curvature_is_per_part_on_a_capsule():
    s = Surface.from_parts(capsule_parts(R_CYL, 0.04, 48, 12))
    on_tube = s.closest_point([0.02, 0.0, 0.0])
    on_cap = s.closest_point([0.0, 0.0, 0.05])
    assert (on_tube.part, on_cap.part) == (0, 1)
    k_tube = s.curvature_at(on_tube.point, on_tube.face)
    k_cap = s.curvature_at(on_cap.point, on_cap.face)
    assert k_tube.k1 == pytest.approx(1 / R_CYL, rel=0.05)
    assert k_tube.k2 == pytest.approx(0.0, abs=0.05 / R_CYL)
    assert k_cap.k1 == pytest.approx(1 / R_CYL, rel=0.05)
    assert k_cap.k2 == pytest.approx(1 / R_CYL, rel=0.05)
