"""The simulated person of ``imu-sim``: traits, arm and trunk motion, and what the IMUs read.

Seeded per session and role, drawn in one fixed order (so a seed gives one person): real
segment lengths ``l1``, ``l2`` (m), sensor mounting offsets, a visual delay (≈150 ms), an
imperfect belief of the scale, skill (gain, comfortable joint speed, motor noise, tremor,
reach), tremor frequencies (8–12 Hz) and phases, the body heading ψ in ``G`` (unknown to
the console) and the gyro biases. The arm integrates the joint rates the person intends
(rad/s) plus signal-dependent noise, tremor, postural drift (Ornstein–Uhlenbeck) and the
twitch of pressing the hand-held button; the trunk turns toward ``psi_target`` and stoops
for the calibration prelude.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from console import quat_multiply
from teleop_imu import body, operator, skeleton


def quat_from_rotvec(r: np.ndarray) -> np.ndarray:
    """Unit quaternion ``[w, x, y, z]`` of the rotation vector ``r`` (rad)."""
    angle = float(np.linalg.norm(r))
    if angle < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0])
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * np.asarray(r) / angle])

ANATOMY_LO = np.array([-1.6, -2.6, -1.6, -2.6, -1.6])
ANATOMY_HI = np.array([1.6, 0.9, 0.5, 0.0, 1.6])
"""The arm's anatomical joint range (rad)."""
PRESS_WEIGHTS = np.array([0.3, 0.3, 0.3, 1.0, 1.0])
"""Squeezing a hand-held button twitches the forearm most, the shoulder least."""
STOOP_PEAK_RAD = math.radians(40.0)
"""Deepest forward bend of the calibration stoop."""


