"""The paper tasks' force threshold is handed in (``f_threshold_n``); without one it is the
session's gate (the profile's ``[safety] f_threshold_n``)."""

from __future__ import annotations

import numpy as np
import pytest
from teleop_mujoco.tasks import CircleTask, HeadingTask, PegInHoleTask, PickPlaceTask

from console import PluginContext, RobotState, SafetyStatus


def _state(t_ns: int, fx: float) -> RobotState:
    eef = np.eye(4)
    eef[:3, 3] = [0.45, 0.0, 0.25]
    return RobotState(t_ns, np.zeros(6), np.zeros(6), eef, np.zeros(6), None,
                      np.array([fx, 0.0, 0.0]), np.zeros(3), 0.085)


def _over_s(task, fx: float) -> float:
    task.reset(np.random.default_rng(0))
    for k in range(11):  # 10 ticks of 2 ms after the first
        task.update(_state(k * 2_000_000, fx), SafetyStatus(), ())
    return task.result().time_over_threshold_s


@pytest.mark.parametrize("cls", [PickPlaceTask, PegInHoleTask, CircleTask, HeadingTask])
def test_the_threshold_is_handed_in_or_the_sessions(cls):
    assert _over_s(cls(f_threshold_n=20.0), 25.0) == pytest.approx(0.02)
    assert _over_s(cls(f_threshold_n=30.0), 25.0) == 0.0
    assert _over_s(cls(), 39.0) == 0.0 and _over_s(cls(), 41.0) == pytest.approx(0.02)
    ctx = PluginContext(role="task", profile={"safety": {"f_threshold_n": 25.0}})
    assert cls({}, ctx).f_threshold_n == 25.0
    assert _over_s(cls({}, ctx), 26.0) == pytest.approx(0.02)
