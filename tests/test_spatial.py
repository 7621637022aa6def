"""hom.spatial: SE(3), adjoints, twists, RPY -- against scipy's expm and pydrake."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.math import SpatialVelocity
from scipy.linalg import expm

from hom.spatial import (
    adjoint,
    body_twist_from_poses,
    cross3,
    exp_so3,
    exp_twist,
    hat,
    inv_T,
    log_so3,
    log_T,
    make_T,
    rotation_from_rpy,
    rpy_from_rotation,
    twist_hat,
    vee,
)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.standard_normal(4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def random_T(rng: np.random.Generator) -> np.ndarray:
    return make_T(random_rotation(rng), rng.standard_normal(3) * 0.2)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


def test_hat_is_cross_product_and_vee_inverts(rng):
    for _ in range(20):
        w, x = rng.standard_normal(3), rng.standard_normal(3)
        W = hat(w)
        np.testing.assert_allclose(W @ x, np.cross(w, x), atol=1e-15)
        np.testing.assert_array_equal(W, -W.T)
        np.testing.assert_array_equal(vee(W), w)


def test_make_T_inv_T_against_drake(rng):
    for _ in range(20):
        R = random_rotation(rng)
        p = rng.standard_normal(3)
        T = make_T(R, p)
        X = RigidTransform(RotationMatrix(R), p)
        np.testing.assert_allclose(T, X.GetAsMatrix4(), atol=1e-15)
        np.testing.assert_allclose(inv_T(T), X.inverse().GetAsMatrix4(), atol=1e-14)
        np.testing.assert_allclose(inv_T(T) @ T, np.eye(4), atol=1e-14)


def test_adjoint_block_form_and_homomorphism(rng):
    for _ in range(20):
        T1, T2 = random_T(rng), random_T(rng)
        Ad = adjoint(T1)
        R, p = T1[:3, :3], T1[:3, 3]
        np.testing.assert_array_equal(Ad[:3, :3], R)
        np.testing.assert_array_equal(Ad[:3, 3:], np.zeros((3, 3)))
        np.testing.assert_allclose(Ad[3:, :3], hat(p) @ R, atol=1e-15)
        np.testing.assert_array_equal(Ad[3:, 3:], R)
        np.testing.assert_allclose(adjoint(T1 @ T2), adjoint(T1) @ adjoint(T2), atol=1e-13)
        np.testing.assert_allclose(adjoint(inv_T(T1)), np.linalg.inv(Ad), atol=1e-13)
        # [Ad_T V] = T [V] T^-1
        V = rng.standard_normal(6)
        np.testing.assert_allclose(
            twist_hat(Ad @ V), T1 @ twist_hat(V) @ inv_T(T1), atol=1e-13
        )


def test_adjoint_matches_drake_spatial_velocity_shift_and_rotate(rng):
    """V^b_AC = Ad(T_CB) V^b_AB for C rigidly attached to B, in Drake's terms:
    V_AC_C = R_CB * (V_AB_B shifted by p_BoCo_B)."""
    for _ in range(20):
        T_BC = random_T(rng)
        V_AB_B = rng.standard_normal(6)
        drake = (
            SpatialVelocity(V_AB_B)
            .Shift(T_BC[:3, 3])
            .Rotate(RotationMatrix(T_BC[:3, :3].T))
            .get_coeffs()
        )
        np.testing.assert_allclose(adjoint(inv_T(T_BC)) @ V_AB_B, drake, atol=1e-13)


@pytest.mark.parametrize("angle", [0.0, 1e-10, 1e-6, 1e-4 * 0.99, 1e-4 * 1.01, 0.3, 2.0, 3.0])
def test_exp_twist_matches_expm(rng, angle):
    for _ in range(5):
        w = rng.standard_normal(3)
        w = w / np.linalg.norm(w) * angle
        V = np.concatenate((w, rng.standard_normal(3)))
        theta = rng.uniform(0.5, 1.5)
        np.testing.assert_allclose(exp_twist(V, theta), expm(twist_hat(V) * theta), atol=1e-13)
        np.testing.assert_allclose(exp_so3(w * theta), expm(hat(w) * theta), atol=1e-13)


def test_exp_twist_pure_translation_and_screw():
    T = exp_twist([0, 0, 0, 1.0, 2.0, 3.0], 0.5)
    np.testing.assert_allclose(T, make_T(np.eye(3), [0.5, 1.0, 1.5]), atol=1e-15)
    # Rotation by pi/2 about z through the point (1, 0, 0): v = -w x q = (0, -1, 0).
    T = exp_twist([0, 0, 1.0, 0, -1.0, 0], np.pi / 2)
    np.testing.assert_allclose(T[:3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)
    np.testing.assert_allclose(T @ [1, 0, 0, 1], [1, 0, 0, 1], atol=1e-15)


@pytest.mark.parametrize(
    "angle", [0.0, 1e-12, 1e-7, 1e-4 * 0.99, 1e-4 * 1.01, 0.5, 2.0, 2.1, 3.0, np.pi - 1e-6,
              np.pi - 1e-10]
)
def test_log_T_inverts_exp_twist(rng, angle):
    for _ in range(5):
        k = rng.standard_normal(3)
        V = np.concatenate((k / np.linalg.norm(k) * angle, rng.standard_normal(3)))
        T = exp_twist(V)
        np.testing.assert_allclose(log_T(T), V, atol=1e-8 if angle > 3.1 else 1e-12)
        np.testing.assert_allclose(exp_twist(log_T(T)), T, atol=1e-12)


def test_log_at_exactly_pi():
    for axis in (np.array([1.0, 0, 0]), np.array([0, 1.0, 1.0]) / np.sqrt(2)):
        R = exp_so3(np.pi * axis)
        w = log_so3(R)
        assert np.linalg.norm(w) == pytest.approx(np.pi, abs=1e-12)
        assert abs(abs(w @ axis) - np.pi) < 1e-9  # the axis up to sign (both valid at pi)
        np.testing.assert_allclose(exp_so3(w), R, atol=1e-12)
        T = make_T(R, [0.1, -0.2, 0.3])
        np.testing.assert_allclose(exp_twist(log_T(T)), T, atol=1e-12)


def test_log_T_random_poses_roundtrip(rng):
    for _ in range(50):
        T = random_T(rng)
        np.testing.assert_allclose(exp_twist(log_T(T)), T, atol=1e-12)


def test_body_twist_from_poses_constant_twist_is_exact(rng):
    T0 = random_T(rng)
    V = rng.standard_normal(6)
    for dt in (1e-3, 0.1, 0.4):
        T1 = T0 @ exp_twist(V, dt)
        np.testing.assert_allclose(body_twist_from_poses(T0, T1, dt), V, atol=1e-11)


def test_body_twist_from_poses_central_difference(rng):
    """T(t) = T0 exp(Va t) exp(Vb t^2): V^b(t) = Ad(exp(-Vb t^2)) Va + 2 t Vb."""
    T0 = random_T(rng)
    Va, Vb = rng.standard_normal(6), rng.standard_normal(6)

    def T(t):
        return T0 @ exp_twist(Va, t) @ exp_twist(Vb, t * t)

    t, h = 0.7, 1e-5
    expected = adjoint(exp_twist(Vb, -t * t)) @ Va + 2 * t * Vb
    np.testing.assert_allclose(body_twist_from_poses(T(t - h), T(t + h), 2 * h), expected,
                               atol=1e-8)


def test_rpy_matches_drake(rng):
    for _ in range(50):
        rpy = rng.uniform([-np.pi, -np.pi / 2, -np.pi], [np.pi, np.pi / 2, np.pi])
        R = rotation_from_rpy(rpy)
        np.testing.assert_allclose(R, RollPitchYaw(rpy).ToRotationMatrix().matrix(), atol=1e-15)
        rx, ry, rz = (expm(hat(e) * a) for e, a in zip(np.eye(3), rpy, strict=True))
        np.testing.assert_allclose(R, rz @ ry @ rx, atol=1e-13)
        back = rpy_from_rotation(R)
        np.testing.assert_allclose(back, rpy, atol=1e-12)
        np.testing.assert_allclose(back, RollPitchYaw(RotationMatrix(R)).vector(), atol=1e-12)


@pytest.mark.parametrize("pitch", [np.pi / 2, -np.pi / 2, np.pi / 2 - 1e-9, -np.pi / 2 + 1e-7])
def test_rpy_roundtrip_at_gimbal_lock(rng, pitch):
    for _ in range(10):
        rpy = np.array([rng.uniform(-np.pi, np.pi), pitch, rng.uniform(-np.pi, np.pi)])
        R = rotation_from_rpy(rpy)
        back = rpy_from_rotation(R)
        assert -np.pi / 2 <= back[1] <= np.pi / 2
        np.testing.assert_allclose(rotation_from_rpy(back), R, atol=1e-12)
        np.testing.assert_allclose(
            rotation_from_rpy(back), RollPitchYaw(back).ToRotationMatrix().matrix(), atol=1e-15
        )


def test_rpy_from_random_rotations(rng):
    for _ in range(50):
        R = random_rotation(rng)
        rpy = rpy_from_rotation(R)
        np.testing.assert_allclose(rotation_from_rpy(rpy), R, atol=1e-12)
        np.testing.assert_allclose(rpy, RollPitchYaw(RotationMatrix(R)).vector(), atol=1e-10)


@pytest.mark.parametrize("angle", [1e-8, 1e-5, 1e-4 * 0.99, 1e-4 * 1.01, 1e-3])
def test_small_angle_series_with_long_translation(rng, angle):
    """The series branches must be as accurate as the closed forms: with |v| = 1e4 the
    second-order terms (~angle^2 |v|) are far above round-off."""
    for _ in range(5):
        k = rng.standard_normal(3)
        V = np.concatenate((k / np.linalg.norm(k) * angle, rng.standard_normal(3) * 1e4))
        T = exp_twist(V)
        np.testing.assert_allclose(T, expm(twist_hat(V)), rtol=0, atol=1e-10)
        np.testing.assert_allclose(log_T(T), V, rtol=0, atol=1e-10)


def test_cross3_matches_numpy_and_hat():
    rng = np.random.default_rng(11)
    for _ in range(50):
        a, b = rng.normal(size=3), rng.normal(size=3)
        np.testing.assert_allclose(cross3(a, b), np.cross(a, b), atol=1e-15)
        np.testing.assert_allclose(cross3(a, b), hat(a) @ b, atol=1e-14)
    np.testing.assert_allclose(cross3([1, 0, 0], (0.0, 1.0, 0.0)), [0.0, 0.0, 1.0])
    assert cross3(a.reshape(3, 1), b).shape == (3,)
