"""The safety governor: every command passes here before it reaches a backend (DESIGN.md §6).

Per tick, in order: validity (INVALID_INPUT), latches (ESTOP, FORCE_STOP, PLUGIN_FAULT,
ROBOT_FAULT: the robot's controller reports a stop, ``RobotState.robot_fault``),
stale input (STALE_INPUT) — all of which make the target zero —, then force gating
(FORCE_GATED), singularity (DECEL_/HALT_SINGULARITY: MoveIt Servo's thresholds and
scaling, with the direction judged by probing the condition number along the command), joint
bounds (JOINT_BOUND), joint speed limits, the workspace box (WORKSPACE_BOUND, braking
distance aware), EEF speed limits; finally the acceleration limit moves the output from
the last output toward the target, so every stop decelerates and, because
``max_speed / max_accel ≤ stop_budget_s`` is enforced by the profile check, reaches zero
within the stop budget. Twists are ``[ω, v]`` at the TCP in ``B`` (rad/s, m/s).

A latch never clears itself; ``recover()`` clears latches and then holds the output at
zero until the incoming command has come to rest (the mapper re-anchors), so recovering
never moves the robot.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from console.interfaces import Option
from console.kinematics.linalg import (
    bind_lapack,
    spd_solve,
    sym_eigvals,
)
from console.types import LATCHING, Limits, RobotState, SafetyStatus, Status


def _option(default: Any, doc: str, **bounds: Any) -> Any:
    """A ``SafetyConfig`` field that is also a ``[safety]`` profile option: its default, its
    one-line doc with the unit, and ``Option``'s bounds (``min``, ``max``, ``choices``)."""
    return field(default=default, metadata={"doc": doc, "bounds": bounds})


@dataclass(frozen=True)
class SafetyConfig:
    """Validated ``[safety]`` settings. Each field is one profile option (``SAFETY_OPTIONS``
    is built from these): adding an option is adding a field here."""

    input_timeout_s: float = _option(0.1, "newest motion sample older than this is stale (s)",
                                     min=0.005, max=5.0)
    stop_budget_s: float = _option(0.2, "a stop reaches zero speed within this (s)",
                                   min=0.01, max=2.0)
    max_linear_speed: float = _option(0.25, "EEF linear speed limit (m/s)", min=0.0, max=2.0)
    max_angular_speed: float = _option(1.0, "EEF angular speed limit (rad/s)",
                                       min=0.0, max=6.0)
    max_linear_accel: float = _option(2.5, "EEF linear acceleration limit (m/s²)",
                                      min=0.01, max=50.0)
    max_angular_accel: float = _option(10.0, "EEF angular acceleration limit (rad/s²)",
                                       min=0.01, max=200.0)
    f_threshold_n: float = _option(40.0, "per-axis force above which the axis is gated (N)",
                                   min=0.0, max=1000.0)
    f_max_n: float = _option(70.0, "force magnitude that latches FORCE_STOP (N)",
                             min=0.0, max=1000.0)
    gating: str = _option("directional", "gated axis: move only away from contact, or freeze",
                          choices=("directional", "freeze"))
    cond_decel: float = _option(17.0, "Jacobian condition number where slowing starts",
                                min=1.0, max=1e6)
    cond_halt: float = _option(30.0, "Jacobian condition number where motion toward it stops",
                               min=1.0, max=1e6)
    joint_margin_rad: float = _option(0.1, "no motion toward a joint limit closer than this "
                                      "(rad)", min=0.0, max=1.0)
    plugin_timeout_s: float = _option(
        0.02, "a plugin call longer than this is a hang (s); headless and in-process engines "
        "allow at least 0.25 s; in a real-time loop, time the machine kept the call from its "
        "CPU is a stall, not a hang", min=0.0005, max=10.0)
    watchdog_s: float = _option(
        0.0, "no tick completed for this long latches PLUGIN_FAULT and holds the backend, "
        "seen from a thread of its own while the call hangs (s); 0 = 2 periods + "
        "plugin_timeout_s; headless and in-process engines allow at least 0.25 s",
        min=0.0, max=10.0)
    implausible_factor: float = _option(
        10.0, "a mapper command faster than this many times max_linear_speed or "
        "max_angular_speed is garbage: PLUGIN_FAULT (1)", min=1.0, max=1000.0)
    valid_resume_s: float = _option(
        0.2, "after INVALID_INPUT a source must send valid samples this long before it drives "
        "again, re-anchored (s)", min=0.0, max=5.0)

    @classmethod
    def from_options(cls, opts: dict) -> SafetyConfig:
        """Build from a validated options dict (unknown keys ignored)."""
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in opts.items() if k in names})


