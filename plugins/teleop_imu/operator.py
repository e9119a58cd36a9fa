"""The simulated IMU-CWR operator's decisions (pure NumPy; ``sim.SimOperator`` runs them).

A person with a real-length right arm who knows nothing of the scheme's internals (not
its gain, frame, skeleton or scales): they know their own body (proprioception) and what
they see. Their model of the robot is the simplest one a person forms, "the TCP moves
``k_l`` times as my hand moves and the tool turns ``k_a`` times as my forearm turns"::

    C(θ) = [[k_a J_ω], [k_l (J_v − [q]× J_ω)]]      (J, q of their real arm, m)

with the two gains learnt from what they see (``GainLearner``: the seen EEF's motion
against their own hand's over the same, delayed, interval), as in visuomotor adaptation
to a new gain (Krakauer et al. 1999, J Neurosci 19:6479; Cunningham 1989, J Exp Psychol
HPP 15:493: a visuomotor gain is relearnt within tens of movements). To move the EEF at
``u = [ω, v]`` they pick joint rates through that model by damped, weighted least squares
with a pull toward a comfortable posture::

    θ̇ = (Cᵀ W² C + λ I)⁻¹ (Cᵀ W² u + λ k_c (θ_ready − θ))

What the model leaves out (eq. 15's moment ``ε_a ω × q`` also translates the TCP; the
skeleton has unit segments) the person corrects by looking, with their visual delay. The
arm's speed is bounded in joint space (a person's comfortable speed) and the hand's
workspace is bounded (``leaving_reach``: beyond it the person clutches and re-centres),
so a larger linear scale moves the EEF faster and farther per re-centring for the same
arm motion, and amplifies the same tremor, drift, motor noise and button twitch: the
speed/accuracy trade-off is not scripted.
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


def body_jacobian(theta: np.ndarray, k_a: float, k_l: float, l1: float, l2: float
                  ) -> np.ndarray:
    """The person's belief of the map ``u = C(θ) θ̇`` (TCP twist in B from their joint
    rates, rad/s): the tool turns ``k_a`` times as their forearm, the TCP moves ``k_l``
    times as their real hand (segments ``l1``, ``l2``, m), (6, 5)."""
    j = skeleton.space_jacobian(theta, l1, l2)
    q = skeleton.fk(theta, l1, l2)[:3, 3]
    c = np.empty((6, 5))
    c[:3] = k_a * j[:3]
    c[3:] = k_l * (j[3:] - skew(q) @ j[:3])
    return c


class GainLearner:
    """A gain the person learns from seeing: ``k ← k + rate (k_seen − k)``, with
    ``k_seen = (Δseen · Δown) / |Δown|²`` over one interval, used only when their own
    motion ``Δown`` exceeds ``min_own`` (a still hand teaches nothing) and clipped to
    ``[0, k_max]``. ``k`` starts at the person's prior."""

    def __init__(self, prior: float, rate: float = 0.15, min_own: float = 0.004,
                 k_max: float = 10.0) -> None:
        self.k = float(prior)
        self.rate, self.min_own, self.k_max = rate, min_own, k_max

    def update(self, d_seen: np.ndarray, d_own: np.ndarray) -> None:
        """Learn from the seen change ``d_seen`` for the own change ``d_own``."""
        n2 = float(d_own @ d_own)
        if n2 < self.min_own ** 2:
            return
        k_seen = min(self.k_max, max(0.0, float(d_seen @ d_own) / n2))
        self.k += self.rate * (k_seen - self.k)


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
