"""SO(3) and SE(3), pure NumPy (no I/O): the one place for rotations, poses and screws.

Parameterisation, everywhere: quaternions are ``[w, x, y, z]`` (Hamilton, unit norm); a
rotation vector ``ω = θ k`` is the axis k scaled by the angle θ (rad), ``exp([ω]) = R``;
twists and screws are ``[ω, v]`` (angular first; rad/s and m/s, or per unit θ), and a pose
``T = (R, p)`` is the 4 × 4 homogeneous matrix. ``SO3`` and ``SE3`` are frozen values over
these functions (Lynch & Park, *Modern Robotics*, ch. 3–4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def skew(w: np.ndarray) -> np.ndarray:
    """The skew matrix ``[w]`` with ``[w] u = w × u``, (3,) → (3, 3)."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def matrix_from_quat(q: np.ndarray) -> np.ndarray:
    """Rotation matrices of unit quaternions, (…, 4) → (…, 3, 3)."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    r = np.empty(q.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1 - 2 * (yy + zz)
    r[..., 0, 1] = 2 * (xy - wz)
    r[..., 0, 2] = 2 * (xz + wy)
    r[..., 1, 0] = 2 * (xy + wz)
    r[..., 1, 1] = 1 - 2 * (xx + zz)
    r[..., 1, 2] = 2 * (yz - wx)
    r[..., 2, 0] = 2 * (xz - wy)
    r[..., 2, 1] = 2 * (yz + wx)
    r[..., 2, 2] = 1 - 2 * (xx + yy)
    return r


def quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w ≥ 0) of a rotation matrix, by Shepperd's method (stable for all R)."""
    R = np.asarray(R, dtype=float)
    t = R[0, 0] + R[1, 1] + R[2, 2]
    if t > 0:
        s = 2.0 * math.sqrt(1.0 + t)
        q = np.array([0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s,
                      (R[1, 0] - R[0, 1]) / s])
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(1e-300, 1.0 + R[i, i] - R[j, j] - R[k, k]))
        q = np.empty(4)
        q[0] = (R[k, j] - R[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + k] = (R[k, i] + R[i, k]) / s
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def exp_so3(w: np.ndarray) -> np.ndarray:
    """Rodrigues: ``exp([ω]) = I + sin θ/θ [ω] + (1 − cos θ)/θ² [ω]²`` (ω in rad)."""
    w = np.asarray(w, dtype=float)
    th = math.sqrt(float(w @ w))
    K = skew(w)
    if th < 1e-9:
        return np.eye(3) + K
    return np.eye(3) + math.sin(th) / th * K + (1 - math.cos(th)) / th ** 2 * (K @ K)


def log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation vector ``θ k`` (θ ∈ [0, π], rad) with ``exp_so3(θ k) = R``; robust near 0, π."""
    q = quat_from_matrix(R)
    v = q[1:]
    s = float(np.linalg.norm(v))
    if s < 1e-12:
        return 2.0 * v
    return v * (2.0 * math.atan2(s, q[0]) / s)


def rotation_angle(R: np.ndarray) -> np.ndarray:
    """Rotation angles θ ∈ [0, π] (rad) of rotation matrices, (…, 3, 3) → (…):
    ``cos θ = (tr R − 1) / 2``."""
    R = np.asarray(R, dtype=float)
    return np.arccos(np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0))


def rotation_about(axis: np.ndarray, angle: float) -> np.ndarray:
    """The rotation by ``angle`` (rad) about ``axis`` (any non-zero length)."""
    k = np.asarray(axis, dtype=float)
    return exp_so3(k * (angle / math.sqrt(float(k @ k))))


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a ⊗ b`` of quaternions ``[w, x, y, z]`` (rotation ``a`` after ``b``)."""
    aw, ax, ay, az = np.asarray(a, dtype=float).tolist()
    bw, bx, by, bz = np.asarray(b, dtype=float).tolist()
    return np.array([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw])


def _left_jacobian_coeffs(th: float) -> tuple[float, float]:
    """``(1 − cos θ)/θ², (θ − sin θ)/θ³`` of ``V = I + a [ω] + b [ω]²`` (series near 0)."""
    if th < 1e-2:  # the closed forms cancel: (1 − cos θ) is ≈ θ²/2 in a few digits
        t2 = th * th
        return 0.5 - t2 / 24.0 + t2 * t2 / 720.0, 1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0
    return (1.0 - math.cos(th)) / th ** 2, (th - math.sin(th)) / th ** 3


def exp_se3(twist: np.ndarray) -> np.ndarray:
    """``exp([V])`` of a twist ``V = [ω, v]`` (one unit of time), (6,) → (4, 4).

    ``R = exp([ω])``, ``p = (I + (1 − cos θ)/θ² [ω] + (θ − sin θ)/θ³ [ω]²) v``, θ = |ω|.
    """
    V = np.asarray(twist, dtype=float)
    w, v = V[:3], V[3:]
    K = skew(w)
    a, b = _left_jacobian_coeffs(math.sqrt(float(w @ w)))
    T = np.eye(4)
    T[:3, :3] = exp_so3(w)
    T[:3, 3] = v + a * (K @ v) + b * (K @ (K @ v))
    return T


def log_se3(T: np.ndarray) -> np.ndarray:
    """The twist ``[ω, v]`` with ``exp_se3([ω, v]) = T`` (θ = |ω| ∈ [0, π]), (4, 4) → (6,).

    ``v = V⁻¹ p``, ``V⁻¹ = I − ½ [ω] + (1 − θ sin θ / (2 (1 − cos θ)))/θ² [ω]²``.
    """
    T = np.asarray(T, dtype=float)
    w = log_so3(T[:3, :3])
    th = math.sqrt(float(w @ w))
    K = skew(w)
    if th < 1e-2:
        c = 1.0 / 12.0 + th * th / 720.0 + th ** 4 / 30240.0
    else:
        c = (1.0 - th * math.sin(th) / (2.0 * (1.0 - math.cos(th)))) / th ** 2
    p = T[:3, 3]
    return np.concatenate([w, p - 0.5 * (K @ p) + c * (K @ (K @ p))])


def adjoint(T: np.ndarray) -> np.ndarray:
    """``[Ad_T] = [[R, 0], [[p] R, R]]`` of ``T = (R, p)``, acting on ``[ω, v]``, (6, 6)."""
    T = np.asarray(T, dtype=float)
    R, p = T[:3, :3], T[:3, 3]
    ad = np.zeros((6, 6))
    ad[:3, :3] = R
    ad[3:, 3:] = R
    ad[3:, :3] = skew(p) @ R
    return ad


def product_of_exponentials(screws: np.ndarray, theta: np.ndarray, home: np.ndarray
                            ) -> np.ndarray:
    """Space-frame PoE ``T(θ) = e^[S1]θ1 … e^[Sn]θn M``.

    Args:
        screws: space screw axes ``S_i = [ω_i, v_i]`` as columns, (6, n).
        theta: joint values (rad, or m for prismatic screws), (n,).
        home: the end frame's pose ``M`` at θ = 0, (4, 4).
    """
    S = np.asarray(screws, dtype=float)
    T = np.eye(4)
    for i, th in enumerate(np.asarray(theta, dtype=float).tolist()):
        T = T @ exp_se3(S[:, i] * th)
    return T @ np.asarray(home, dtype=float)


def poe_space_jacobian(screws: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Space Jacobian ``J_si = [Ad(e^[S1]θ1 … e^[S(i−1)]θ(i−1))] S_i``, (6, n), rows ``[ω, v]``."""
    S = np.asarray(screws, dtype=float)
    J = np.empty_like(S)
    T = np.eye(4)
    for i, th in enumerate(np.asarray(theta, dtype=float).tolist()):
        J[:, i] = adjoint(T) @ S[:, i]
        T = T @ exp_se3(S[:, i] * th)
    return J


@dataclass(frozen=True, slots=True)
class SO3:
    """A rotation, kept as its unit quaternion ``wxyz`` = ``[w, x, y, z]``."""

    wxyz: np.ndarray

    @classmethod
    def identity(cls) -> SO3:
        return cls(np.array([1.0, 0.0, 0.0, 0.0]))

    @classmethod
    def from_matrix(cls, R: np.ndarray) -> SO3:
        return cls(quat_from_matrix(R))

    @classmethod
    def exp(cls, w: np.ndarray) -> SO3:
        """The rotation of the rotation vector ``w`` (rad)."""
        return cls.from_matrix(exp_so3(w))

    def as_matrix(self) -> np.ndarray:
        return matrix_from_quat(self.wxyz)

    def log(self) -> np.ndarray:
        """Rotation vector (rad), angle in [0, π]."""
        return log_so3(self.as_matrix())

    def inverse(self) -> SO3:
        w, x, y, z = self.wxyz.tolist()
        return SO3(np.array([w, -x, -y, -z]))

    def __matmul__(self, other: SO3) -> SO3:
        """Composition: ``(a @ b).apply(u) = a.apply(b.apply(u))``."""
        q = quat_multiply(self.wxyz, other.wxyz)
        return SO3(q / np.linalg.norm(q))

    def apply(self, u: np.ndarray) -> np.ndarray:
        return self.as_matrix() @ np.asarray(u, dtype=float)


@dataclass(frozen=True, slots=True)
class SE3:
    """A pose ``T = (R, p)``: ``rotation`` an ``SO3``, ``translation`` p (m), (3,)."""

    rotation: SO3
    translation: np.ndarray

    @classmethod
    def identity(cls) -> SE3:
        return cls(SO3.identity(), np.zeros(3))

    @classmethod
    def from_matrix(cls, T: np.ndarray) -> SE3:
        T = np.asarray(T, dtype=float)
        return cls(SO3.from_matrix(T[:3, :3]), T[:3, 3].copy())

    @classmethod
    def exp(cls, twist: np.ndarray) -> SE3:
        """The pose reached by the twist ``[ω, v]`` in one unit of time."""
        return cls.from_matrix(exp_se3(twist))

    def as_matrix(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = self.rotation.as_matrix()
        T[:3, 3] = self.translation
        return T

    def log(self) -> np.ndarray:
        """The twist ``[ω, v]`` with ``SE3.exp`` of it equal to this pose."""
        return log_se3(self.as_matrix())

    def inverse(self) -> SE3:
        r = self.rotation.inverse()
        return SE3(r, -r.apply(self.translation))

    def __matmul__(self, other: SE3) -> SE3:
        return SE3(self.rotation @ other.rotation,
                   self.rotation.apply(other.translation) + self.translation)

    def apply(self, u: np.ndarray) -> np.ndarray:
        return self.rotation.apply(u) + self.translation

    def adjoint(self) -> np.ndarray:
        return adjoint(self.as_matrix())