SAFETY_OPTIONS = tuple(Option(f.name, str(f.type), f.default, f.metadata["doc"],
                              **f.metadata["bounds"]) for f in fields(SafetyConfig))
"""What the ``[safety]`` profile section accepts (``SafetyConfig``'s fields; the field's
annotation is the option's type: ``float``, ``int``, ``bool`` or ``str``)."""


def contradictions(opts: dict) -> list[tuple[str, str]]:
    """Cross-field problems of a ``[safety]`` dict: (key, message) pairs."""
    c = {o.name: o.default for o in SAFETY_OPTIONS} | opts
    out = []
    if c["f_threshold_n"] >= c["f_max_n"]:
        out.append(("f_threshold_n", f"f_threshold_n ({c['f_threshold_n']}) must be below "
                    f"f_max_n ({c['f_max_n']})"))
    if c["cond_decel"] >= c["cond_halt"]:
        out.append(("cond_decel", f"cond_decel ({c['cond_decel']}) must be below cond_halt "
                    f"({c['cond_halt']})"))
    for kind in ("linear", "angular"):
        speed, accel = c[f"max_{kind}_speed"], c[f"max_{kind}_accel"]
        if speed / accel > c["stop_budget_s"] + 1e-12:
            out.append((f"max_{kind}_accel", f"max_{kind}_speed / max_{kind}_accel = "
                        f"{speed / accel:.3g} s exceeds stop_budget_s ({c['stop_budget_s']})"))
    return out


_MESSAGES = {
    Status.OK: "",
    Status.WORKSPACE_BOUND: "EEF at the workspace boundary",
    Status.JOINT_BOUND: "joint near its limit",
    Status.DECEL_SINGULARITY: "slowing near a singularity",
    Status.HALT_SINGULARITY: "halted toward a singularity",
    Status.FORCE_GATED: "contact force over the gate: axis only moves away",
    Status.STALE_INPUT: "input stale: decelerating to stop",
    Status.INVALID_INPUT: "invalid input: stopping",
    Status.FORCE_STOP: "contact force over the maximum: stopped (recover to clear)",
    Status.ESTOP: "emergency stop (recover to clear)",
    Status.PLUGIN_FAULT: "plugin fault: stopped (recover to clear)",
    Status.ROBOT_FAULT: "the robot's controller stopped it (clear it there, then recover)",
}


_STOPPING = LATCHING | {Status.INVALID_INPUT, Status.STALE_INPUT}
"""Codes that make the target zero."""
_DAMP6 = 1e-6 * np.eye(6)
"""Damping of the J⁺ used to read joint velocities off a twist (J is 6 × n)."""


def _norm(x: np.ndarray) -> float:
    return math.sqrt(float(x @ x))


def _clip3(x: list[float], i: int, limit: float) -> None:
    """Scale ``x[i:i+3]`` in place so its norm is at most ``limit``."""
    a, b, c = x[i], x[i + 1], x[i + 2]
    n = math.sqrt(a * a + b * b + c * c)
    if n > limit:
        k = limit / n
        x[i], x[i + 1], x[i + 2] = a * k, b * k, c * k


def _sq3(x: list[float], i: int) -> float:
    """Squared norm of ``x[i:i+3]``."""
    return x[i] * x[i] + x[i + 1] * x[i + 1] + x[i + 2] * x[i + 2]


def _toward3(p: list[float], t: list[float], i: int, limit: float) -> tuple[float, ...]:
    """``p[i:i+3]`` moved toward ``t[i:i+3]`` by a step of norm at most ``limit``."""
    a, b, c = t[i] - p[i], t[i + 1] - p[i + 1], t[i + 2] - p[i + 2]
    n = math.sqrt(a * a + b * b + c * c)
    if n > limit:
        k = limit / n
        a, b, c = a * k, b * k, c * k
    return p[i] + a, p[i + 1] + b, p[i + 2] + c


def _cond(sig2: np.ndarray) -> float:
    """Condition number σ_max / σ_min of a Jacobian J from the eigenvalues ``σ_i²`` of
    ``J Jᵀ`` (ascending)."""
    return math.sqrt(sig2[-1] / sig2[0]) if sig2[0] > 1e-24 else math.inf


