"""Differential inverse kinematics over a Pinocchio arm model (DESIGN.md §10).

One control step maps a desired TCP twist ``V = [ω, v]`` (rad/s, m/s; ``ω`` and the TCP
point velocity ``v`` both in the base frame ``B``) to joint velocities ``q̇`` (rad/s):

1. Damped least squares with singularity-adaptive damping (Nakamura & Hanafusa 1986,
   Chiaverini 1997). With ``J = U Σ Vᵀ`` and ``σ_min`` its smallest singular value,

       λ² = λ_max² (1 − (σ_min / ε)²)   if σ_min < ε, else 0
       J⁺_λ = V diag(σ_i / (σ_i² + λ²)) Uᵀ,      q̇_task = J⁺_λ V

   so far from singularities the solution is exact, and near one the speed along the
   vanishing direction goes smoothly to zero instead of blowing up (no joint flip).
2. A posture task in the null space: ``q̇ += (I − J⁺_λ J) k_p (q_posture − q)``.
3. Joint speed limits: the whole ``q̇`` is scaled by ``min(1, min_i q̇max_i / |q̇_i|)``,
   which keeps the TCP direction.
4. Joint position margins: a joint that would come closer than ``margin`` to a limit
   within this step is saturated at the speed that stops it there, and the remaining
   joints re-solve the rest of the twist (saturation in the null space, SNS, Flacco et
   al. 2012); a last clip guarantees the bounds.

Pinocchio orders spatial vectors ``[v, ω]``; this project uses ``[ω, v]``. The conversion
lives in exactly one place, ``from_pinocchio``, which ``ArmKinematics`` uses for every
Jacobian it returns. Every function except ``ArmKinematics``'s model loading is pure NumPy
and LAPACK (``console.kinematics.linalg``; no I/O, clock or logging).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from console.extras import require
from console.kinematics.linalg import is_positive_definite, spd_solve, sym_eigvals
from console.kinematics.se3 import log_so3
from console.types import frozen

_PIN_TO_OURS = np.array([3, 4, 5, 0, 1, 2])


def from_pinocchio(jac_pin: np.ndarray) -> np.ndarray:
    """Reorder a Pinocchio Jacobian or twist ``[v, ω]`` (rows) to ``[ω, v]``.

    The permutation swaps the linear and angular blocks; it is its own inverse, so
    ``from_pinocchio`` also maps ``[ω, v]`` back to Pinocchio's order.

    Args:
        jac_pin: (6, n) Jacobian or (6,) spatial vector, rows ``[v, ω]``.

    Returns:
        The same rows as ``[ω, v]``.
    """
    return np.asarray(jac_pin).take(_PIN_TO_OURS, 0)  # the method: a third of ``[...]``'s cost


@dataclass(frozen=True)
class IKParams:
    """Limits and gains of one differential-IK step.

    Attributes:
        q_min, q_max: joint position limits (rad), (n,).
        qd_max: joint speed limits (rad/s), (n,).
        margin: keep this far from the position limits (rad).
        sigma_eps: singular value below which damping starts (``ε``; m/rad, J's units).
        lambda_max: damping at a full singularity (``λ_max``).
        posture: the null-space posture (rad), (n,); None disables the posture task.
        posture_gain: ``k_p`` of the posture task (1/s).
    """

    q_min: np.ndarray
    q_max: np.ndarray
    qd_max: np.ndarray
    margin: float = 0.05
    sigma_eps: float = 0.04
    lambda_max: float = 0.04
    posture: np.ndarray | None = None
    posture_gain: float = 0.5
    _bounds: tuple[tuple[float, float, float], ...] = field(init=False, repr=False,
                                                            compare=False)

    def __post_init__(self) -> None:
        # per joint (lower bound, upper bound, 1 / speed limit), as floats: the per-step
        # checks on a handful of joints are cheaper in plain Python than in NumPy
        lo = (np.asarray(self.q_min, float) + self.margin).tolist()
        hi = (np.asarray(self.q_max, float) - self.margin).tolist()
        inv = (1.0 / np.asarray(self.qd_max, float)).tolist()
        object.__setattr__(self, "_bounds", tuple(zip(lo, hi, inv, strict=True)))


@frozen
class IKInfo:
    """Diagnostics of one IK step.

    Attributes:
        gram: ``JᵀJ`` (``JJᵀ`` when J has more than 6 columns); its eigenvalues are ``σ_i²``.
        damping: the ``λ`` used.
        speed_scale: the joint-speed scale factor applied (1 = none).
        saturated: joints held by the position margins, (n,) bool.
    """

    gram: np.ndarray
    damping: float
    speed_scale: float
    saturated: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))

    @property
    def sigma_min(self) -> float:
        """Smallest singular value of ``J`` (computed on demand, off the tick)."""
        return math.sqrt(max(float(sym_eigvals(self.gram)[0]), 0.0))

    @property
    def cond(self) -> float:
        """Condition number ``σ_max / σ_min`` (inf when singular)."""
        sig2 = sym_eigvals(self.gram)
        return math.sqrt(sig2[-1] / sig2[0]) if sig2[0] > 1e-24 else math.inf


def adaptive_damping(sigma_min: float, sigma_eps: float, lambda_max: float) -> float:
    """``λ = λ_max sqrt(1 − (σ_min/ε)²)`` below ``ε``, else 0 (see the module docstring)."""
    if sigma_min >= sigma_eps:
        return 0.0
    return lambda_max * float(np.sqrt(1.0 - (sigma_min / sigma_eps) ** 2))


@cache
def _eye(n: int, scale: float = 1.0) -> np.ndarray:
    """``scale`` times the n × n identity (read-only, made once)."""
    eye = scale * np.eye(n)
    eye.flags.writeable = False
    return eye


@cache
def _none_saturated(n: int) -> np.ndarray:
    """``IKInfo.saturated`` when no joint is held (read-only, made once)."""
    none = np.zeros(n, bool)
    none.flags.writeable = False
    return none


def _dls(jac: np.ndarray, twist: np.ndarray, x: np.ndarray | None, sigma_eps: float,
         lambda_max: float) -> tuple[np.ndarray, float, np.ndarray]:
    """``J⁺_λ V + (I − J⁺_λ J) x`` (``x`` None: no null-space term), then λ and ``G``.

    With ``G = JᵀJ`` (n ≤ 6 columns) the DLS inverse is ``J⁺_λ = (G + λ²I)⁻¹ Jᵀ``, with
    ``G = JJᵀ`` (n > 6) it is ``Jᵀ (G + λ²I)⁻¹``; one Cholesky solve with the two right-hand
    sides ``[V, J x]`` gives both terms. The eigenvalues of ``G`` are the ``σ_i²``; they
    are computed only when ``σ_min ≤ ε`` is possible: ``σ_min > ε`` exactly when
    ``G − ε²I`` is positive definite, which a Cholesky factorisation tells at a sixth of
    the cost. A rank-deficient ``J`` with no damping (``λ_max = 0``) falls back to the SVD
    pseudo-inverse (singular values below 1e-12 dropped).
    """
    wide = jac.shape[1] > jac.shape[0]
    jac_t = jac.T
    g = jac.dot(jac_t) if wide else jac_t.dot(jac)
    eye = _eye(g.shape[0])
    if lambda_max > 0.0 and is_positive_definite(g - _eye(g.shape[0], sigma_eps * sigma_eps)):
        lam, solvable = 0.0, True  # σ_min > ε: no damping
    else:
        smin = math.sqrt(max(float(sym_eigvals(g)[0]), 0.0))
        lam = adaptive_damping(smin, sigma_eps, lambda_max)
        solvable = smin > 1e-12 or lam > 0.0
    # undamped with full column rank, J⁺J = I: the null-space term vanishes
    null_space = x is not None and (lam > 0.0 or wide)
    rhs = np.array((twist, jac.dot(x))).T if null_space and x is not None else twist
    if not wide:
        rhs = jac_t.dot(rhs)
    z = spd_solve(g + (lam * lam) * eye if lam > 0.0 else g, rhs) if solvable else None
    if z is None:  # rank-deficient and undamped: the null space is not empty after all
        pinv = np.linalg.pinv(jac, rcond=1e-12)
        qd = pinv @ twist
        if x is not None:
            qd = qd + x - pinv @ (jac @ x)
        return qd, lam, g
    if not null_space:
        return (jac.T.dot(z) if wide else z), lam, g
    step = z[:, 0] - z[:, 1]
    return x + (jac.T.dot(step) if wide else step), lam, g


def ik_step(jac: np.ndarray, twist: np.ndarray, q: np.ndarray, dt: float,
            params: IKParams) -> tuple[np.ndarray, IKInfo]:
    """Joint velocities realising a TCP twist for one step of ``dt`` seconds.

    Args:
        jac: TCP Jacobian (6, n), rows ``[ω, v]`` in ``B``.
        twist: desired TCP twist ``[ω, v]`` in ``B`` (rad/s, m/s), (6,).
        q: current joint positions (rad), (n,).
        dt: step length (s), > 0.
        params: limits and gains.

    Returns:
        ``q̇`` (rad/s), (n,), with ``|q̇_i| ≤ q̇max_i`` and ``q + q̇ dt`` inside the limits
        shrunk by ``margin`` (or not moving further out where ``q`` already is), and the
        step's diagnostics.

    Raises:
        ValueError: non-finite input or a non-positive ``dt``.
    """
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"ik_step: dt must be a positive number of seconds, got {dt!r}")
    # one sum: finite exactly when every entry is (an overflow to inf counts as not)
    q_list = q.tolist()
    if not math.isfinite(sum(twist.tolist()) + sum(q_list) + sum(jac.ravel().tolist())):
        raise ValueError("ik_step: twist, q and the Jacobian must be finite")
    n = q.shape[0]
    x = (params.posture_gain * (params.posture - q)
         if params.posture is not None and params.posture_gain > 0 else None)
    qd, lam, gram = _dls(jac, twist, x, params.sigma_eps, params.lambda_max)
    # joint speed limits: one scale keeps the TCP direction; and whether every joint stays
    # inside its margins (plain loops over the few joints: cheaper than NumPy)
    bounds = params._bounds
    qd_list = qd.tolist()
    ratio, inside = 0.0, True
    for qi, v, (lo, hi, inv) in zip(q_list, qd_list, bounds, strict=True):  # joint count
        r = abs(v) * inv
        if r > ratio:
            ratio = r
        if not lo <= qi + v * dt <= hi:
            inside = False
    scale = 1.0
    if ratio > 1.0:  # slower: inside again unless a joint starts in its margin band
        scale = 1.0 / ratio
        qd = qd * scale
        inside = all(lo <= qi + v * dt <= hi
                     for qi, v, (lo, hi, _) in zip(q_list, qd.tolist(), bounds, strict=True))
    if inside:
        return qd, IKInfo(gram, lam, scale, _none_saturated(n))
    saturated = np.zeros(n, bool)
    m = params.margin
    # position margins: per-joint velocity bounds for this step (never pushing a joint out)
    lo = np.minimum(np.maximum(-params.qd_max, (params.q_min + m - q) / dt), 0.0)
    hi = np.maximum(np.minimum(params.qd_max, (params.q_max - m - q) / dt), 0.0)
    for _ in range(n):
        bad = (qd < lo - 1e-12) | (qd > hi + 1e-12)
        if not bad.any():
            break
        saturated |= bad
        fixed = np.clip(qd, lo, hi) * saturated
        free = ~saturated
        if not free.any():
            qd = fixed
            break
        rest = twist - jac[:, saturated] @ fixed[saturated]
        qd_free = _dls(jac[:, free], rest, None, params.sigma_eps, params.lambda_max)[0]
        r = float(np.max(np.abs(qd_free) / params.qd_max[free]))
        if r > 1.0:
            qd_free = qd_free / r
        qd = fixed.copy()
        qd[free] = qd_free
    qd = np.clip(qd, lo, hi)
    return qd, IKInfo(gram, lam, scale, saturated)


def pose_error(current: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The twist ``[ω, v]`` (in ``B``) that moves ``current`` to ``target`` in one second.

    ``ω = log(R_t R_cᵀ)`` (axis-angle, rad), ``v = p_t − p_c`` (m); both poses are (4, 4)
    transforms in ``B``.
    """
    w = log_so3(target[:3, :3] @ current[:3, :3].T)
    return np.concatenate([w, target[:3, 3] - current[:3, 3]])


class ArmKinematics:
    """FK and the TCP Jacobian of an arm from a Pinocchio model (no state kept but buffers).

    Args:
        model: a ``pinocchio.Model`` holding exactly the arm's joints.
        tcp_frame: the Pinocchio frame of the TCP (an MJCF site comes in as a frame).
    """

    def __init__(self, model: Any, tcp_frame: str) -> None:
        import pinocchio as pin

        self._pin = pin
        self.model = model
        self.data = model.createData()
        if not model.existFrame(tcp_frame):
            raise ValueError(f"Pinocchio model has no frame {tcp_frame!r}")
        self.frame_id = model.getFrameId(tcp_frame)
        self.nq = model.nq
        self.q_min = np.array(model.lowerPositionLimit, dtype=float)
        self.q_max = np.array(model.upperPositionLimit, dtype=float)

    @classmethod
    def from_mjcf(cls, path: str | Path, joints: Sequence[str], tcp_frame: str) -> ArmKinematics:
        """Build from an MJCF file, keeping only ``joints`` (others locked at 0).

        ``pinocchio.buildModelFromMJCF`` reads the same file MuJoCo simulates; free
        bodies (task objects) are not part of the kinematic tree.
        """
        pin = require("pinocchio", "teleop-console[mujoco]")
        full = pin.buildModelFromMJCF(str(path))
        missing = [j for j in joints if not full.existJointName(j)]
        if missing:
            raise ValueError(f"{path}: no joints {missing} in the Pinocchio model")
        lock = [full.getJointId(full.names[i]) for i in range(1, full.njoints)
                if full.names[i] not in joints]
        model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full
        order = [model.names[i] for i in range(1, model.njoints)]
        if order != list(joints):
            raise ValueError(f"{path}: joint order {order} differs from {list(joints)}")
        return cls(model, tcp_frame)

    def fk_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """TCP pose (4, 4) in ``B`` and the TCP Jacobian (6, n), rows ``[ω, v]`` in ``B``.

        The Jacobian is Pinocchio's ``LOCAL_WORLD_ALIGNED`` frame Jacobian (TCP point
        velocity, base axes) reordered by ``from_pinocchio``.
        """
        pin = self._pin
        jac = pin.computeFrameJacobian(self.model, self.data, q, self.frame_id,
                                       pin.LOCAL_WORLD_ALIGNED)
        pin.updateFramePlacement(self.model, self.data, self.frame_id)
        return self.data.oMf[self.frame_id].homogeneous, from_pinocchio(jac)

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """The TCP Jacobian (6, n), rows ``[ω, v]`` in ``B`` (as ``fk_jacobian``, no pose)."""
        pin = self._pin
        return from_pinocchio(pin.computeFrameJacobian(self.model, self.data, q, self.frame_id,
                                                       pin.LOCAL_WORLD_ALIGNED))

    def fk(self, q: np.ndarray) -> np.ndarray:
        """TCP pose (4, 4) in ``B``."""
        pin = self._pin
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.frame_id].homogeneous.copy()
