"""Parameter-invariant 5-DOF skeleton of the right arm (Noh et al. 2024, DESIGN.md §8).

Pure NumPy, no I/O. Frame: the floating body frame ``FBf`` at the shoulder, x = the
operator's heading, z = up. Home pose: the arm hanging straight down,
``M = [I, (0, 0, -(l1 + l2))]``; with ``l1 = l2 = 1`` (the defaults) the model is
identical for every operator. Angles in rad, rates in rad/s, lengths in m (or the unit
length), twists ``[ω, v]`` (angular first).

Screw axes ``S_i = (ω_i, v_i)``, ``v_i = -ω_i × q_i``::

    i  ω_i        q_i          v_i
    1  (0,0,1)    (0,0,0)      (0,0,0)       shoulder yaw
    2  (0,1,0)    (0,0,0)      (0,0,0)       shoulder pitch (flexion)
    3  (1,0,0)    (0,0,0)      (0,0,0)       shoulder roll (abduction)
    4  (0,1,0)    (0,0,-l1)    (l1,0,0)      elbow flexion
    5  (0,0,-1)   (0,0,-l1)    (0,0,0)       forearm pronation

Because axes 1–3 meet at the shoulder and axes 4–5 at the elbow, the product of
exponentials (``console.product_of_exponentials``, which the tests hold it to) collapses to
closed form:
``R_arm = Rz(θ1) Ry(θ2) Rx(θ3)``, ``R_hand = R_arm Ry(θ4) Rz(-θ5)``,
``p_elbow = R_arm (0, 0, -l1)``, ``p_hand = p_elbow + R_arm Ry(θ4) (0, 0, -l2)``.
"""

from __future__ import annotations

import numpy as np

from console import adjoint

