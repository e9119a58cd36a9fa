"""UR's pose and twist conventions and the project's, in one place (pure NumPy).

UR: a pose is ``[x, y, z, rx, ry, rz]`` (m; axis-angle rotation vector, rad) of the TCP in
the robot's base frame; ``speedl`` and ``actual_TCP_speed`` are ``[vx, vy, vz, ωx, ωy, ωz]``
in that base frame; ``actual_TCP_force`` is ``[Fx, Fy, Fz, Tx, Ty, Tz]`` there. The project:
a 4×4 pose in ``B``, twists ``[ω, v]`` at the TCP in ``B``. ``base`` is the UR base frame's
pose in ``B`` (4×4; identity when the robot's base is ``B``).
"""

from __future__ import annotations

import numpy as np

from console import exp_so3, log_so3


def pose_from_ur(p: np.ndarray, base: np.ndarray | None = None) -> np.ndarray:
    """The 4×4 pose in ``B`` of a UR pose ``[x, y, z, rx, ry, rz]``."""
    p = np.asarray(p, dtype=float)
    T = np.eye(4)
    T[:3, :3] = exp_so3(p[3:6])
    T[:3, 3] = p[:3]
    return T if base is None else base @ T


def pose_to_ur(T: np.ndarray, base: np.ndarray | None = None) -> np.ndarray:
    """The UR pose ``[x, y, z, rx, ry, rz]`` of a 4×4 pose in ``B``."""
    T = np.asarray(T, dtype=float)
    if base is not None:
        T = np.linalg.inv(base) @ T
    return np.concatenate([T[:3, 3], log_so3(T[:3, :3])])


def twist_to_ur(twist: np.ndarray, base: np.ndarray | None = None) -> np.ndarray:
    """UR's ``[v, ω]`` in its base frame of a twist ``[ω, v]`` at the TCP in ``B``."""
    tw = np.asarray(twist, dtype=float)
    R = np.eye(3) if base is None else base[:3, :3]
    return np.concatenate([R.T @ tw[3:6], R.T @ tw[:3]])


def twist_from_ur(xd: np.ndarray, base: np.ndarray | None = None) -> np.ndarray:
    """The twist ``[ω, v]`` in ``B`` of UR's ``[v, ω]`` in its base frame."""
    xd = np.asarray(xd, dtype=float)
    R = np.eye(3) if base is None else base[:3, :3]
    return np.concatenate([R @ xd[3:6], R @ xd[:3]])


def wrench_from_ur(f: np.ndarray, base: np.ndarray | None = None) -> tuple[np.ndarray,
                                                                              np.ndarray]:
    """Force and torque in ``B`` (N, N·m) of UR's ``[F, T]`` in its base frame."""
    f = np.asarray(f, dtype=float)
    R = np.eye(3) if base is None else base[:3, :3]
    return R @ f[:3], R @ f[3:6]
