"""Plugins that hang (``--plugins-dir`` material for the fault tests and ``bench/hangs.py``).

Each takes ``hang`` (``none``, ``once``: one call sleeps ``hang_s``; ``every``: every call
from the ``at``-th on sleeps ``hang_s``) and keeps ``hang_started`` (``perf_counter`` s of
each hang's start). The backends (the real ``point`` and ``mujoco`` ones underneath)
also keep ``holds`` (when ``hold()`` was called) and ``sends`` (time, |twist|); with
``hold_raises`` their ``hold()`` raises.
"""

from __future__ import annotations

import time

import numpy as np
from teleop_basic.point import PointBackend
from teleop_basic.tasks import FreeTask
from teleop_mujoco.backend import MujocoBackend

from console import Command, InputSource, Mapper, Option, Sample, SourceHealth, hookimpl

HANG_OPTIONS = (
    Option("hang", "str", "none", "none | once | every", choices=("none", "once", "every")),
    Option("at", "int", 25, "the call (from 1) at which the hang starts", min=1),
    Option("hang_s", "float", 1.0, "how long a hanging call sleeps (s)", min=0.0, max=60.0),
)
HOLD_OPTIONS = (Option("hold_raises", "bool", False, "hold() raises RuntimeError"),
                Option("hold_exits", "bool", False, "hold() raises SystemExit"))
SPEED = 0.1
"""The hang mapper's commanded TCP speed along x (m/s)."""


class _Hangs:
    """A call counter that sleeps where the options say."""

    def _maybe_hang(self) -> None:
        self.calls = getattr(self, "calls", 0) + 1
        how, at = self.opts["hang"], self.opts["at"]
        if how == "once" and self.calls == at or how == "every" and self.calls >= at:
            self.__dict__.setdefault("hang_started", []).append(time.perf_counter())
            time.sleep(self.opts["hang_s"])


class HangSource(_Hangs, InputSource):
    name = "hang-source"
    description = "fresh zero-twist samples; hangs in read"
    options = HANG_OPTIONS

    def read(self, now_ns: int) -> Sample | None:
        self._maybe_hang()
        return Sample(now_ns, self.context.role, "twist", {"twist": np.zeros(6)})

    def health(self, now_ns: int) -> SourceHealth:
        return SourceHealth(self.context.role)


class HangMapper(_Hangs, Mapper):
    name = "hang-mapper"
    description = "commands 0.1 m/s along x in every mode; hangs in map"
    options = HANG_OPTIONS

    def reset(self, state) -> None:
        pass

    def map(self, samples, mode, state, dt) -> Command:
        self._maybe_hang()
        return Command(np.array([0.0, 0.0, 0.0, SPEED, 0.0, 0.0]))


class HangTask(_Hangs, FreeTask):
    name = "hang-task"
    description = "the free task; hangs in update"
    options = HANG_OPTIONS

    def update(self, state, safety, events):
        self._maybe_hang()
        return super().update(state, safety, events)


class _Watched(_Hangs):
    """A real backend that hangs in ``step`` and notes ``hold`` and ``send`` calls."""

    def send(self, command: Command) -> None:
        self.__dict__.setdefault("sends", []).append(
            (time.perf_counter(), float(np.linalg.norm(command.twist))))
        super().send(command)

    def hold(self) -> None:
        self.__dict__.setdefault("holds", []).append(time.perf_counter())
        if self.opts["hold_raises"]:
            raise RuntimeError("controller unreachable")
        if self.opts["hold_exits"]:
            raise SystemExit(3)
        super().hold()

    def step(self, dt: float) -> None:
        self._maybe_hang()
        super().step(dt)


class HangPoint(_Watched, PointBackend):
    name = "hang-point"
    description = "the point backend; hangs in step; notes hold and send"
    options = PointBackend.options + HANG_OPTIONS + HOLD_OPTIONS


class HangMujoco(_Watched, MujocoBackend):
    name = "hang-mujoco"
    description = "the mujoco backend; hangs in step; notes hold and send"
    options = MujocoBackend.options + HANG_OPTIONS + HOLD_OPTIONS


@hookimpl
def register_input_sources(register):
    register(HangSource)


@hookimpl
def register_mappers(register):
    register(HangMapper)


@hookimpl
def register_robot_backends(register):
    register(HangPoint)
    register(HangMujoco)


@hookimpl
def register_tasks(register):
    register(HangTask)