class Person:
    """One seeded person: traits (drawn here, in a fixed order) and body state.

    Args:
        opts: the ``imu-sim`` options. rng: the person's generator (every later draw too).
        sensor_rng: the orientation filters' error draws (default: a fixed-seed one).
    """

    def __init__(self, opts: Mapping[str, Any], rng: np.random.Generator,
                 sensor_rng: np.random.Generator | None = None) -> None:
        self.opts = opts
        self.rng = rng
        self.sensor_rng = sensor_rng or np.random.default_rng(0)
        self.orient_err = np.zeros((3, 3))
        """Each sensor's orientation error (rotation vector in its frame, rad)."""
        self.l1 = float(rng.uniform(0.27, 0.34))
        self.l2 = float(rng.uniform(0.30, 0.38))
        self.mount = body.perturbed_mount(rng, 12.0)
        self.delay_ns = int(max(0.0, opts["delay_s"] * rng.uniform(0.8, 1.2)) * 1e9)
        self.scale_belief = float(1.0 + opts["scale_error"] * rng.standard_normal())
        self.scale_belief = min(1.5, max(0.6, self.scale_belief))
        # skill differs between seeded operators (gain, speed, noise, tremor)
        self.gain = opts["gain"] * float(rng.uniform(0.8, 1.25))
        self.speed = opts["speed_rad_s"] * float(rng.uniform(0.8, 1.25))
        self.motor_noise = opts["motor_noise"] * float(rng.uniform(0.7, 1.4))
        self.tremor = opts["tremor_rad"] * float(rng.uniform(0.6, 1.5))
        self.reach = opts["reach_m"] * float(rng.uniform(0.8, 1.25))
        self.hand_ready = skeleton.fk(operator.READY, self.l1, self.l2)[:3, 3]
        self.drift = np.zeros(5)
        self._jerk = np.zeros(5)
        self._jerk_t = 1.0
        self.tremor_hz = rng.uniform(8.0, 12.0, 5)
        self.tremor_phase = rng.uniform(0, 2 * np.pi, 5)
        self.psi = float(rng.uniform(-np.pi, np.pi))   # heading in G: unknown to the console
        self.psi_target = self.psi
        self.psi_home = self.psi
        self.psi_dot = 0.0
        self.bias = rng.normal(0.0, 0.002, (3, 3))
        self.theta = np.zeros(5)
        self.theta_dot = np.zeros(5)
        self.tilt = 0.0
        self.tilt_dot = 0.0
        self._next_turn = 8.0

    def walk_bias(self, dt: float) -> None:
        """The gyro biases' random walk over ``dt`` (s)."""
        walk = self.opts["gyro_bias_walk"] * math.sqrt(dt)
        self.bias = self.bias + self.rng.normal(0.0, walk, (3, 3))

    def to_posture(self, target: np.ndarray) -> np.ndarray:
        """Joint rates (rad/s) toward the posture ``target``, at the comfortable speed."""
        return operator.limit_speed(2.0 * (target - self.theta), self.speed)

    def hand_fbf(self) -> np.ndarray:
        """The real hand point in ``FBf`` (m)."""
        return skeleton.fk(self.theta, self.l1, self.l2)[:3, 3]

    def forearm_fbf(self) -> np.ndarray:
        """The real forearm's orientation in ``FBf`` (proprioception), (3, 3)."""
        return skeleton.fk(self.theta, self.l1, self.l2)[:3, :3]

    def twitch(self) -> None:
        """The involuntary arm twitch of pressing the button (``press_jerk_rad``)."""
        if self.opts["press_jerk_rad"] > 0:
            self._jerk = self.opts["press_jerk_rad"] * PRESS_WEIGHTS * \
                self.rng.standard_normal(5)
            self._jerk_t = 0.0

    def stoop(self, t: float, half: float) -> str:
        """The calibration prelude at ``t`` (s): stand for ``half`` s, then stoop forward
        and back up over ``half`` s. Returns ``"stand"``, ``"stoop"`` or ``""`` (done)."""
        if t < half:
            return "stand"
        if t < 2.0 * half:
            u = (t - half) / half
            self.tilt = STOOP_PEAK_RAD * 0.5 * (1 - math.cos(2 * math.pi * u))
            self.tilt_dot = STOOP_PEAK_RAD * math.pi * math.sin(2 * math.pi * u) / half
            return "stoop"
        self.tilt = 0.0
        return ""

    def move(self, intent: np.ndarray, dt: float, t: float, in_task: bool) -> None:
        """Integrate the arm over ``dt``: ``intent`` (rad/s) + signal-dependent noise +
        physiological tremor, and (``in_task``) drift and the button twitch; ``t`` (s)."""
        rng = self.rng
        noisy = intent * (1.0 + self.motor_noise * rng.standard_normal(5))
        noisy += 0.004 * rng.standard_normal(5) * (np.abs(intent).max() > 1e-6)
        w = 2 * np.pi * self.tremor_hz
        amp = self.tremor if in_task else 0.0
        tremor = amp * w * np.cos(w * t + self.tremor_phase)
        drift_rate = np.zeros(5)
        if in_task and self.opts["drift_rad"] > 0:
            tau, sig = self.opts["drift_tau_s"], self.opts["drift_rad"]
            step = -self.drift * (dt / tau) + sig * math.sqrt(2 * dt / tau) * rng.standard_normal(5)
            self.drift = self.drift + step
            drift_rate = step / dt
        jerk_rate = np.zeros(5)
        if self._jerk_t < 0.15:   # a half-sine velocity pulse moving the arm by _jerk
            jerk_rate = self._jerk * (math.pi / 0.3) * math.sin(math.pi * self._jerk_t / 0.15)
            self._jerk_t += dt
        self.theta_dot = noisy + tremor + drift_rate + jerk_rate
        self.theta = np.clip(self.theta + self.theta_dot * dt, ANATOMY_LO, ANATOMY_HI)

    def turn(self, dt: float, stage_t: float, wander: bool) -> None:
        """Turn the body toward ``psi_target``; with ``wander``, pick a new heading within
        ``turn_deg`` of the start every 6–12 s of the stage (``stage_t``, s)."""
        amp = math.radians(self.opts["turn_deg"])
        if amp > 0 and stage_t >= self._next_turn and wander:
            self.psi_target = self.psi_home + float(self.rng.uniform(-amp, amp))
            self._next_turn = stage_t + float(self.rng.uniform(6.0, 12.0))
        err = self.psi_target - self.psi
        if abs(err) > 1e-4:
            rate = max(-0.6, min(0.6, 2.0 * err))
            self.psi_dot = rate
            self.psi += rate * dt

    def readings(self, calib: float, dt: float) -> dict[str, np.ndarray]:
        """The sample values: ``quat`` with the orientation filter's error, noisy biased
        ``gyro``, ``calib``, ``truth`` (the hand in ``G``, m, with the shoulder 1.4 m up);
        ``dt`` (s) since the last reading.

        The orientation error is an Ornstein–Uhlenbeck rotation per sensor, stationary std
        ``orient_noise_deg`` per axis, time constant 1 s: the slowly wandering error of a
        sensor-fusion filter (Xsens MTw Awinda: 0.75° RMS roll/pitch, 1.5° heading, dynamic;
        one figure, the roll/pitch one, for all three axes here).
        """
        quat, gyro = body.imu_readings(self.theta, self.theta_dot, self.psi, self.psi_dot,
                                       self.mount, self.tilt, self.tilt_dot)
        sig = math.radians(self.opts["orient_noise_deg"])
        if sig > 0:
            a = min(1.0, dt / 1.0)
            self.orient_err = (1 - a) * self.orient_err + sig * math.sqrt(2 * a) * \
                self.sensor_rng.standard_normal((3, 3))
            for i in range(3):
                quat[i] = quat_multiply(quat[i], quat_from_rotvec(self.orient_err[i]))
        gyro = gyro + self.bias + self.rng.normal(0.0, self.opts["gyro_noise"], (3, 3))
        truth = body.hand_point(self.theta, self.psi, self.l1, self.l2,
                                np.array([0.0, 0.0, 1.4]))
        return {"quat": quat, "gyro": gyro, "calib": np.array([calib]), "truth": truth}
