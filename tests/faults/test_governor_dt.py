"""The governor under random tick lengths (0.1-50 periods): speed and acceleration limits
per unit of time, and the stop within its budget in time after a latch; ``hold`` stops at
once and for good."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from console.safety import Governor, SafetyConfig
from console.testing import dummy_state
from console.types import Limits, Status

PERIOD = 0.002
CFG = SafetyConfig()
STATE = dataclasses.replace(dummy_state(), jacobian=None)  # a point: no joints, no box
NO_LIMITS = Limits(np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0))
EPS = 1e-9

dts = st.lists(st.floats(0.1, 50.0), min_size=5, max_size=120).map(
    lambda ks: [k * PERIOD for k in ks])
twists = st.lists(st.floats(-3.0, 3.0), min_size=6, max_size=6).map(np.array)


def _norms(x: np.ndarray) -> tuple[float, float]:
    return float(np.linalg.norm(x[:3])), float(np.linalg.norm(x[3:]))


@settings(max_examples=300, deadline=None)
@given(dts=dts, targets=st.lists(twists, min_size=1, max_size=8), latch_at=st.integers(0, 119))
def test_limits_hold_per_unit_of_time_and_a_latch_stops_within_the_budget(dts, targets,
                                                                         latch_at):
    gov = Governor(CFG, NO_LIMITS, period_s=PERIOD)
    prev = np.zeros(6)
    stopping_from: tuple[float, float] | None = None  # (|ω|, |v|) when the latch came
    since = 0.0  # time since the last output before the latch (s)
    for k, dt in enumerate(dts):
        if k == latch_at:
            gov.latch(Status.PLUGIN_FAULT, "test")
            stopping_from = _norms(prev)
        out, status = gov.govern(targets[k % len(targets)], STATE, dt)
        w, v = _norms(out)
        dw, dv = _norms(out - prev)
        assert w <= CFG.max_angular_speed + EPS and v <= CFG.max_linear_speed + EPS
        assert dw <= CFG.max_angular_accel * dt + EPS, (k, dt, dw)
        assert dv <= CFG.max_linear_accel * dt + EPS, (k, dt, dv)
        if stopping_from is not None:
            since += dt
            w0, v0 = stopping_from
            assert w <= max(w0 - CFG.max_angular_accel * since, 0.0) + EPS
            assert v <= max(v0 - CFG.max_linear_accel * since, 0.0) + EPS
            if since >= CFG.stop_budget_s:
                assert not np.any(out), (since, out)
            assert Status.PLUGIN_FAULT in status.latched
        prev = out


@settings(max_examples=100, deadline=None)
@given(dts=dts, target=twists, hold_at=st.integers(1, 4))
def test_after_hold_the_output_is_zero_at_once_and_stays_zero(dts, target, hold_at):
    gov = Governor(CFG, NO_LIMITS, period_s=PERIOD)
    for k, dt in enumerate(dts):
        if k == hold_at:
            gov.hold(Status.PLUGIN_FAULT, "watchdog")
        out, _ = gov.govern(target, STATE, dt)
        if k >= hold_at:
            assert not np.any(out), (k, out)


def test_a_late_tick_decelerates_further_and_never_speeds_up_more_than_a_period_allows():
    """Moving at the limit, one 50-period tick: stopping falls by a·dt (to zero); speeding
    up from rest gains at most a·period."""
    gov = Governor(CFG, NO_LIMITS, period_s=PERIOD)
    go = np.array([0, 0, 0, 1.0, 0, 0])
    for _ in range(200):
        out, _ = gov.govern(go, STATE, PERIOD)
    assert math.isclose(out[3], CFG.max_linear_speed)
    gov.latch(Status.ESTOP, "test")
    out, _ = gov.govern(go, STATE, 50 * PERIOD)
    assert out[3] == 0.0  # 2.5 m/s² × 0.1 s ≥ 0.25 m/s: stopped in the one late tick
    gov.recover()
    gov.govern(np.zeros(6), STATE, PERIOD)  # at rest: recover's hold releases
    out, _ = gov.govern(go, STATE, 50 * PERIOD)
    assert math.isclose(out[3], CFG.max_linear_accel * PERIOD)
