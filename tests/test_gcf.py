"""hom.gcf: generalized contact frames and the relative contact twist (paper eq. 1)."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RotationMatrix
from pydrake.multibody.math import SpatialVelocity

from hom.gcf import (
    COMPONENT_NAMES,
    GCF,
    ROLL,
    SEP,
    SLIDE,
    SPIN,
    frame_from_normal,
    gcf_from_witness,
    join_relative_twist,
    relative_contact_twist,
    relative_twist_affine,
    split_relative_twist,
)
from hom.spatial import adjoint, body_twist_from_poses, exp_twist, inv_T, make_T


def random_T(rng: np.random.Generator, scale: float = 0.1) -> np.ndarray:
    return exp_twist(np.concatenate((rng.standard_normal(3) * 1.5, rng.standard_normal(3) * scale)))


class Trajectory:
    """T(t) = T0 exp(Va t) exp(Vb t^2), with the analytic body twist
    V^b(t) = Ad(exp(-Vb t^2)) Va + 2 t Vb (checked against finite differences below)."""

    def __init__(self, rng: np.random.Generator):
        self.T0 = random_T(rng)
        self.Va = rng.standard_normal(6) * np.array([1, 1, 1, 0.05, 0.05, 0.05])
        self.Vb = rng.standard_normal(6) * np.array([1, 1, 1, 0.05, 0.05, 0.05])

    def pose(self, t: float) -> np.ndarray:
        return self.T0 @ exp_twist(self.Va, t) @ exp_twist(self.Vb, t * t)

    def body_twist(self, t: float) -> np.ndarray:
        return adjoint(exp_twist(self.Vb, -t * t)) @ self.Va + 2 * t * self.Vb


# ---------------------------------------------------------------- frame_from_normal


def test_frame_from_normal_orthonormal_right_handed_maximally_aligned():
    rng = np.random.default_rng(1)
    for _ in range(200):
        n = rng.standard_normal(3) * rng.uniform(0.1, 10)
        hint = rng.standard_normal(3) * rng.uniform(0.1, 10)
        R = frame_from_normal(n, hint)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)
        np.testing.assert_allclose(R[:, 0], n / np.linalg.norm(n), atol=1e-15)
        np.testing.assert_allclose(np.cross(R[:, 0], R[:, 1]), R[:, 2], atol=1e-15)
        # y . hint is maximal over the unit circle orthogonal to x: its maximum is the
        # length of hint's tangential part, and no sampled tangent direction does better.
        tangential = hint - (hint @ R[:, 0]) * R[:, 0]
        assert R[:, 1] @ hint == pytest.approx(np.linalg.norm(tangential), rel=1e-12)
        phis = np.linspace(0, 2 * np.pi, 721)
        circle = np.outer(np.cos(phis), R[:, 1]) + np.outer(np.sin(phis), R[:, 2])
        assert np.max(circle @ hint) <= R[:, 1] @ hint + 1e-12


@pytest.mark.parametrize(
    "normal, hint, expected_y",
    [
        ([0, 0, 1.0], [0, 0, 2.0], [1.0, 0, 0]),  # parallel: world x is least aligned with z
        ([0, 0, 1.0], [0, 0, -1.0], [1.0, 0, 0]),  # antiparallel
        ([0, 0, 1.0], [0, 0, 0], [1.0, 0, 0]),  # zero hint
        ([1.0, 0, 0], [1.0, 1e-12, 0], [0, 1.0, 0]),  # nearly parallel: fallback to world y
    ],
)
def test_frame_from_normal_parallel_fallback(normal, hint, expected_y):
    R = frame_from_normal(normal, hint)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-15)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R[:, 1], expected_y, atol=1e-15)
    np.testing.assert_array_equal(R, frame_from_normal(normal, hint))  # deterministic


def test_frame_from_normal_fallback_general_normal():
    n = np.array([0.3, -0.8, 0.52])
    R = frame_from_normal(n, 3.0 * n)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-15)
    assert abs(R[:, 1] @ n) < 1e-15
    # world x (smallest |n_i|) projected onto the tangent plane
    e = np.array([1.0, 0, 0])
    y = e - (e @ n) / (n @ n) * n
    np.testing.assert_allclose(R[:, 1], y / np.linalg.norm(y), atol=1e-15)


def test_frame_from_normal_rejects_zero_normal():
    with pytest.raises(ValueError):
        frame_from_normal([0, 0, 0], [0, 1, 0])


# ---------------------------------------------------------------- gcf_from_witness


def test_gcf_from_witness_frames():
    rng = np.random.default_rng(2)
    for _ in range(20):
        T_WB1, T_WB0 = random_T(rng), random_T(rng)
        p_W1 = rng.standard_normal(3) * 0.05
        n_W = rng.standard_normal(3)
        n_W /= np.linalg.norm(n_W)
        p_W0 = p_W1 + 0.01 * n_W
        axis = rng.standard_normal(3)
        g = gcf_from_witness(p_W1, p_W0, n_W, axis, T_WB1, T_WB0, 0.01)
        assert isinstance(g, GCF)
        assert g.signed_distance == 0.01 and g.in_contact is False
        T_WL1 = T_WB1 @ g.T_B1L1
        T_WL0 = T_WB0 @ g.T_B0L0
        np.testing.assert_allclose(T_WL1[:3, 3], p_W1, atol=1e-14)
        np.testing.assert_allclose(T_WL0[:3, 3], p_W0, atol=1e-14)
        R1, R0 = T_WL1[:3, :3], T_WL0[:3, :3]
        np.testing.assert_allclose(R1, frame_from_normal(n_W, axis), atol=1e-14)
        np.testing.assert_allclose(R0[:, 0], -n_W, atol=1e-14)  # object's outward normal
        np.testing.assert_allclose(R0[:, 1], R1[:, 1], atol=1e-14)
        np.testing.assert_allclose(R0[:, 2], -R1[:, 2], atol=1e-14)
        np.testing.assert_allclose(np.cross(R0[:, 0], R0[:, 1]), R0[:, 2], atol=1e-14)
        assert np.linalg.det(R0) == pytest.approx(1.0)
        np.testing.assert_allclose(g.T_L1B1, inv_T(g.T_B1L1), atol=1e-15)
    g = gcf_from_witness(p_W1, p_W0, n_W, axis, T_WB1, T_WB0, -0.002, in_contact=True)
    assert g.in_contact is True and g.signed_distance == -0.002


# ---------------------------------------------------------------- eq. 1


def _check_eq1_against_finite_differences(seed: int, use_gcf_L0: bool) -> None:
    """Freeze L1 in B1 and an object-fixed frame L0' in B0, coincident with L1 at time t
    (or the GCF's own L0), and compare eq. 1 with the central-difference body twist of
    T_L0'L1(t) = T_B0L0'^-1 T_PB0(t)^-1 T_PB1(t) T_B1L1."""
    rng = np.random.default_rng(seed)
    finger, obj = Trajectory(rng), Trajectory(rng)
    t, h = rng.uniform(-0.5, 0.5), 1e-5
    T_PB1, T_PB0 = finger.pose(t), obj.pose(t)
    # GCF at time t from a witness pair (in the palm frame, as "world").
    p1 = T_PB1[:3, 3] + rng.standard_normal(3) * 0.02
    n = rng.standard_normal(3)
    n /= np.linalg.norm(n)
    g = gcf_from_witness(p1, p1 + 0.005 * n, n, T_PB1[:3, 1], T_PB1, T_PB0, 0.005)
    T_B1L1 = g.T_B1L1
    T_PL1 = T_PB1 @ T_B1L1
    T_B0L0p = g.T_B0L0 if use_gcf_L0 else inv_T(T_PB0) @ T_PL1

    def T_L0L1(s: float) -> np.ndarray:
        return inv_T(obj.pose(s) @ T_B0L0p) @ finger.pose(s) @ T_B1L1

    fd = body_twist_from_poses(T_L0L1(t - h), T_L0L1(t + h), 2 * h)
    V_PB1, V_PB0 = finger.body_twist(t), obj.body_twist(t)
    # the analytic trajectory twists are right (finite differences)
    for traj, V in ((finger, V_PB1), (obj, V_PB0)):
        fd_traj = body_twist_from_poses(traj.pose(t - h), traj.pose(t + h), 2 * h)
        np.testing.assert_allclose(fd_traj, V, atol=1e-7)
    eq1 = relative_contact_twist(inv_T(T_B1L1), V_PB1, inv_T(T_PL1) @ T_PB0, V_PB0)
    np.testing.assert_allclose(eq1, fd, atol=1e-6)
    np.testing.assert_allclose(g.relative_twist(T_PB1, V_PB1, T_PB0, V_PB0), eq1, atol=1e-14)


@pytest.mark.parametrize("seed", range(10))
def test_eq1_against_finite_differences_coincident_L0(seed):
    _check_eq1_against_finite_differences(seed, use_gcf_L0=False)


@pytest.mark.parametrize("seed", range(5))
def test_eq1_independent_of_object_fixed_frame(seed):
    _check_eq1_against_finite_differences(100 + seed, use_gcf_L0=True)


def test_eq1_against_drake_spatial_velocity_composition():
    """V_PL1 = V_PB0 composed with V_B0L1 (Drake); then V^b_L0L1 = R_L1P V_B0L1_P."""
    rng = np.random.default_rng(7)
    for _ in range(20):
        T_PB1, T_PB0, T_B1L1 = random_T(rng), random_T(rng), random_T(rng)
        V_PB1, V_PB0 = rng.standard_normal(6), rng.standard_normal(6)
        T_PL1 = T_PB1 @ T_B1L1
        R_PB1, R_PB0, R_PL1 = T_PB1[:3, :3], T_PB0[:3, :3], T_PL1[:3, :3]
        V_PB1_P = SpatialVelocity(V_PB1).Rotate(RotationMatrix(R_PB1))
        V_PL1_P = V_PB1_P.Shift(R_PB1 @ T_B1L1[:3, 3])
        V_PB0_P = SpatialVelocity(V_PB0).Rotate(RotationMatrix(R_PB0))
        p_B0L1_P = T_PL1[:3, 3] - T_PB0[:3, 3]
        V_B0L1_P = V_PL1_P.get_coeffs() - V_PB0_P.Shift(p_B0L1_P).get_coeffs()
        expected = SpatialVelocity(V_B0L1_P).Rotate(RotationMatrix(R_PL1.T)).get_coeffs()
        got = relative_contact_twist(inv_T(T_B1L1), V_PB1, inv_T(T_PL1) @ T_PB0, V_PB0)
        np.testing.assert_allclose(got, expected, atol=1e-12)


def test_relative_twist_affine_matches_eq1():
    rng = np.random.default_rng(9)
    for n in (3, 4, 5):
        T_L1B1, T_L1B0 = random_T(rng), random_T(rng)
        J = rng.standard_normal((6, n))
        V_PB0 = rng.standard_normal(6)
        A, b = relative_twist_affine(T_L1B1, J, T_L1B0, V_PB0)
        assert A.shape == (6, n) and b.shape == (6,)
        for _ in range(5):
            u = rng.standard_normal(n)
            np.testing.assert_allclose(
                A @ u + b, relative_contact_twist(T_L1B1, J @ u, T_L1B0, V_PB0), atol=1e-13
            )


def test_relative_twist_semantics():
    """Signs: approaching is +sep; tangential motion along the joint axis is +slide_y;
    rotation about the normal is spin; the object moving toward the finger is also +sep."""
    I4 = np.eye(4)
    T_WB1 = I4
    T_WB0 = make_T(np.eye(3), [0.05, 0, 0])
    # finger witness at x=0.01, object witness at x=0.04, normal +x, joint axis +z
    g = gcf_from_witness([0.01, 0, 0], [0.04, 0, 0], [1.0, 0, 0], [0, 0, 1.0], T_WB1, T_WB0,
                         0.03)
    R1 = (T_WB1 @ g.T_B1L1)[:3, :3]
    np.testing.assert_allclose(R1, [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-15)

    def v(V_PB1, V_PB0):
        return split_relative_twist(g.relative_twist(T_WB1, V_PB1, T_WB0, V_PB0))

    assert v([0, 0, 0, 0.02, 0, 0], np.zeros(6))["sep"] == pytest.approx(0.02)
    assert v(np.zeros(6), [0, 0, 0, -0.02, 0, 0])["sep"] == pytest.approx(0.02)
    np.testing.assert_allclose(v([0, 0, 0, 0, 0, 0.01], np.zeros(6))["slide"], [0.01, 0])
    c = v([0.4, 0, 0, 0, 0, 0], np.zeros(6))  # about the world x through B1's origin
    assert c["spin"] == pytest.approx(0.4)
    np.testing.assert_allclose(c["roll"], [0, 0], atol=1e-15)
    # the finger rotating about the joint axis (world z, through B1's origin) rolls about
    # L1.y and moves L1's origin (at x = 0.01) along world +y = -L1.z
    c = v([0, 0, 1.0, 0, 0, 0], np.zeros(6))
    np.testing.assert_allclose(c["roll"], [1.0, 0], atol=1e-15)
    np.testing.assert_allclose(c["slide"], [0, -0.01], atol=1e-15)
    # the same rigid motion of finger and object together: no relative velocity
    V = np.array([0.3, -0.2, 0.1, 0.01, 0.02, -0.03])
    V_PB0 = adjoint(inv_T(T_WB0) @ T_WB1) @ V
    np.testing.assert_allclose(g.relative_twist(T_WB1, V, T_WB0, V_PB0), 0, atol=1e-15)


# ---------------------------------------------------------------- components


def test_split_relative_twist_ordering():
    assert (SPIN, ROLL, SEP, SLIDE) == (0, (1, 2), 3, (4, 5))
    assert COMPONENT_NAMES == ("spin", "roll_y", "roll_z", "sep", "slide_y", "slide_z")
    V = np.array([10.0, 11.0, 12.0, 13.0, 14.0, 15.0])
    c = split_relative_twist(V)
    assert set(c) == {"spin", "roll", "sep", "slide"}
    assert c["spin"] == 10.0 and isinstance(c["spin"], float)
    assert c["sep"] == 13.0 and isinstance(c["sep"], float)
    np.testing.assert_array_equal(c["roll"], [11.0, 12.0])
    np.testing.assert_array_equal(c["slide"], [14.0, 15.0])
    c["roll"][0] = -1.0  # a copy
    assert V[1] == 11.0
    np.testing.assert_array_equal(join_relative_twist(**split_relative_twist(V)), V)
    np.testing.assert_array_equal(join_relative_twist(sep=2.0), [0, 0, 0, 2.0, 0, 0])


def test_contact_velocity_sets_only_separation_and_slide():
    from hom.gcf import SEP, SLIDE, contact_velocity

    v = contact_velocity(0.02, -0.01, 0.005)
    expected = np.zeros(6)
    expected[SEP], expected[SLIDE[0]], expected[SLIDE[1]] = 0.02, -0.01, 0.005
    np.testing.assert_array_equal(v, expected)