SCREW_AXES_UNIT = np.array([
    [0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
    [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 1.0, 0.0, 0.0],
    [0.0, 0.0, -1.0, 0.0, 0.0, 0.0],
]).T
"""Space screw axes of the unit skeleton as columns, (6, 5), ``[ω; v]``."""


def screw_axes(l1: float = 1.0) -> np.ndarray:
    """Space screw axes ``S_i`` as columns, (6, 5); only ``v_4 = (l1, 0, 0)`` depends on l1."""
    s = SCREW_AXES_UNIT.copy()
    s[3, 3] = l1
    return s


def home(l1: float = 1.0, l2: float = 1.0) -> np.ndarray:
    """Home configuration ``M = [I, (0, 0, -(l1 + l2))]`` of the hand, (4, 4)."""
    m = np.eye(4)
    m[2, 3] = -(l1 + l2)
    return m


def _trig(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    theta = np.asarray(theta, dtype=float)
    if theta.shape != (5,):
        raise ValueError(f"theta must have shape (5,), got {theta.shape}")
    return np.cos(theta), np.sin(theta)


def _arm_rotation(c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """``Rz(θ1) Ry(θ2) Rx(θ3)`` from cosines / sines."""
    c1, c2, c3 = c[0], c[1], c[2]
    s1, s2, s3 = s[0], s[1], s[2]
    return np.array([
        [c1 * c2, c1 * s2 * s3 - s1 * c3, c1 * s2 * c3 + s1 * s3],
        [s1 * c2, s1 * s2 * s3 + c1 * c3, s1 * s2 * c3 - c1 * s3],
        [-s2, c2 * s3, c2 * c3],
    ])


def _elbow_rotation(c4: float, s4: float, c5: float, s5: float) -> np.ndarray:
    """``Ry(θ4) Rz(-θ5)``."""
    return np.array([
        [c4 * c5, c4 * s5, s4],
        [-s5, c5, 0.0],
        [-s4 * c5, -s4 * s5, c4],
    ])


def fk(theta: np.ndarray, l1: float = 1.0, l2: float = 1.0) -> np.ndarray:
    """Hand pose in ``FBf``: ``T(θ) = e^[S1]θ1 … e^[S5]θ5 M``, (4, 4).

    Closed form: ``R = Rz(θ1) Ry(θ2) Rx(θ3) Ry(θ4) Rz(-θ5)``,
    ``p = R_arm ((0, 0, -l1) + Ry(θ4) (0, 0, -l2))`` with
    ``Ry(θ4) (0, 0, -l2) = (-l2 sin θ4, 0, -l2 cos θ4)``.
    """
    c, s = _trig(theta)
    r_arm = _arm_rotation(c, s)
    t = np.eye(4)
    t[:3, :3] = r_arm @ _elbow_rotation(c[3], s[3], c[4], s[4])
    t[:3, 3] = r_arm @ np.array([-l2 * s[3], 0.0, -l1 - l2 * c[3]])
    return t


def space_jacobian(theta: np.ndarray, l1: float = 1.0, l2: float = 1.0) -> np.ndarray:
    """Space Jacobian ``J_s(θ)``, (6, 5), columns ``J_si = Ad(e^[S1]θ1…e^[S(i-1)]θ(i-1)) S_i``.

    Closed form (``R_a = Rz(θ1) Ry(θ2) Rx(θ3)``, ``e_x, e_y, e_z`` the unit axes):
    ``J_s1 = (e_z, 0)``, ``J_s2 = (Rz(θ1) e_y, 0)``, ``J_s3 = (Rz(θ1) Ry(θ2) e_x, 0)``,
    ``J_s4 = (R_a e_y, R_a (l1, 0, 0))``,
    ``J_s5 = (-R_a Ry(θ4) e_z, R_a (0, l1 sin θ4, 0))``.
    ``l2`` does not enter (the hand length only moves the end point); it is accepted
    for a uniform signature.
    """
    del l2
    c, s = _trig(theta)
    r_arm = _arm_rotation(c, s)
    j = np.zeros((6, 5))
    j[2, 0] = 1.0
    j[0, 1], j[1, 1] = -s[0], c[0]
    j[0, 2], j[1, 2], j[2, 2] = c[0] * c[1], s[0] * c[1], -s[1]
    j[:3, 3] = r_arm[:, 1]
    j[3:, 3] = l1 * r_arm[:, 0]
    j[:3, 4] = -(s[3] * r_arm[:, 0] + c[3] * r_arm[:, 2])
    j[3:, 4] = (l1 * s[3]) * r_arm[:, 1]
    return j


def body_jacobian(theta: np.ndarray, l1: float = 1.0, l2: float = 1.0) -> np.ndarray:
    """Body Jacobian ``J_b(θ) = [Ad_{T(θ)^-1}] J_s(θ)``, (6, 5), twists in the hand frame.

    With ``T = (R, p)``: ``J_b = [[R^T, 0], [-R^T [p], R^T]] J_s``. At θ = 0 it equals the
    body screws (Table 3): ``B1 = (e_z, 0)``, ``B2 = (e_y, (-(l1+l2), 0, 0))``,
    ``B3 = (e_x, (0, l1+l2, 0))``, ``B4 = (e_y, (-l2, 0, 0))``, ``B5 = (-e_z, 0)``.
    """
    t = fk(theta, l1, l2)
    rt = t[:3, :3].T
    t_inv = np.eye(4)
    t_inv[:3, :3], t_inv[:3, 3] = rt, -rt @ t[:3, 3]
    return adjoint(t_inv) @ space_jacobian(theta, l1, l2)


def spatial_twist(theta: np.ndarray, theta_dot: np.ndarray, l1: float = 1.0,
                  l2: float = 1.0) -> np.ndarray:
    """Spatial twist of the hand ``V_s = J_s(θ) θ̇ = [ω_s, v_s]``, (6,), in ``FBf``.

    ``v_s`` is the velocity of the body point at the ``FBf`` origin; the hand point
    ``q`` moves at ``q̇ = v_s + ω_s × q`` (eq. 14).
    """
    theta_dot = np.asarray(theta_dot, dtype=float)
    if theta_dot.shape != (5,):
        raise ValueError(f"theta_dot must have shape (5,), got {theta_dot.shape}")
    return space_jacobian(theta, l1, l2) @ theta_dot


def cwr(twist: np.ndarray, eps_a: float, eps_l: float) -> np.ndarray:
    """Component-wise rescaling (eq. 15): ``V' = diag(eps_a I3, eps_l I3) V``, (6,)."""
    return np.asarray(twist, dtype=float) * np.array([eps_a, eps_a, eps_a, eps_l, eps_l, eps_l])


def point_velocity(twist: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Velocity of the body point at ``point`` under the spatial twist: ``v + ω × p`` (m/s)."""
    twist = np.asarray(twist, dtype=float)
    return twist[..., 3:] + np.cross(twist[..., :3], point)


def twist_from_segments(r_arm: np.ndarray, w_arm: np.ndarray, w_forearm: np.ndarray,
                        l1: float = 1.0) -> np.ndarray:
    """Singularity-free spatial twist of the hand from segment orientations and rates.

    The hand rides on the forearm, so ``ω_s = ω_forearm``; the hand point
    ``q = p_e + p_f`` with ``p_e = R_arm (0, 0, -l1)`` (elbow) and ``p_f`` along the
    forearm moves at ``q̇ = ω_arm × p_e + ω_forearm × p_f``; hence
    ``v_s = q̇ - ω_s × q = (ω_arm - ω_forearm) × p_e``::

        V_s = [ω_forearm, (ω_arm - ω_forearm) × p_e]

    No joint angle is extracted, so nothing is singular at θ2 = ±90°; wherever the
    5-DOF model holds (the elbow's relative rate spans its two axes) this equals
    ``J_s(θ) θ̇`` exactly. All vectors in ``FBf`` (rad/s); works on leading batch axes.

    Args:
        r_arm: upper-arm segment orientation in ``FBf``, (..., 3, 3).
        w_arm: upper-arm angular velocity in ``FBf`` (rad/s), (..., 3).
        w_forearm: forearm angular velocity in ``FBf`` (rad/s), (..., 3).
        l1: upper-arm length of the model (1 for the parameter-invariant skeleton).
    """
    p_e = -l1 * np.asarray(r_arm)[..., :, 2]
    w_f = np.asarray(w_forearm, dtype=float)
    out = np.empty(w_f.shape[:-1] + (6,))
    out[..., :3] = w_f
    out[..., 3:] = np.cross(np.asarray(w_arm) - w_f, p_e)
    return out


def joint_angles(r_arm: np.ndarray, r_forearm: np.ndarray) -> tuple[np.ndarray, float]:
    """Joint angles from segment orientations in ``FBf`` by the stated decomposition.

    ``R_arm = Rz(θ1) Ry(θ2) Rx(θ3)``: ``θ2 = atan2(-R20, √(R00² + R10²))``,
    ``θ1 = atan2(R10, R00)``, ``θ3 = atan2(R21, R22)`` (singular at θ2 = ±90°, where
    θ1 and θ3 are not separable; the returned split then sets θ3 from the remaining
    rotation with θ1 = 0). ``R_rel = R_arm^T R_forearm = Ry(θ4) Rz(-θ5)``:
    ``θ4 = atan2(R02, R22)``, ``θ5 = -atan2(R10, R11)``.

    Returns:
        (θ (5,), residual) where residual = ``|R_rel[1, 2]|`` measures how far the
        elbow's relative rotation leaves the model's two axes (0 when it holds).
    """
    ra = np.asarray(r_arm, dtype=float)
    rel = ra.T @ np.asarray(r_forearm, dtype=float)
    cos2 = np.hypot(ra[0, 0], ra[1, 0])
    t2 = np.arctan2(-ra[2, 0], cos2)
    if cos2 > 1e-9:
        t1 = np.arctan2(ra[1, 0], ra[0, 0])
        t3 = np.arctan2(ra[2, 1], ra[2, 2])
    else:  # gimbal lock: only θ1 - θ3 (or θ1 + θ3) is defined
        t1 = 0.0
        t3 = np.arctan2(-ra[1, 2], ra[1, 1])
    t4 = np.arctan2(rel[0, 2], rel[2, 2])
    t5 = -np.arctan2(rel[1, 0], rel[1, 1])
    return np.array([t1, t2, t3, t4, t5]), float(abs(rel[1, 2]))


def joint_rates(theta: np.ndarray, w_arm: np.ndarray, w_forearm: np.ndarray) -> np.ndarray:
    """Joint rates by least squares of the measured segment angular velocities.

    Six equations, five unknowns, against the angular rows ``J_ω`` of ``J_s``:
    ``ω_arm = Σ_{i≤3} J_ωi θ̇_i``, ``ω_forearm = Σ_{i≤5} J_ωi θ̇_i``. Rank-deficient at
    θ2 = ±90° (``J_ω1 ∥ J_ω3``); the minimum-norm solution is returned there. Use
    ``twist_from_segments`` for the twist itself.
    """
    jw = space_jacobian(theta)[:3]
    a = np.zeros((6, 5))
    a[:3, :3] = jw[:, :3]
    a[3:] = jw
    b = np.concatenate([np.asarray(w_arm, float), np.asarray(w_forearm, float)])
    return np.linalg.lstsq(a, b, rcond=None)[0]


def rot_x(a: float) -> np.ndarray:
    """Rotation about x by ``a`` rad."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    """Rotation about y by ``a`` rad."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    """Rotation about z by ``a`` rad."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def segment_kinematics(theta: np.ndarray, theta_dot: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Segment orientations and angular velocities in ``FBf`` of a joint motion.

    ``R_arm = Rz Ry Rx``, ``R_forearm = R_arm Ry(θ4) Rz(-θ5)``;
    ``ω_arm = J_ω[:, :3] θ̇[:3]``, ``ω_forearm = J_ω θ̇`` (the angular rows of ``J_s``).

    Returns:
        (R_arm, ω_arm, R_forearm, ω_forearm).
    """
    c, s = _trig(theta)
    r_arm = _arm_rotation(c, s)
    r_fa = r_arm @ _elbow_rotation(c[3], s[3], c[4], s[4])
    jw = space_jacobian(theta)[:3]
    td = np.asarray(theta_dot, dtype=float)
    return r_arm, jw[:, :3] @ td[:3], r_fa, jw @ td
