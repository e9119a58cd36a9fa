"""Quaternions, the floating body frame and segment states from IMUs (eq. 1–4, DESIGN.md §8).

Pure NumPy, no I/O. Sensors, in this order: 0 pelvis, 1 upper arm, 2 forearm.
Each IMU reports its orientation ``q_G_Si`` (unit quaternion ``[w, x, y, z]``, the
rotation taking sensor-frame vectors into the inertial frame ``G``, z up) and its
angular rate in its own frame ``ω_Si`` (rad/s). A calibration (``calibration.py``)
gives each sensor's mounting offset ``R_Si_Ci`` so that the segment frame is
``R_G_Ci = R_G_Si R_Si_Ci`` (equal to the body frame ``Bf`` in the stand pose).

Floating frame (eq. 1), kept upright: ``R_G_FBf(t) = Rz(ψ(t))``, ψ the heading of the
pelvis segment's forward axis ``x_p = R_G_Cp e_x`` projected on the floor,
``ψ = atan2(x_p,y, x_p,x)``; its rate ``ψ̇ = (x_p,x ẋ_p,y − x_p,y ẋ_p,x) / (x_p,x² + x_p,y²)``
with ``ẋ_p = ω_G,p × x_p``. Segment orientations (eq. 2) ``R_FBf_i = Rz(ψ)^T R_G_Ci`` and
rates (eq. 4) ``ω_FBf_i = Rz(ψ)^T (R_G_Si ω_Si − ψ̇ e_z)``: turning the body moves nothing.
"""

from __future__ import annotations

import math

import numpy as np

from console import matrix_from_quat, rotation_angle

SENSORS = ("pelvis", "upper_arm", "forearm")
"""Sensor order in every (3, ...) array of this package."""


def rot_angle(r: np.ndarray) -> float:
    """Rotation angle of a rotation matrix (rad, in [0, π])."""
    return float(rotation_angle(r))


def yaw_rotation(psi: float) -> np.ndarray:
    """``Rz(ψ)``."""
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def segment_states(quat: np.ndarray, gyro: np.ndarray, r_s_c: np.ndarray
                   ) -> tuple[float, float, np.ndarray, np.ndarray]:
    """Floating-frame heading and segment states from one IMU reading (eq. 1–4).

    Args:
        quat: sensor orientations ``q_G_Si`` (3, 4) ``[w, x, y, z]``, unit norm.
        gyro: sensor angular rates in each sensor frame (3, 3) (rad/s).
        r_s_c: mounting offsets ``R_Si_Ci`` (3, 3, 3) from the calibration.

    Returns:
        (ψ rad, ψ̇ rad/s, ``R_FBf_i`` (3, 3, 3), ``ω_FBf_i`` (3, 3) rad/s) for pelvis,
        upper arm and forearm, rates relative to the floating frame, in ``FBf`` axes.
    """
    r_g_s = matrix_from_quat(quat)
    r_g_c = r_g_s @ r_s_c
    w_g = np.einsum("nij,nj->ni", r_g_s, gyro)
    xp = r_g_c[0, :, 0]
    xdot = np.cross(w_g[0], xp)
    n2 = xp[0] * xp[0] + xp[1] * xp[1]
    psi = math.atan2(xp[1], xp[0])
    psi_dot = (xp[0] * xdot[1] - xp[1] * xdot[0]) / n2
    rz_t = yaw_rotation(psi).T
    w_g[:, 2] -= psi_dot
    return psi, psi_dot, rz_t @ r_g_c, w_g @ rz_t.T


def _qrot(w: float, x: float, y: float, z: float, vx: float, vy: float, vz: float
          ) -> tuple[float, float, float]:
    """Rotate a vector by a unit quaternion: ``v' = v + 2w (u × v) + 2 u × (u × v)``."""
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (vx + w * tx + (y * tz - z * ty),
            vy + w * ty + (z * tx - x * tz),
            vz + w * tz + (x * ty - y * tx))


