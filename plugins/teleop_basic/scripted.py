"""The ``scripted`` source: follows waypoints (or the task's goal) with a bounded P-law.

Samples are of kind ``eef``: ``twist`` (6,) ``[ω, v]`` at the TCP in B (rad/s, m/s),
``target`` (3,) the waypoint aimed at (m, B). While the console shows STANDBY (at the
start and after every new trial) the samples carry START.
"""

from __future__ import annotations

import numpy as np

from console import (
    ConsoleError,
    InputSource,
    ModeEvent,
    Option,
    RobotState,
    Sample,
    SampleBounds,
    SourceHealth,
    TaskView,
)


class ScriptedSource(InputSource):
    """Waypoints in B; with none given, it aims at the task view's first target."""

    name = "scripted"
    description = "follow waypoints (or the task's target) with a bounded P-law (test fixture)"
    kind = "eef"
    bounds = SampleBounds(ranges={"twist": (-2.0, 2.0), "target": (-5.0, 5.0)},
                          shapes={"twist": (6,), "target": (3,)})
    """The speed cap's and the waypoints' option bounds (m/s, m in B)."""
    options = (
        Option("waypoints", "floats", [], "flat list x1,y1,z1,x2,... in B (m); empty = task "
               "target", min=-5.0, max=5.0),
        Option("speed", "float", 0.1, "speed cap (m/s)", min=0.0, max=2.0),
        Option("gain", "float", 4.0, "P gain on the position error (1/s)", min=0.0, max=100.0),
        Option("tolerance", "float", 0.003, "waypoint reached within this (m)", min=1e-5,
               max=1.0),
        Option("rate_hz", "float", 100.0, "sample rate (Hz)", min=1.0, max=2000.0),
        Option("loop", "bool", False, "start over after the last waypoint"),
    )

    @classmethod
    def validate(cls, options) -> list[str]:
        """``waypoints`` holds whole points: a multiple of 3 numbers."""
        n = len(options["waypoints"])
        return [f"waypoints: {n} numbers is not a multiple of 3 (x, y, z per point)"] if n % 3 \
            else []

    def open(self) -> None:
        flat = np.asarray(self.opts["waypoints"], dtype=float)
        if flat.size % 3:
            raise ConsoleError(f"scripted.waypoints: {flat.size} numbers is not a multiple of 3")
        self._points = flat.reshape(-1, 3)
        self._index = 0
        self._eef: np.ndarray | None = None
        self._view_target: np.ndarray | None = None
        self._mode = "STANDBY"
        self._next_ns: int | None = None
        self._count = 0
        self._last_ns: int | None = None
        self._first_ns: int | None = None

    def observe(self, state: RobotState, view: TaskView) -> None:
        self._eef = np.asarray(state.position, dtype=float)
        self._mode = view.mode
        if view.targets:
            self._view_target = np.asarray(next(iter(view.targets.values())), dtype=float)[:3]

    def _target(self) -> np.ndarray | None:
        if len(self._points):
            return self._points[min(self._index, len(self._points) - 1)]
        return self._view_target

    def read(self, now_ns: int) -> Sample | None:
        if not hasattr(self, "_points"):
            self.open()
        period = int(1e9 / self.opts["rate_hz"])
        if self._next_ns is not None and now_ns < self._next_ns:
            return None
        self._next_ns = now_ns + period
        target = self._target()
        twist = np.zeros(6)
        if target is not None and self._eef is not None:
            err = target - self._eef
            dist = float(np.linalg.norm(err))
            if dist < self.opts["tolerance"] and len(self._points):
                self._index += 1
                if self._index >= len(self._points) and self.opts["loop"]:
                    self._index = 0
            v = self.opts["gain"] * err
            n = float(np.linalg.norm(v))
            if n > self.opts["speed"]:
                v *= self.opts["speed"] / n
            twist[3:] = v
        events = (ModeEvent.START,) if self._mode == "STANDBY" else ()
        self._count += 1
        self._first_ns = now_ns if self._first_ns is None else self._first_ns
        self._last_ns = now_ns
        values = {"twist": twist}
        if target is not None:
            values["target"] = np.asarray(target, dtype=float)
        return Sample(now_ns, self.context.role, "eef", values, events)

    def health(self, now_ns: int) -> SourceHealth:
        rate = 0.0
        if self._last_ns is not None and self._first_ns is not None and self._count > 1:
            rate = (self._count - 1) / max(1e-9, (self._last_ns - self._first_ns) * 1e-9)
        age = float("inf") if self._last_ns is None else (now_ns - self._last_ns) * 1e-9
        return SourceHealth(self.context.role, rate, age, 0, True)
