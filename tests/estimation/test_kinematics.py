"""Surface Jacobian G(K) and roll-slide contact kinematics, against finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from hom.estimation.kinematics import (
    ROLL_SLIDE_ROWS,
    J,
    roll_slide_gdot,
    roll_slide_matrix,
    surface_jacobian,
)
from hom.spatial import exp_so3, inv_T, make_T

H = 1e-6


def body_twist_fd(T_of_t) -> np.ndarray:
    """Body twist [omega; v] of T(t) at t = 0 by central differences."""
    Ti = inv_T(T_of_t(0.0))
    M = Ti @ (T_of_t(H) - T_of_t(-H)) / (2 * H)
    return np.array([M[2, 1], M[0, 2], M[1, 0], M[0, 3], M[1, 3], M[2, 3]])


def sphere_frame(r: float, frame0: np.ndarray, g: np.ndarray):
    """Frame moving on a sphere of radius r (center at the origin) from frame0 (columns n, y, z)
    with geodesic velocity g in (y, z): a great circle, tangent basis parallel transported."""
    d = frame0[:, 1:] @ g
    speed = np.linalg.norm(d)
    axis = np.cross(frame0[:, 0], d / speed)

    def T(t: float) -> np.ndarray:
        R = exp_so3(axis * speed * t / r) @ frame0
        return make_T(R, r * R[:, 0])

    return T


def cylinder_frame(r: float, frame0: np.ndarray, p0: np.ndarray, g: np.ndarray):
    """Frame moving on the cylinder of radius r about z with geodesic velocity g (a helix),
    tangent basis parallel transported (constant in the unrolled plane)."""
    u = frame0[:, 1:] @ g
    e_phi = np.cross([0.0, 0.0, 1.0], frame0[:, 0])
    u_c, u_a = u @ e_phi, u[2]

    def T(t: float) -> np.ndarray:
        Rz = exp_so3(np.array([0.0, 0.0, u_c * t / r]))
        return make_T(Rz @ frame0, Rz @ p0 + np.array([0.0, 0.0, u_a * t]))

    return T


def random_frame(n: np.ndarray, rng) -> np.ndarray:
    n = n / np.linalg.norm(n)
    y = rng.normal(size=3)
    y -= (y @ n) * n
    y /= np.linalg.norm(y)
    return np.column_stack((n, y, np.cross(n, y)))


def test_surface_jacobian_structure():
    K = np.array([[2.0, 0.5], [0.5, -1.0]])
    G = surface_jacobian(K)
    assert G.shape == (6, 2)
    assert np.allclose(G[[0, 3]], 0.0)
    assert np.allclose(G[1:3], J @ K)
    assert np.allclose(G[4:], np.eye(2))


def test_sphere_surface_jacobian_matches_finite_differences():
    rng = np.random.default_rng(0)
    r = 0.02
    for _ in range(5):
        frame0 = random_frame(rng.normal(size=3), rng)
        g = rng.normal(size=2) * 0.05
        V = body_twist_fd(sphere_frame(r, frame0, g))
        assert np.allclose(V, surface_jacobian(np.eye(2) / r) @ g, atol=1e-7)


def test_cylinder_surface_jacobian_matches_finite_differences():
    rng = np.random.default_rng(1)
    r = 0.01
    for phi in (0.0, 1.0, 2.5):
        n = np.array([np.cos(phi), np.sin(phi), 0.0])
        frame0 = random_frame(n, rng)  # tangent basis at a random angle to the axis
        p0 = r * n + np.array([0.0, 0.0, 0.003])
        g = rng.normal(size=2) * 0.05
        e_phi = np.array([-np.sin(phi), np.cos(phi), 0.0])
        c = frame0[:, 1:].T @ e_phi  # circumferential direction in (y, z)
        K = np.outer(c, c) / r  # 1/r across, 0 along the axis
        V = body_twist_fd(cylinder_frame(r, frame0, p0, g))
        assert np.allclose(V, surface_jacobian(K) @ g, atol=1e-7)
        assert np.allclose(np.linalg.eigvalsh(K), [0.0, 1 / r])


def contact_scene(r0, r1, g0, g1, spin_rate, rng):
    """A finger sphere (radius r1, body B1) moving on a fixed cylinder object (radius r0,
    body B0 = world) so that C0 moves with g0 on the cylinder, C1 with g1 on the sphere, and
    C1 spins about the normal relative to C0 at spin_rate. Returns (V^b_L0L1 by finite
    differences, K0, K1, T_C1C0)."""
    phi = 0.7
    n0 = np.array([np.cos(phi), np.sin(phi), 0.0])
    F0 = random_frame(n0, rng)
    T_WC0 = cylinder_frame(r0, F0, r0 * n0 + [0, 0, 0.002], g0)
    F1 = random_frame(rng.normal(size=3), rng)
    T_B1C1 = sphere_frame(r1, F1, g1)
    flip = np.diag([-1.0, 1.0, -1.0])  # rotation by pi about y: C1.x = -C0.x
    psi0 = 0.4

    def T_C0C1(t):
        return make_T(flip @ exp_so3(np.array([psi0 + spin_rate * t, 0.0, 0.0])), np.zeros(3))

    def T_WB1(t):
        return T_WC0(t) @ T_C0C1(t) @ inv_T(T_B1C1(t))

    T_WL0, T_B1L1 = T_WC0(0.0), T_B1C1(0.0)
    V = body_twist_fd(lambda t: inv_T(T_WL0) @ T_WB1(t) @ T_B1L1)
    e_phi = np.cross([0.0, 0.0, 1.0], n0)
    c = F0[:, 1:].T @ e_phi
    return V, np.outer(c, c) / r0, np.eye(2) / r1, inv_T(T_C0C1(0.0))


def test_roll_slide_kinematics_matches_finite_differences():
    rng = np.random.default_rng(2)
    r0, r1 = 0.015, 0.008
    for _ in range(4):
        g0, g1 = rng.normal(size=2) * 0.05, rng.normal(size=2) * 0.05
        spin = rng.normal()
        V, K0, K1, T_C1C0 = contact_scene(r0, r1, g0, g1, spin, rng)
        A = roll_slide_matrix(K0, K1, T_C1C0)
        x = np.concatenate((g0, g1))
        assert V[3] == pytest.approx(0.0, abs=1e-7)  # contact kept: no separation
        assert V[0] == pytest.approx(spin, abs=1e-6)  # the rest is spin of C1 w.r.t. C0
        assert np.allclose((A @ x)[1:], V[1:], atol=1e-7)
        # and the solver inverts it from the roll and slide rows alone
        g0_ref, g1_ref = roll_slide_gdot(K0, K1, T_C1C0, V[1:3], V[4:6], damping=1e-6)
        assert np.allclose(g0_ref, g0, atol=1e-6)
        assert np.allclose(g1_ref, g1, atol=1e-6)


def test_ball_rolling_on_plane_moves_contact_at_r_omega():
    """Plane z = 0 (object, K0 = 0), ball of radius r above it (finger, K1 = I/r), rolling
    without slipping toward +x at speed v: omega = (v/r) e_y in the world."""
    r, v = 0.01, 0.03
    C1 = np.column_stack(([0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]))  # x down
    C0 = np.column_stack(([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]))  # x up
    T_C1C0 = make_T(C1.T @ C0, np.zeros(3))
    omega_C1 = C1.T @ np.array([0.0, v / r, 0.0])
    assert omega_C1[0] == 0.0  # pure rolling: no spin
    g0, g1 = roll_slide_gdot(np.zeros((2, 2)), np.eye(2) / r, T_C1C0, omega_C1[1:], [0.0, 0.0])
    # contact point on the plane follows the ball: +x at r * omega = v
    assert np.allclose(C0[:, 1:] @ g0, [v, 0.0, 0.0], rtol=1e-4, atol=1e-9)
    # relative to the ball's material it moves at the same speed, also toward +x in the world
    # (the ball's bottom material moves backward relative to its center)
    assert np.allclose(C1[:, 1:] @ g1, [v, 0.0, 0.0], rtol=1e-4, atol=1e-9)


def test_flat_on_flat_is_bounded_and_minimum_norm():
    C1 = np.column_stack(([0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]))
    C0 = np.column_stack(([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]))
    T_C1C0 = make_T(C1.T @ C0, np.zeros(3))
    Z = np.zeros((2, 2))
    # pure slide: split evenly between the two surfaces (minimum norm)
    g0, g1 = roll_slide_gdot(Z, Z, T_C1C0, [0.0, 0.0], [0.02, 0.0])
    A = roll_slide_matrix(Z, Z, T_C1C0)[ROLL_SLIDE_ROWS, :]
    assert np.allclose(A @ np.concatenate((g0, g1)), [0, 0, 0.02, 0], atol=1e-6)
    assert np.linalg.norm(g0) == pytest.approx(np.linalg.norm(g1), rel=1e-9)
    # a roll cannot be produced by flat surfaces: the answer stays finite (zero here)
    damping = 1e-2
    g0, g1 = roll_slide_gdot(Z, Z, T_C1C0, [1.0, 0.0], [0.0, 0.0], damping=damping)
    assert np.all(np.isfinite(g0)) and np.all(np.isfinite(g1))
    assert np.linalg.norm(np.concatenate((g0, g1))) <= 1.0 / (2 * damping)
    # nearly flat: bounded by |b| / (2 damping) instead of growing as 1 / curvature
    g0, g1 = roll_slide_gdot(Z, 1e-6 * np.eye(2), T_C1C0, [1.0, 0.0], [0.0, 0.0], damping)
    assert np.linalg.norm(np.concatenate((g0, g1))) <= 1.0 / (2 * damping) + 1e-9
