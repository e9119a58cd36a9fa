"""SO(3) / SE(3) group axioms of ``console.kinematics`` (as mink's tests/test_lie_axioms.py),
against SciPy's Rotation and the IMU skeleton's closed form as independent references."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from console import (
    SE3,
    SO3,
    adjoint,
    exp_se3,
    exp_so3,
    log_se3,
    poe_space_jacobian,
    product_of_exponentials,
    quat_multiply,
    rotation_angle,
    skew,
)

RNG = np.random.default_rng(5)


def _so3(rng: np.random.Generator) -> SO3:
    return SO3(Rotation.random(random_state=rng).as_quat(scalar_first=True))


def _se3(rng: np.random.Generator) -> SE3:
    return SE3(_so3(rng), rng.uniform(-1.0, 1.0, 3))


def _close(a: SO3 | SE3, b: SO3 | SE3) -> None:
    np.testing.assert_allclose(a.as_matrix(), b.as_matrix(), atol=1e-12)


@pytest.mark.parametrize("group", [SO3, SE3])
def test_identity_inverse_associativity(group):
    make = _so3 if group is SO3 else _se3
    ident = group.identity()
    for _ in range(50):
        a, b, c = make(RNG), make(RNG), make(RNG)
        _close(a @ ident, a)
        _close(ident @ a, a)
        _close(a @ a.inverse(), ident)
        _close(a.inverse() @ a, ident)
        _close((a @ b) @ c, a @ (b @ c))
        np.testing.assert_allclose((a @ b).as_matrix(), a.as_matrix() @ b.as_matrix(),
                                   atol=1e-12)
        u = RNG.normal(size=3)
        np.testing.assert_allclose((a @ b).apply(u), a.apply(b.apply(u)), atol=1e-12)


def test_so3_exp_log_and_quaternion_round_trips_equal_scipy():
    for _ in range(200):
        rot = Rotation.random(random_state=RNG)
        w = rot.as_rotvec()
        r = SO3.exp(w)
        np.testing.assert_allclose(r.as_matrix(), rot.as_matrix(), atol=1e-12)
        np.testing.assert_allclose(r.log(), w, atol=1e-9)
        q = rot.as_quat(scalar_first=True)
        np.testing.assert_allclose(np.abs(SO3.from_matrix(rot.as_matrix()).wxyz @ q), 1.0,
                                   atol=1e-12)
        other = Rotation.random(random_state=RNG)
        prod = quat_multiply(q, other.as_quat(scalar_first=True))
        np.testing.assert_allclose(prod, (rot * other).as_quat(scalar_first=True) * np.sign(
            prod[0] * (rot * other).as_quat(scalar_first=True)[0]), atol=1e-12)


def test_skew_is_the_cross_product():
    for _ in range(20):
        w, u = RNG.normal(size=3), RNG.normal(size=3)
        np.testing.assert_allclose(skew(w) @ u, np.cross(w, u), atol=1e-15)
        np.testing.assert_allclose(skew(w).T, -skew(w))


@pytest.mark.parametrize("scale", [1e-9, 1e-4, 0.5, 3.0])
def test_se3_exp_log_round_trip_and_the_matrix_exponential(scale):
    from scipy.linalg import expm

    for _ in range(50):
        w = RNG.normal(size=3)
        w *= scale / np.linalg.norm(w)
        V = np.concatenate([w, RNG.uniform(-1.0, 1.0, 3)])
        hat = np.zeros((4, 4))
        hat[:3, :3], hat[:3, 3] = skew(V[:3]), V[3:]
        T = exp_se3(V)
        np.testing.assert_allclose(T, expm(hat), atol=1e-12)
        np.testing.assert_allclose(log_se3(T), V, atol=1e-9)
        np.testing.assert_allclose(SE3.exp(V).log(), V, atol=1e-9)


def test_adjoint_moves_twists_between_frames():
    """``T exp([V]) T⁻¹ = exp([Ad_T V])`` and ``Ad_{ab} = Ad_a Ad_b``."""
    for _ in range(50):
        a, b = _se3(RNG), _se3(RNG)
        V = RNG.normal(size=6) * 0.3
        lhs = a.as_matrix() @ exp_se3(V) @ a.inverse().as_matrix()
        np.testing.assert_allclose(lhs, exp_se3(a.adjoint() @ V), atol=1e-12)
        np.testing.assert_allclose(adjoint((a @ b).as_matrix()), a.adjoint() @ b.adjoint(),
                                   atol=1e-12)


def test_poe_equals_the_imu_skeletons_closed_form():
    from teleop_imu import skeleton

    for l1, l2 in ((1.0, 1.0), (0.3, 0.35)):
        for _ in range(30):
            theta = RNG.uniform(-1.5, 1.5, 5)
            S = skeleton.screw_axes(l1)
            np.testing.assert_allclose(product_of_exponentials(S, theta, skeleton.home(l1, l2)),
                                       skeleton.fk(theta, l1, l2), atol=1e-12)
            np.testing.assert_allclose(poe_space_jacobian(S, theta),
                                       skeleton.space_jacobian(theta, l1, l2), atol=1e-12)


def test_poe_jacobian_is_the_derivative_of_poe():
    """``[J_s θ̇] = Ṫ T⁻¹`` by central differences on a random 4-screw chain."""
    S = np.vstack([RNG.normal(size=(3, 4)), RNG.normal(size=(3, 4))])
    S[:3] /= np.linalg.norm(S[:3], axis=0)
    M = _se3(RNG).as_matrix()
    theta, theta_dot, h = RNG.uniform(-1, 1, 4), RNG.normal(size=4), 1e-6
    dT = (product_of_exponentials(S, theta + h * theta_dot, M)
          - product_of_exponentials(S, theta - h * theta_dot, M)) / (2 * h)
    twist_hat = dT @ np.linalg.inv(product_of_exponentials(S, theta, M))
    V = poe_space_jacobian(S, theta) @ theta_dot
    np.testing.assert_allclose(twist_hat[:3, :3], skew(V[:3]), atol=1e-7)
    np.testing.assert_allclose(twist_hat[:3, 3], V[3:], atol=1e-7)
    np.testing.assert_allclose(exp_so3(np.zeros(3)), np.eye(3))


def test_rotation_angle_is_the_norm_of_scipys_rotation_vector():
    rots = Rotation.concatenate([Rotation.random(300, random_state=RNG), Rotation.identity(),
                                 Rotation.from_rotvec([[np.pi, 0.0, 0.0]])])
    angles = rotation_angle(rots.as_matrix())  # vectorised
    np.testing.assert_allclose(angles, np.linalg.norm(rots.as_rotvec(), axis=1), atol=1e-7)
    assert float(rotation_angle(np.eye(3))) == 0.0
