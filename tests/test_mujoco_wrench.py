"""The environment wrench against Newton–Euler for the gripper, written out independently:
sensor readings made from a known environment wrench give that wrench back."""

from __future__ import annotations

import numpy as np
from teleop_mujoco.wrench import environment_wrench

G = np.array([0.0, 0.0, -9.81])


def test_wrench_inverts_the_grippers_newton_euler_balance():
    rng = np.random.default_rng(3)
    for _ in range(200):
        m_g = rng.uniform(0.1, 2.0)
        c_g, p_ft = rng.normal(size=3) * 0.1, rng.normal(size=3) * 0.1
        f_env, t_env = rng.normal(size=3) * 20, rng.normal(size=3) * 2
        a = rng.normal(size=3) * 3  # the gripper's linear acceleration (m/s²)
        r = c_g - p_ft
        # forces on the gripper: F_s + m g + F_env = m a; torques about p_ft (rotational
        # inertia neglected): τ_s + r × m g + τ_env = r × m a
        f_s = m_g * a - m_g * G - f_env
        t_s = np.cross(r, m_g * a) - np.cross(r, m_g * G) - t_env
        f, t = environment_wrench(np.stack([f_s, t_s, a - G]), m_g, r)
        np.testing.assert_allclose(f, f_env, atol=1e-9)
        np.testing.assert_allclose(t, t_env, atol=1e-9)


def test_a_gripper_at_rest_in_free_air_feels_nothing():
    m_g, r = 0.9, np.array([0.0, 0.0, 0.05])
    f_s = -m_g * G  # the wrist holds the weight up
    t_s = -np.cross(r, m_g * G)
    f, t = environment_wrench(np.stack([f_s, t_s, -G]), m_g, r)
    np.testing.assert_allclose(f, 0.0, atol=1e-12)
    np.testing.assert_allclose(t, 0.0, atol=1e-12)
