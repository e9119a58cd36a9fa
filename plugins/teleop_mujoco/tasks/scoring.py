"""Scoring shared by the paper tasks: force statistics, first motion, the trial clock.

The force threshold of ``time_over_threshold_s`` is handed in (``f_threshold_n``); a task
built without one (the engine builds every plugin alike) takes the session's gate, the
profile's ``[safety] f_threshold_n``, once at construction.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from console import ForceStats, PluginContext, RobotState, SafetyStatus, Task

DEFAULT_F_THRESHOLD_N = 40.0
"""The safety gate's default (N), for a context without a profile."""


def session_force_threshold(context: PluginContext) -> float:
    """The session's force gate (N): the effective profile's ``[safety] f_threshold_n``."""
    safety = context.profile.get("safety", {}) if context.profile else {}
    return float(safety.get("f_threshold_n", DEFAULT_F_THRESHOLD_N))


class Scored(Task):
    """Force statistics (threshold ``f_threshold_n``, N) and first motion, for every paper task."""

    def __init__(self, options: Mapping[str, Any] | None = None,
                 context: PluginContext | None = None, *,
                 f_threshold_n: float | None = None) -> None:
        super().__init__(options, context)
        self.f_threshold_n = (session_force_threshold(self.context) if f_threshold_n is None
                              else float(f_threshold_n))

    def _reset_common(self) -> None:
        self.forces = ForceStats(self.f_threshold_n)
        self._t0: int | None = None
        self._p0: np.ndarray | None = None
        self.t_first_motion: int | None = None
        self._last_t: int | None = None
        self.phase = "approach"
        self.done = False
        self.success: bool | None = None

    def _common(self, state: RobotState, safety: SafetyStatus) -> float:
        """Update force stats and first motion; return this tick's dt (s)."""
        dt = 0.0 if self._last_t is None else max(0.0, (state.t_ns - self._last_t) * 1e-9)
        self._last_t = state.t_ns
        self.forces.update(state.force, safety, dt)
        p = state.position
        if self._p0 is None:
            self._t0, self._p0 = state.t_ns, p.copy()
        elif self.t_first_motion is None and math.dist(p.tolist(), self._p0.tolist()) > 1e-3:
            self.t_first_motion = state.t_ns
        return dt
