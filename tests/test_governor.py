"""The safety governor: property tests over random streams, and each status code."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from teleop_basic.point import PointBackend

from console.safety import Governor, SafetyConfig
from console.testing import dummy_state
from console.types import LATCHING, Command, Limits, RobotState, Status, TaskSetup

CFG = SafetyConfig()
DT = 0.002
ARM_LIMITS = Limits(np.full(6, -2 * np.pi), np.full(6, 2 * np.pi), np.full(6, np.pi),
                    np.array([-1.0, -1.0, 0.0]), np.array([1.0, 1.0, 1.2]))


def _state(rng: np.random.Generator, *, arm: bool) -> RobotState:
    eef = np.eye(4)
    eef[:3, 3] = rng.uniform([-1.1, -1.1, -0.1], [1.1, 1.1, 1.3])
    jac = None
    q = np.zeros(0)
    if arm:
        q = rng.uniform(-2 * np.pi, 2 * np.pi, 6)
        jac = rng.normal(size=(6, 6))
        if rng.random() < 0.3:  # near-singular
            u, s, vt = np.linalg.svd(jac)
            s[-1] = s[0] / rng.uniform(10, 100)
            jac = u @ np.diag(s) @ vt
    force = rng.normal(0, 30, 3) * (rng.random() < 0.5)
    if rng.random() < 0.05:
        force = np.array([np.nan, 0, 0])
    return RobotState(0, q, np.zeros_like(q), eef, np.zeros(6), jac, force, np.zeros(3), 0.0)


def _command(rng: np.random.Generator) -> np.ndarray:
    pick = rng.random()
    if pick < 0.05:
        return np.array([np.nan, 0, 0, 0, 0, 0])
    if pick < 0.08:
        return np.array([0, 0, 0, np.inf, 0, 0])
    if pick < 0.1:
        return np.zeros(5)
    if pick < 0.2:
        return rng.normal(0, 1e6, 6)
    if pick < 0.3:
        return np.zeros(6)
    return rng.normal(0, 0.5, 6)


@settings(max_examples=10_000, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**63 - 1), arm=st.booleans())
def test_random_streams_never_violate_limits(seed: int, arm: bool) -> None:
    """10,000 streams: finite output, speed and accel limits, latches hold, recover is still."""
    rng = np.random.default_rng(seed)
    gov = Governor(CFG, ARM_LIMITS if arm else Limits(*(np.zeros(0),) * 3, ARM_LIMITS.workspace_min,
                                                      ARM_LIMITS.workspace_max))
    prev = np.zeros(6)
    latched: set[Status] = set()
    since_recover = False  # recovered and no zero command seen yet
    for _ in range(rng.integers(3, 12)):
        r = rng.random()
        if r < 0.03:
            gov.latch(Status.ESTOP)
            latched.add(Status.ESTOP)
        elif r < 0.06:
            gov.recover()
            latched.clear()
            since_recover = True
        dt = DT if rng.random() > 0.05 else float(rng.choice([0.0, -DT, np.nan]))
        age = float(rng.choice([0.0, 0.01, 0.5, np.inf])) if rng.random() < 0.2 else 0.0
        cmd = _command(rng)
        out, status = gov.govern(cmd, _state(rng, arm=arm), dt, input_age_s=age,
                                 input_problem="bad quaternion" if rng.random() < 0.02 else "")
        assert out.shape == (6,) and np.all(np.isfinite(out))
        assert np.linalg.norm(out[3:]) <= CFG.max_linear_speed + 1e-9
        assert np.linalg.norm(out[:3]) <= CFG.max_angular_speed + 1e-9
        step_dt = dt if np.isfinite(dt) and dt > 0 else 1e-3
        assert np.linalg.norm(out[3:] - prev[3:]) <= CFG.max_linear_accel * step_dt + 1e-9
        assert np.linalg.norm(out[:3] - prev[:3]) <= CFG.max_angular_accel * step_dt + 1e-9
        latched |= set(status.latched)
        assert latched <= set(status.latched), "a latch cleared itself"
        assert set(status.latched) <= LATCHING
        if since_recover:
            is_zero_cmd = cmd.shape == (6,) and np.all(np.isfinite(cmd)) and not np.any(cmd)
            if is_zero_cmd:
                since_recover = False
            else:
                assert np.linalg.norm(out) <= np.linalg.norm(prev) + 1e-12, "recover moved"
        prev = out


def test_stale_input_stops_within_budget_1000_trials() -> None:
    """1,000 trials on the point robot: from a random speed, zero within 200 ms of stale."""
    rng = np.random.default_rng(7)
    backend = PointBackend()
    backend.open()
    worst = 0.0
    for _ in range(1000):
        state = backend.home(TaskSetup())
        gov = Governor(CFG, backend.limits())
        v = rng.normal(size=6)
        v[3:] *= rng.uniform(0.05, 0.25) / np.linalg.norm(v[3:])
        v[:3] *= rng.uniform(0.1, 1.0) / np.linalg.norm(v[:3])
        for _ in range(55):  # reach the commanded speed (0.1 s at the accel limits)
            out, _ = gov.govern(v, state, DT)
            backend.send(Command(out))
            backend.step(DT)
            state = backend.state()
        ticks = 0
        while np.linalg.norm(state.eef_twist) > 0:
            out, status = gov.govern(v, state, DT, input_age_s=CFG.input_timeout_s + 0.001)
            assert status.code is Status.STALE_INPUT
            backend.send(Command(out))
            backend.step(DT)
            state = backend.state()
            ticks += 1
            assert ticks * DT <= CFG.stop_budget_s, "stop budget exceeded"
        worst = max(worst, ticks * DT)
    assert worst > 0.02  # the trials really were moving


def _point_state(z: float, fz: float, fx: float = 0.0) -> RobotState:
    s = dummy_state(0)
    eef = s.eef.copy()
    eef[2, 3] = z
    return RobotState(0, s.q, s.qd, eef, np.zeros(6), None, np.array([fx, 0, fz]), np.zeros(3),
                      0.0)


def _settle(gov: Governor, cmd: np.ndarray, state: RobotState, n: int = 200):
    for _ in range(n):
        out, status = gov.govern(cmd, state, DT)
    return out, status


def test_force_gating_directional_and_freeze() -> None:
    lim = Limits(*(np.zeros(0),) * 3, np.array([-2.0] * 3), np.array([2.0] * 3))
    down = np.array([0, 0, 0, 0.05, 0, -0.1])
    gov = Governor(CFG, lim)
    out, status = _settle(gov, down, _point_state(0.3, 45.0))
    assert Status.FORCE_GATED in status.active
    assert out[5] == pytest.approx(0.0) and out[3] == pytest.approx(0.05)  # x still moves
    out, _ = _settle(gov, -down, _point_state(0.3, 45.0))
    assert out[5] == pytest.approx(0.1)  # moving away from the contact is allowed
    frozen = Governor(SafetyConfig(gating="freeze"), lim)
    out, _ = _settle(frozen, -down, _point_state(0.3, 45.0))
    assert out[5] == pytest.approx(0.0)
    out, status = _settle(gov, down, _point_state(0.3, 39.0))
    assert Status.FORCE_GATED not in status.active and out[5] == pytest.approx(-0.1)


def test_force_stop_latches_until_recover_and_recover_holds() -> None:
    lim = Limits(*(np.zeros(0),) * 3, np.array([-2.0] * 3), np.array([2.0] * 3))
    gov = Governor(CFG, lim)
    cmd = np.array([0, 0, 0, 0.1, 0, 0])
    _settle(gov, cmd, _point_state(0.3, 0.0))
    out, status = gov.govern(cmd, _point_state(0.3, 71.0), DT)
    assert status.code is Status.FORCE_STOP and Status.FORCE_STOP in status.latched
    out, status = _settle(gov, cmd, _point_state(0.3, 0.0))  # force gone: still latched
    assert Status.FORCE_STOP in status.latched and np.allclose(out, 0)
    gov.recover()
    out, status = _settle(gov, cmd, _point_state(0.3, 0.0))
    assert not status.latched and np.allclose(out, 0), "recover must not resume motion"
    gov.govern(np.zeros(6), _point_state(0.3, 0.0), DT)  # the mapper re-anchored: at rest
    out, _ = _settle(gov, cmd, _point_state(0.3, 0.0))
    assert out[3] == pytest.approx(0.1)


def test_workspace_brakes_before_the_boundary() -> None:
    backend = PointBackend({"workspace_max": [0.5, 0.5, 0.7]})
    backend.open()
    state = backend.home(TaskSetup())
    gov = Governor(CFG, backend.limits())
    codes = set()
    for _ in range(2000):
        out, status = gov.govern(np.array([0, 0, 0, 0.25, 0, 0]), state, DT)
        codes |= status.active
        backend.send(Command(out))
        backend.step(DT)
        state = backend.state()
    assert Status.WORKSPACE_BOUND in codes
    assert state.position[0] <= 0.5 + 1e-3
    assert state.position[0] > 0.49


def test_singularity_scales_then_halts_toward_it() -> None:
    """A Jacobian whose condition number we set; probing tells which way it grows."""
    base = np.linalg.qr(np.random.default_rng(3).normal(size=(6, 6)))[0]

    def jac(q: np.ndarray) -> np.ndarray:
        s = np.ones(6)
        s[-1] = 1.0 / max(q[5], 1e-3)  # cond = q5: larger q5 is toward the singularity
        return base @ np.diag(s)

    lim = Limits(np.full(6, -100.0), np.full(6, 100.0), np.full(6, 100.0),
                 np.array([-5.0] * 3), np.array([5.0] * 3))
    gov = Governor(SafetyConfig(max_angular_speed=6.0, max_linear_speed=2.0,
                                max_angular_accel=200, max_linear_accel=50), lim, jac)
    toward = base[:, -1]  # J q̇ with q̇5 > 0 (cond rising) moves along +base[:, -1]

    def run(cond: float, direction: np.ndarray):
        q = np.array([0, 0, 0, 0, 0, cond])
        st = RobotState(0, q, np.zeros(6), np.eye(4), np.zeros(6), jac(q), np.zeros(3),
                        np.zeros(3), 0.0)
        return _settle(gov, 0.1 * direction, st, 100)

    out, status = run(10.0, toward)
    assert status.code is Status.OK and np.allclose(out, 0.1 * toward)
    out, status = run(23.5, toward)
    assert Status.DECEL_SINGULARITY in status.active
    assert np.allclose(out, 0.05 * toward, atol=1e-6)
    out, status = run(35.0, toward)
    assert Status.HALT_SINGULARITY in status.active and np.allclose(out, 0)
    out, status = run(35.0, -toward)
    assert status.code is Status.OK and np.allclose(out, -0.1 * toward)


def test_joint_bound_stops_only_the_motion_toward_the_limit() -> None:
    lim = Limits(np.full(6, -1.0), np.full(6, 1.0), np.full(6, np.pi),
                 np.array([-5.0] * 3), np.array([5.0] * 3))
    gov = Governor(CFG, lim)
    q = np.array([0.95, 0, 0, 0, 0, 0])
    st = RobotState(0, q, np.zeros(6), np.eye(4), np.zeros(6), np.eye(6), np.zeros(3),
                    np.zeros(3), 0.0)
    out, status = _settle(gov, np.array([0.5, 0.2, 0, 0, 0, 0]), st)
    assert Status.JOINT_BOUND in status.active
    assert out[0] == pytest.approx(0.0, abs=1e-6) and out[1] == pytest.approx(0.2, rel=1e-4)
    out, status = _settle(gov, np.array([-0.5, 0, 0, 0, 0, 0]), st)
    assert Status.JOINT_BOUND not in status.active and out[0] == pytest.approx(-0.5, rel=1e-4)


def test_invalid_input_decelerates_and_is_reported() -> None:
    gov = Governor(CFG, Limits(*(np.zeros(0),) * 3, np.array([-2.0] * 3), np.array([2.0] * 3)))
    st = _point_state(0.3, 0.0)
    _settle(gov, np.array([0, 0, 0, 0.2, 0, 0]), st)
    out, status = gov.govern(np.array([np.nan] * 6), st, DT)
    assert status.code is Status.INVALID_INPUT and 0 < out[3] < 0.2
    out, status = _settle(gov, np.zeros(6), st, 10)
    out, status = gov.govern(np.zeros(6), st, DT, input_problem="imu: quaternion norm 1.2")
    assert status.code is Status.INVALID_INPUT and "quaternion" in status.message


def test_a_non_finite_jacobian_is_a_backend_fault() -> None:
    gov = Governor(CFG, ARM_LIMITS)
    jac = np.eye(6)
    jac[2, 4] = np.nan
    st = RobotState(0, np.zeros(6), np.zeros(6), np.eye(4), np.zeros(6), jac, np.zeros(3),
                    np.zeros(3), 0.0)
    out, status = gov.govern(np.array([0, 0, 0, 0.1, 0, 0]), st, DT)
    assert status.code is Status.PLUGIN_FAULT and "non-finite" in status.message
    assert np.all(out == 0.0)


def test_shortcuts_change_nothing() -> None:
    """The governor's two shortcuts — bounding the condition number from an earlier
    Jacobian's singular values (Weyl) in place of the eigenvalues, and skipping the joint
    solve when ‖V‖ / σ_min is within every joint's limit — give exactly the output and
    status of the full computation, over 300 random walks of 12 arm states each
    (well-conditioned, near-singular, drifting past the slowing threshold, joints near
    their limits) and commands."""
    rng = np.random.default_rng(17)
    limits = Limits(np.full(6, -2.0), np.full(6, 2.0), np.full(6, np.pi),
                    np.array([-1.0, -1.0, 0.0]), np.array([1.0, 1.0, 1.2]))
    fast, full = Governor(CFG, limits), Governor(CFG, limits)
    full._inv_qd_max = np.inf  # the skip never applies
    bounded = 0
    for _ in range(300):
        u, _ = np.linalg.qr(rng.normal(size=(6, 6)))
        v, _ = np.linalg.qr(rng.normal(size=(6, 6)))
        sig = rng.uniform(0.3, 1.5, 6)
        if rng.random() < 0.4:  # conditioned anywhere up to past the halt threshold
            sig[-1] = sig.max() / rng.uniform(1.0, 40.0)
        jac = u @ np.diag(sig) @ v.T
        step = rng.choice([1e-4, 1e-3, 1e-2])  # how far J moves per tick
        for _ in range(12):
            jac = jac + rng.normal(0.0, step, (6, 6))
            q = rng.uniform(-1.5, 1.5, 6)
            if rng.random() < 0.3:
                q[rng.integers(6)] = rng.choice([-1.95, 1.95])  # inside a margin band
            eef = np.eye(4)
            eef[:3, 3] = rng.uniform([-0.5, -0.5, 0.2], [0.5, 0.5, 1.0])
            state = RobotState(0, q, np.zeros(6), eef, np.zeros(6), jac, np.zeros(3),
                               np.zeros(3), 0.0)
            twist = rng.normal(0, 0.3, 6) * rng.choice([0.1, 1.0, 5.0])
            fast.reset_motion()
            full.reset_motion()
            before = fast._anchor
            out_fast, st_fast = fast.govern(twist, state, DT)
            full._anchor = None  # always the eigenvalues
            out_full, st_full = full.govern(twist, state, DT)
            np.testing.assert_allclose(out_fast, out_full, rtol=1e-12, atol=1e-15)
            assert st_fast == st_full
            bounded += before is not None and fast._anchor is before  # not re-anchored
    assert bounded > 1000  # the bound was used, not just the full path


def test_the_safety_options_are_the_config_fields_with_valid_defaults():
    """One table: every ``SafetyConfig`` field is a ``[safety]`` option of its type, and the
    defaults of both agree and pass the option's own bounds."""
    from dataclasses import fields

    from console.profiles import check_value
    from console.safety import SAFETY_OPTIONS

    assert [o.name for o in SAFETY_OPTIONS] == [f.name for f in fields(SafetyConfig)]
    assert SafetyConfig.from_options({o.name: o.default for o in SAFETY_OPTIONS}) == CFG
    for o in SAFETY_OPTIONS:
        assert o.type in ("float", "int", "bool", "str"), o
        assert type(o.default).__name__ == o.type and o.doc, o
        assert check_value(o, o.default) == "", o
