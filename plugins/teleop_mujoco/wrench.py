"""The wrench the environment exerts on the tool, from the wrist F/T sensor and the grip
accelerometer (pure; no MuJoCo).

The gripper (mass ``m_g``, centre of mass ``c_g``) obeys ``F_s + m_g g + F_env = m_g a``
with ``F_s``, ``τ_s`` what the wrist exerts on it (the F/T reading about the F/T site
``p_ft``). The accelerometer at ``c_g`` measures the proper acceleration ``a − g``, so::

    F_env = m_g (a − g) − F_s
    τ_env = (c_g − p_ft) × m_g (a − g) − τ_s

(about ``p_ft``; the gripper's rotational inertia neglected: ≈ 1e-3 kg m² × α). Every
vector in one frame (the backend uses ``B``); N, N·m, m/s², m.
"""

from __future__ import annotations

import numpy as np


def environment_wrench(readings: np.ndarray, m_g: float, r: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """``(F_env, τ_env)`` from ``readings`` (3, 3) = rows ``F_s``, ``τ_s``, ``a − g`` and the
    lever ``r = c_g − p_ft`` (3,)."""
    (sfx, sfy, sfz), (stx, sty, stz), (ax, ay, az) = readings.tolist()
    fx, fy, fz = m_g * ax, m_g * ay, m_g * az  # m (a - g) of the gripper
    rx, ry, rz = r.tolist()
    return (np.array([fx - sfx, fy - sfy, fz - sfz]),
            np.array([ry * fz - rz * fy - stx, rz * fx - rx * fz - sty,
                      rx * fy - ry * fx - stz]))