class Governor:
    """Limits commands; keeps latches and the previous output (for the acceleration limit).

    Args:
        config: the ``[safety]`` settings.
        limits: the backend's joint and workspace limits.
        jacobian_at: the backend's TCP Jacobian at a joint configuration (for the
            singularity direction test), or None for backends without an arm.
        period_s: the nominal tick period (s): a ``dt`` longer than it (a late tick) lets
            the output fall faster toward a stop, never rise faster (None: no cap).
    """

    def __init__(self, config: SafetyConfig, limits: Limits,
                 jacobian_at: Callable[[np.ndarray], np.ndarray | None] | None = None, *,
                 period_s: float | None = None) -> None:
        bind_lapack()
        self.config = config
        self.limits = limits
        self.jacobian_at = jacobian_at
        margin = config.joint_margin_rad
        with np.errstate(divide="ignore"):
            inv_qd = 1.0 / limits.qd_max
        # per joint (lower bound, upper bound, 1 / speed limit) as floats (a handful of
        # joints: plain Python is cheaper than NumPy in the tick)
        self._joint_bounds = tuple(zip((limits.q_min + margin).tolist(),
                                       (limits.q_max - margin).tolist(), inv_qd.tolist(),
                                       strict=True))
        self._inv_qd_max = max(inv_qd.tolist(), default=0.0)  # 1 / the slowest joint's limit
        self._box = None if limits.workspace_min.size != 3 else tuple(
            zip(limits.workspace_min.tolist(), limits.workspace_max.tolist(), strict=True))
        self.latched: set[Status] = set()
        self._latched_frozen: frozenset[Status] = frozenset()  # the same, for the status
        self.reasons: dict[Status, str] = {}
        self.previous = [0.0] * 6
        self._period_s = math.inf if period_s is None else float(period_s)
        self._held = False  # the backend was held (``hold``): the ramp restarts from zero
        self._hold_after_recover = False
        self._anchor: tuple[np.ndarray, float, float] | None = None  # J₀, σ_min₀, σ_max₀

    def latch(self, code: Status, reason: str = "") -> None:
        """Latch a stop (ESTOP, FORCE_STOP, PLUGIN_FAULT or ROBOT_FAULT)."""
        assert code in LATCHING, code
        self.latched.add(code)
        self._latched_frozen = frozenset(self.latched)
        self.reasons.setdefault(code, reason or _MESSAGES[code])

    def hold(self, code: Status, reason: str) -> None:
        """Latch ``code`` with the output already at zero: the backend has been commanded
        to hold (``RobotBackend.hold``), so no later tick ramps it up again. Safe to call
        from another thread than the loop's (the watchdog's)."""
        self._held = True
        self.latch(code, reason)

    def recover(self) -> None:
        """Operator recover: clear latches; hold still until the command comes to rest."""
        self._held = False
        self.latched.clear()
        self._latched_frozen = frozenset()
        self.reasons.clear()
        self._hold_after_recover = True

    def reset_motion(self) -> None:
        """Forget the previous output (after homing the robot)."""
        self.previous = [0.0] * 6

    def govern(self, twist: np.ndarray, state: RobotState, dt: float, *,
               input_age_s: float = 0.0,
               input_problem: str = "") -> tuple[np.ndarray, SafetyStatus]:
        """The governed twist for this tick and the status.

        Args:
            twist: the mapper's command ``[ω, v]`` at the TCP in ``B``.
            state: the robot state the command applies to.
            dt: the time since the previous tick (s): the acceleration limits hold per
                unit of time, so a late tick slows a stop's output further, never less.
            input_age_s: age of the newest motion sample (s).
            input_problem: non-empty when an input sample was invalid (why).
        """
        c = self.config
        active: set[Status] = set()
        message = ""
        twist = np.asarray(twist, dtype=float)
        tw = twist.tolist() if twist.shape == (6,) else None
        good_dt = math.isfinite(dt) and dt > 0
        if not good_dt:
            dt = 1e-3  # used only to shape the stop below; the command is rejected
        # sums of floats: finite exactly when every entry is (an overflow counts as not)
        if not good_dt or tw is None or not math.isfinite(sum(tw)) or input_problem:
            active.add(Status.INVALID_INPUT)
            message = input_problem or ("dt must be > 0" if not good_dt else
                                        "command twist is not 6 finite numbers")
        force = np.asarray(state.force, dtype=float).tolist()
        jac = state.jacobian
        if state.robot_fault:
            self.latch(Status.ROBOT_FAULT, state.robot_fault)
        if state.fault:
            self.latch(Status.PLUGIN_FAULT, f"backend fault: {state.fault}")
        elif not math.isfinite(sum(state.eef.ravel().tolist()) + sum(force) + (
                0.0 if jac is None else sum(jac.ravel().tolist()))):
            self.latch(Status.PLUGIN_FAULT, "backend returned a non-finite state")
        f_norm = math.hypot(*force)
        if c.f_max_n <= f_norm < math.inf:  # a non-finite force latched PLUGIN_FAULT above
            self.latch(Status.FORCE_STOP, f"|F| = {f_norm:.1f} N ≥ {c.f_max_n} N")
        if not math.isfinite(input_age_s) or input_age_s > c.input_timeout_s:
            active.add(Status.STALE_INPUT)
        active |= self.latched
        stop = not active.isdisjoint(_STOPPING)
        if not stop and self._hold_after_recover:
            if _norm(twist) < 1e-9:
                self._hold_after_recover = False
            else:
                stop = True
        target = [0.0] * 6 if stop or tw is None else self._shape(tw, state, force, active)
        out = self._accelerate(target, dt)
        code = max(active, default=Status.OK)
        if code in self.latched:
            message = self.reasons.get(code, _MESSAGES[code])
        elif not message:
            message = _MESSAGES[code]
        return out, SafetyStatus(code, frozenset(active), self._latched_frozen, message)

    def _shape(self, tw: list[float], state: RobotState, force: list[float],
               active: set[Status]) -> list[float]:
        """The target twist (a list ``[ω, v]``, changed in place) after gating, singularity,
        joints, box, speed."""
        c = self.config
        # Force gating (eq. 8-9): the environment pushes with F_i; moving into it is v_i F_i < 0.
        thr = c.f_threshold_n
        if max(abs(force[0]), abs(force[1]), abs(force[2])) >= thr:
            freeze = c.gating == "freeze"
            for i, f in enumerate(force):
                if abs(f) >= thr and (freeze or tw[3 + i] * f < 0):
                    tw[3 + i] = 0.0
            active.add(Status.FORCE_GATED)
        jac = state.jacobian
        if jac is not None and jac.size:
            sig_min, cond = self._conditioning(jac)
            if cond > c.cond_decel:  # exact here: only bounds that clear cond_decel return
                tw = self._singularity(tw, jac, cond, state.q, active)
            tw = self._joints(tw, jac, sig_min, state.q, active)
        tw = self._workspace(tw, state.eef[:3, 3].tolist(), active)
        _clip3(tw, 0, c.max_angular_speed)
        _clip3(tw, 3, c.max_linear_speed)
        return tw

    def _conditioning(self, jac: np.ndarray) -> tuple[float, float]:
        """A lower bound of ``σ_min(J)`` and an upper bound of ``cond(J)``, both exact
        unless the bound of the condition number is within ``cond_decel``.

        Weyl: every singular value moves by at most ``‖J − J₀‖₂ ≤ ‖J − J₀‖_F`` from its
        value at an earlier ``J₀`` whose singular values are known (the anchor), so
        ``σ_min ≥ σ_min₀ − d`` and ``σ_max ≤ σ_max₀ + d``. While that bounds the condition
        number below ``cond_decel`` no eigenvalues are needed (the arm moves ``J`` little
        per tick); otherwise they are computed and ``J`` becomes the anchor.
        """
        anchor = self._anchor
        if anchor is not None and anchor[0].shape == jac.shape:
            diff = (jac - anchor[0]).ravel()
            d = math.sqrt(float(diff.dot(diff))) + 1e-9  # the margin covers rounding
            lo, hi = anchor[1] - d, anchor[2] + d
            if lo > 0.0 and hi <= self.config.cond_decel * lo:
                return lo, hi / lo
        sig2 = sym_eigvals(jac.dot(jac.T))  # σ_i² of J (6 × n), ascending
        lo, hi = math.sqrt(max(float(sig2[0]), 0.0)), math.sqrt(max(float(sig2[-1]), 0.0))
        self._anchor = (jac.copy(), lo, hi)
        return lo, _cond(sig2)

    def _singularity(self, tw: list[float], jac: np.ndarray, cond: float, q: np.ndarray,
                     active: set[Status]) -> list[float]:
        c = self.config
        v = np.array(tw)
        if self.jacobian_at is not None and math.isfinite(cond):
            # Probe the condition number a small step along the commanded motion (MoveIt
            # Servo probes along the vanishing direction; that misses approaches that are
            # orthogonal to it, so we follow the command itself).
            qd = jac.T @ spd_solve(jac.dot(jac.T) + _DAMP6, v)
            speed = float(np.abs(qd).max())
            probe = self.jacobian_at(q + qd * (1e-4 / speed)) if speed > 1e-12 else None
            moving_toward = probe is not None and _cond(sym_eigvals(probe @ probe.T)) > cond
        else:  # no way to probe: any motion along the vanishing direction counts as toward
            vanishing = np.linalg.svd(jac)[0][:, -1]
            moving_toward = abs(float(v @ vanishing)) > 1e-12
        if not moving_toward:
            return tw
        if cond >= c.cond_halt:
            active.add(Status.HALT_SINGULARITY)
            return [0.0] * 6
        active.add(Status.DECEL_SINGULARITY)
        k = 1.0 - (cond - c.cond_decel) / (c.cond_halt - c.cond_decel)
        return [x * k for x in tw]

    def _joints(self, tw: list[float], jac: np.ndarray, sig_min: float, q: np.ndarray,
                active: set[Status]) -> list[float]:
        """No joint velocity toward a limit within the margin; joint speeds within limits.

        ``sig_min`` is ``σ_min`` of J or a lower bound of it."""
        bounds = self._joint_bounds
        if len(bounds) != q.size:
            return tw
        q_list = q.tolist()
        # |q̇_i| ≤ ‖q̇‖ ≤ ‖V‖ / σ_min (the damped J⁺ below maps no further), so with every
        # joint outside its margin band and that bound within the slowest joint's limit,
        # neither check can act: skip the solve (exact, not an approximation)
        if sig_min > 1e-12:
            for qi, (lo, hi, _) in zip(q_list, bounds, strict=True):
                if not lo < qi < hi:
                    break
            else:
                a, b, c, d, e, f = tw
                speed = math.sqrt(a * a + b * b + c * c + d * d + e * e + f * f) / sig_min
                if speed * self._inv_qd_max <= 1.0:
                    return tw
        qd = (jac.T @ spd_solve(jac.dot(jac.T) + _DAMP6, np.array(tw))).tolist()
        blocked = False
        over = 0.0
        for i, (qi, (lo, hi, inv)) in enumerate(zip(q_list, bounds, strict=True)):
            v = qd[i]
            if (v < 0.0 and qi <= lo) or (v > 0.0 and qi >= hi):
                qd[i] = 0.0
                blocked = True
            elif v != 0.0:
                over = max(over, abs(v) * inv)
        if blocked:
            active.add(Status.JOINT_BOUND)
        if over > 1.0:
            qd = [v / over for v in qd]
        elif not blocked:
            return tw
        return (jac @ np.array(qd)).tolist()

    def _workspace(self, tw: list[float], p: list[float], active: set[Status]) -> list[float]:
        if self._box is None:
            return tw
        two_a = 2.0 * self.config.max_linear_accel
        clamped = False
        # Speed allowed toward each face: the braking distance must fit in what is left.
        for i, (lo, hi) in enumerate(self._box):
            v = tw[3 + i]
            if v > 0.0:
                room = math.sqrt(two_a * max(hi - p[i], 0.0))
                if v > room:
                    tw[3 + i] = room
                    clamped = True
            elif v < 0.0:
                room = math.sqrt(two_a * max(p[i] - lo, 0.0))
                if -v > room:
                    tw[3 + i] = -room
                    clamped = True
        if clamped:
            active.add(Status.WORKSPACE_BOUND)
        return tw

    def _accelerate(self, target: list[float], dt: float) -> np.ndarray:
        """Move from the previous output toward ``target`` within the acceleration limits
        over ``dt``; from zero once the backend was held. A ``dt`` past the period (a late
        tick) counts in full where the speed falls, only up to the period where it rises."""
        c = self.config
        prev = [0.0] * 6 if self._held else self.previous
        up = min(dt, self._period_s)
        ang = dt if _sq3(target, 0) <= _sq3(prev, 0) else up
        lin = dt if _sq3(target, 3) <= _sq3(prev, 3) else up
        self.previous = out = [*_toward3(prev, target, 0, c.max_angular_accel * ang),
                               *_toward3(prev, target, 3, c.max_linear_accel * lin)]
        return np.array(out)
