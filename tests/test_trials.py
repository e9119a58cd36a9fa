"""Trials one after another, as an operator at the console runs them (``t``, ``t``, …).

Each scheme's demo profile runs with its simulated operator in simulated time: the
operator drives before the first trial, every trial starts from its task scene (the task
reset with the trial's seed, the robot homed) and the simulated operator plans each one
afresh, so every trial completes, as the first one of a fresh session does.
"""

from __future__ import annotations

import pytest

from console.engine import Session
from console.profiles import load_profile

LIMIT_S = 60.0
"""A trial that has not ended by then counts as not completed (s of simulated time)."""


def _trial(session: Session, k: int) -> tuple[dict, int]:
    """Start a trial at tick ``k`` and tick it to its end; (result, next tick)."""
    session.start_trial()
    end = k + int(LIMIT_S / session.period_s)
    while not session.task_done and k < end:
        session.tick(k * session.period_ns)
        k += 1
    return session.stop_trial().to_dict(), k


@pytest.mark.parametrize("profile", ["demo-leap", "demo-imu", "demo-mujoco"])
def test_every_trial_of_a_console_session_completes(profile: str) -> None:
    session = Session(load_profile(profile), seed=0)
    session.open()
    try:
        k = 0
        for _ in range(1500):  # 3 s of driving before the first trial
            session.tick(k * session.period_ns)
            k += 1
        results = []
        for _ in range(2):
            result, k = _trial(session, k)
            results.append(result)
            for _ in range(250):  # 0.5 s between the trials, still driving
                session.tick(k * session.period_ns)
                k += 1
    finally:
        session.close()
    for n, r in enumerate(results, 1):
        assert r["success"] is True, f"{profile} trial {n}: {r}"
        assert 5.0 < r["total_time_s"] < LIMIT_S, f"{profile} trial {n}: {r}"
        assert r["force_stops"] == 0, f"{profile} trial {n}: {r}"


def test_the_imu_operator_is_the_same_on_any_engine_clock() -> None:
    """A real-time engine's clock is the monotonic clock, the robot's starts at 0: the
    simulated IMU operator keeps its efference copy in the robot's clock, so a trial on
    an engine clock 45,000 s in gives the result of one on a clock from 0, exactly."""
    results = []
    for offset_ns in (0, 45_000 * 10**9):
        session = Session(load_profile("demo-imu"), seed=0)
        session.open()
        try:
            session.start_trial()
            k = 0
            while not session.task_done and k < int(LIMIT_S / session.period_s):
                session.tick(offset_ns + k * session.period_ns)
                k += 1
            results.append(session.stop_trial().to_dict())
        finally:
            session.close()
    assert results[0]["success"] is True
    assert results[1] == results[0]
