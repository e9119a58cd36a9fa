"""The simulated IMU-CWR operator's decisions (pure NumPy; ``sim.SimOperator`` runs them).

A person with a real-length right arm who has learned the scheme: to move the EEF at
``u = [ω, v]`` they pick joint rates θ̇ through their internal model of the map
``u = C(θ) θ̇`` (the scheme's own: the unit skeleton, the floating frame, ``g``, the
displayed ``eps_a``, ``eps_l`` and the twist frame), by damped, weighted least squares
with a pull toward a comfortable posture::

    θ̇ = (Cᵀ W² C + λ I)⁻¹ (Cᵀ W² u + λ k_c (θ_ready − θ))

with ``C = [[a J_ω], [l J_v − a [p]× J_ω]]`` for ``"spatial"`` (p = the TCP in B) and
``C = [[a J_ω], [l (J_v − [q]× J_ω)]]`` for ``"hand_point"`` (q = the model hand point),
``a = g eps_a``, ``l = g eps_l``, ``J = J_s(θ)`` of the unit skeleton.
The arm's speed is bounded in joint space (a person's comfortable speed) and the hand's
workspace is bounded (``leaving_reach``: beyond it the person clutches and re-centres),
so a larger linear scale moves the EEF faster and farther per re-centring for the same
arm motion, and amplifies the same tremor, drift, motor noise and button twitch: the
speed/accuracy trade-off is not scripted. With ``"hand_point"`` eps_l alone scales the
TCP's translation; with ``"spatial"`` much of it comes from ``a [p]× J_ω``, the tool's
rotation about B's origin (CHANGELOG.md, Decided).
"""

from __future__ import annotations

import numpy as np

from console import log_so3, skew
from teleop_imu import skeleton

READY = np.array([0.0, -0.35, -0.1, -1.35, 0.0])
"""Comfortable working posture: upper arm slightly forward, forearm about horizontal."""
COMFORT_LO = np.array([-1.3, -1.9, -1.4, -2.45, -1.4])
COMFORT_HI = np.array([1.3, 0.8, 0.6, -0.15, 1.4])
"""A person's comfortable joint ranges (rad); near them they clutch and re-centre."""


def command_jacobian(theta: np.ndarray, a: float, l: float, frame: str,
                     p_tcp: np.ndarray) -> np.ndarray:
    """The scheme's map ``u = C(θ) θ̇`` from joint rates to the TCP twist in B, (6, 5)."""
    j = skeleton.space_jacobian(theta)
    jw, jv = j[:3], j[3:]
    c = np.empty((6, 5))
    c[:3] = a * jw
    if frame == "spatial":
        c[3:] = l * jv - a * (skew(p_tcp) @ jw)
    else:
        q = skeleton.fk(theta)[:3, 3]
        c[3:] = l * (jv - skew(q) @ jw) if frame == "hand_point" else l * jv - a * (skew(q) @ jw)
    return c


def joint_rates_for(c: np.ndarray, u: np.ndarray, theta: np.ndarray, *, w_tilt: float = 0.1,
                    w_yaw: float = 0.02, lam: float = 2e-4, k_comfort: float = 0.3
                    ) -> np.ndarray:
    """Damped weighted least squares for θ̇ (rad/s) giving ``C θ̇ ≈ u`` near comfort.

    Tool tilt (rotation about B's x, y) matters more to a person than tool yaw (about z),
    and both much less than where the TCP goes: ``W = diag(w_tilt, w_tilt, w_yaw, 1, 1, 1)``.
    """
    w2 = np.array([w_tilt, w_tilt, w_yaw, 1.0, 1.0, 1.0]) ** 2
    ctw = c.T * w2
    lhs = ctw @ c + lam * np.eye(5)
    rhs = ctw @ u + lam * k_comfort * (READY - theta)
    return np.linalg.solve(lhs, rhs)


def hand_rates_for(theta: np.ndarray, v_hand: np.ndarray, l1: float, l2: float,
                   lam: float = 1e-3) -> np.ndarray:
    """Joint rates moving the person's real hand point at ``v_hand`` (m/s, FBf), damped."""
    j = skeleton.space_jacobian(theta, l1, l2)
    q = skeleton.fk(theta, l1, l2)[:3, 3]
    jp = j[3:] - skew(q) @ j[:3]
    return jp.T @ np.linalg.solve(jp @ jp.T + lam * np.eye(3), v_hand)


def limit_speed(theta_dot: np.ndarray, max_rad_s: float) -> np.ndarray:
    """Scale a joint-rate vector so its largest component is at most ``max_rad_s``."""
    m = float(np.abs(theta_dot).max())
    return theta_dot if m <= max_rad_s else theta_dot * (max_rad_s / m)


def near_comfort_limit(theta: np.ndarray, theta_dot: np.ndarray, margin: float = 0.08) -> bool:
    """True when a joint is within ``margin`` of its comfortable range and moving on."""
    lo = (theta < COMFORT_LO + margin) & (theta_dot < 0)
    hi = (theta > COMFORT_HI - margin) & (theta_dot > 0)
    return bool(np.any(lo | hi))


def leaving_reach(theta: np.ndarray, theta_dot: np.ndarray, l1: float, l2: float,
                  hand_ready: np.ndarray, reach_m: float) -> bool:
    """True when the real hand is over ``reach_m`` (m) from ``hand_ready`` and moving away.

    A person's comfortable hand workspace is limited: a task that needs more hand travel
    than it holds (more at a smaller linear scale) needs clutching and re-centring.
    """
    j = skeleton.space_jacobian(theta, l1, l2)
    q = skeleton.fk(theta, l1, l2)[:3, 3]
    out = q - hand_ready
    if float(out @ out) <= reach_m * reach_m:
        return False
    q_dot = j[3:] @ theta_dot + np.cross(j[:3] @ theta_dot, q)
    return float(out @ q_dot) > 0.0


def rotation_error(r_ref: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Rotation vector (in B) that turns ``r`` back to ``r_ref`` (rad)."""
    return log_so3(r_ref @ r.T)