def imu_twist(quat: np.ndarray, gyro: np.ndarray, r_s_c: np.ndarray, l1: float = 1.0
              ) -> np.ndarray:
    """Spatial twist of the hand in ``FBf`` from one IMU reading, ``[ω, v]`` (6,).

    ``V_s = [ω_fa, (ω_arm − ω_fa) × p_e]`` with ``p_e = −l1 R_FBf_arm e_z`` (see
    ``skeleton.twist_from_segments``), the segment rates taken relative to ``FBf``:
    ``ω_i = Rz(ψ)^T (q_i ⊗ ω_Si ⊗ q_i* − ψ̇ e_z)``. Only three segment axes are needed (the
    pelvis forward axis ``x_p = q_p ⊗ (R_Sp_Cp e_x)`` for ψ, ψ̇, and the upper arm's
    ``z_a = q_a ⊗ (R_Sa_Ca e_z)``), so the whole chain is five quaternion-vector
    rotations in scalar arithmetic: this is the per-tick hot path.

    Args:
        quat: ``q_G_Si`` (3, 4) ``[w, x, y, z]``. gyro: ``ω_Si`` (3, 3) rad/s.
        r_s_c: mounting offsets ``R_Si_Ci`` (3, 3, 3). l1: model upper-arm length.
    """
    (pw, px, py, pz), (aw, ax, ay, az), (fw, fx, fy, fz) = quat.tolist()
    (g0x, g0y, g0z), (g1x, g1y, g1z), (g2x, g2y, g2z) = gyro.tolist()
    (m0x, _, _), (m0y, _, _), (m0z, _, _) = r_s_c[0].tolist()
    (_, _, m1x), (_, _, m1y), (_, _, m1z) = r_s_c[1].tolist()
    xpx, xpy, xpz = _qrot(pw, px, py, pz, m0x, m0y, m0z)
    wpx, wpy, wpz = _qrot(pw, px, py, pz, g0x, g0y, g0z)
    zax, zay, zaz = _qrot(aw, ax, ay, az, m1x, m1y, m1z)
    wax, way, waz = _qrot(aw, ax, ay, az, g1x, g1y, g1z)
    wfx, wfy, wfz = _qrot(fw, fx, fy, fz, g2x, g2y, g2z)
    # heading rate: ψ̇ = (x ẋ_y − y ẋ_x) / (x² + y²), ẋ = ω_p × x_p
    xdx = wpy * xpz - wpz * xpy
    xdy = wpz * xpx - wpx * xpz
    n2 = xpx * xpx + xpy * xpy
    psi_dot = (xpx * xdy - xpy * xdx) / n2
    h = math.sqrt(n2)
    c, s = xpx / h, xpy / h
    # into FBf: Rz(ψ)^T v = (c vx + s vy, −s vx + c vy, vz)
    fwx, fwy, fwz = c * wfx + s * wfy, -s * wfx + c * wfy, wfz - psi_dot
    dx = c * wax + s * way - fwx
    dy = -s * wax + c * way - fwy
    dz = waz - psi_dot - fwz
    ex, ey, ez = -l1 * (c * zax + s * zay), -l1 * (-s * zax + c * zay), -l1 * zaz
    return np.array([fwx, fwy, fwz, dy * ez - dz * ey, dz * ex - dx * ez, dx * ey - dy * ex])


def imu_twist_batch(quat: np.ndarray, gyro: np.ndarray, r_s_c: np.ndarray, l1: float = 1.0
                    ) -> np.ndarray:
    """``imu_twist`` over a batch of readings: quat (N, 3, 4), gyro (N, 3, 3) -> (N, 6)."""
    r_g_s = matrix_from_quat(quat)
    w_g = np.einsum("nkij,nkj->nki", r_g_s, gyro)
    xp = r_g_s[:, 0] @ r_s_c[0, :, 0]
    za = r_g_s[:, 1] @ r_s_c[1, :, 2]
    xdot = np.cross(w_g[:, 0], xp)
    n2 = xp[:, 0] ** 2 + xp[:, 1] ** 2
    psi_dot = (xp[:, 0] * xdot[:, 1] - xp[:, 1] * xdot[:, 0]) / n2
    h = np.sqrt(n2)
    c, s = xp[:, 0] / h, xp[:, 1] / h

    def to_f(v: np.ndarray) -> np.ndarray:
        return np.stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1], v[:, 2]], -1)

    w_arm = w_g[:, 1].copy()
    w_fa = w_g[:, 2].copy()
    w_arm[:, 2] -= psi_dot
    w_fa[:, 2] -= psi_dot
    w_fa_f = to_f(w_fa)
    out = np.empty((len(quat), 6))
    out[:, :3] = w_fa_f
    out[:, 3:] = np.cross(to_f(w_arm) - w_fa_f, -l1 * to_f(za))
    return out


def hand_position(r_arm: np.ndarray, r_forearm: np.ndarray, l1: float = 1.0,
                  l2: float = 1.0) -> np.ndarray:
    """Model hand point in ``FBf``: ``q = −l1 R_arm e_z − l2 R_forearm e_z`` (unit lengths)."""
    return -l1 * r_arm[:, 2] - l2 * r_forearm[:, 2]
