"""The fixed-rate control loop and its two transports (DESIGN.md §3).

``Session`` builds the plugins a profile names and runs ticks: read the newest sample of
each source (never blocking), update the mode FSM, map, govern, send, step, read the
state, score the task, feed back, record, publish. Headless runs use simulated time
(``now = tick · period``) and are deterministic for a seed; real-time runs pace the loop
on absolute deadlines of ``time.monotonic_ns``.

Transports (same API, ``EngineHandle``): ``inline`` runs the session in a thread of this
process (tests, embedding); ``process`` runs it in its own OS process (the UI), sending
immutable ``Snapshot``s out and taking ``OperatorCommand``s in. A process engine whose
parent dies stops the robot, closes its recording and exits within 1 s.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import gc
import hashlib
import math
import multiprocessing as mp
import os
import pickle
import queue
import select
import signal
import struct
import subprocess
import threading
import time
import traceback
from collections.abc import Callable, Collection, Iterable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

try:  # the thread's CPU time and context switches (Linux): hangs told from stalls
    from resource import RUSAGE_THREAD, getrusage
except ImportError:  # pragma: no cover - not Linux
    RUSAGE_THREAD = None

from console.errors import ConsoleError, EngineError
from console.interfaces import InputSource, Mapper, PluginContext, Task
from console.modes import ModeMachine
from console.profiles import PluginSpec, Profile, user_dir
from console.safety import Governor
from console.types import (
    Command,
    DeadlineMiss,
    ModeEvent,
    RobotState,
    SafetyStatus,
    Sample,
    Snapshot,
    Status,
    TaskView,
    TrialResult,
)

_clock = time.perf_counter  # the plugin-call timer (s), bound once: the tick times 8 calls

RING = 1 << 17
"""Tick durations kept for the percentiles (≈ 4.4 min at 500 Hz)."""
MISS_RING = 64
"""Missed deadlines kept with their timing (``Session.misses``, ``Snapshot.recent_misses``)."""
SHARED_HANG_FLOOR_S = 0.25
"""Engines sharing their process (headless, inline) call a plugin hung only past this:
there the GIL and the host delay calls by more than a real-time deadline."""


CPU_SYSFS = Path("/sys/devices/system/cpu")
"""Where Linux shows each CPU core's PM QoS request and idle states."""


class IdleLatencyRequest:
    """A PM QoS limit on how long one CPU core may take to leave an idle state (Linux).

    ``latency_us`` goes into ``cpuN/power/pm_qos_resume_latency_us`` (0 µs as ``n/a``:
    there ``0`` means "no limit"), so the cpuidle governor keeps the core out of the idle
    states slower to leave: at 0 the idle core polls instead of halting, and the loop's
    timer interrupt finds it running (a halted vCPU goes back to the host and wakes late).
    ``release()`` writes back the value found, unless the file no longer holds ours (another
    process changed it since). The request is a file, not a descriptor the kernel drops
    with the process (``/dev/cpu_dma_latency`` is one, but limits every core), so a small
    shell in a session of its own waits on a pipe from this process and does the same
    when the pipe closes: also after SIGKILL. ``note`` says what was done or why not.
    """

    def __init__(self, core: int, latency_us: int) -> None:
        self._path = CPU_SYSFS / f"cpu{core}" / "power" / "pm_qos_resume_latency_us"
        self._ours = "n/a" if latency_us == 0 else str(latency_us)
        self._before: str | None = None
        self._guard: subprocess.Popen | None = None
        what = f"core {core} idle exit ≤ {latency_us} µs (PM QoS"
        try:
            before = self._path.read_text().strip()
            if before != self._ours:
                with contextlib.suppress(OSError):  # first: this process may die any time
                    self._guard = subprocess.Popen(
                        ["sh", "-c", _RESTORE_SH, "restore", str(self._path), self._ours,
                         before], stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                        stderr=subprocess.DEVNULL, start_new_session=True)
                try:
                    self._path.write_text(self._ours)
                except OSError:
                    self.release()  # ends the guard
                    raise
                self._before = before
            self.note = f"{what}; before: {_resume_limit(before)})"
        except OSError as exc:
            self.note = f"{what} not taken: {exc.strerror or exc})"

    def release(self) -> None:
        """Give the core its previous limit back (idempotent)."""
        before, self._before = self._before, None
        if before is not None:
            with contextlib.suppress(OSError):
                if self._path.read_text().strip() == self._ours:
                    self._path.write_text(before)
        guard, self._guard = self._guard, None
        if guard is not None:
            guard.stdin.close()  # its check finds the file no longer ours
            with contextlib.suppress(subprocess.TimeoutExpired):
                guard.wait(1.0)


_RESTORE_SH = 'while read -r _; do :; done; read -r v < "$1"; [ "$v" = "$2" ] && echo "$3" > "$1"'
"""``IdleLatencyRequest``'s guard: at EOF on stdin, FILE ($1) gets BEFORE ($3) back if it
still holds OURS ($2)."""


def _resume_limit(text: str) -> str:
    """A ``pm_qos_resume_latency_us`` reading in words ("0" is no limit, "n/a" is 0 µs)."""
    return {"0": "no limit", "n/a": "0 µs"}.get(text, f"{text} µs")


@dataclass(frozen=True)
class OperatorCommand:
    """A command from the operator console to the engine.

    Kinds: ``estop``, ``recover``, ``trial`` (toggle start/stop), ``set_scale``
    (value = (name, new value)), ``clutch``, ``mode_event`` (value = ModeEvent name),
    ``keyboard`` (value = bool), ``key`` (value = key name), ``quit``.
    """

    kind: str
    value: Any = None


def _valid_command(cmd: Any) -> bool:
    """A ``Command`` with a finite (6,) array twist and a finite or absent gripper."""
    if not (isinstance(cmd, Command) and isinstance(cmd.twist, np.ndarray)
            and cmd.twist.shape == (6,)):
        return False
    try:
        return math.isfinite(sum(cmd.twist.tolist())) and (
            cmd.gripper is None or math.isfinite(float(cmd.gripper)))
    except (TypeError, ValueError):
        return False


class Session:
    """One profile's plugins wired into the loop.

    Args:
        profile: the validated profile.
        seed: session seed (None = the profile's ``engine.seed``).
        record: MCAP path to record into (None = no recording).
        realtime: pace on the wall clock (live sources need it).
        stage_timing: accumulate per-stage costs (``stage_ns``) for benchmarks.
        own_process: the engine has its process to itself (the process transport): plugin
            hangs are judged by ``safety.plugin_timeout_s`` alone.
        recorded: in a replay, the recording's attachments (name -> bytes), handed to the
            plugins as ``context.recorded``.
    """

    def __init__(self, profile: Profile, *, seed: int | None = None,
                 record: str | Path | None = None, realtime: bool = False,
                 stage_timing: bool = False, plugins_dir: str | Path | None = None,
                 own_process: bool = False,
                 recorded: Mapping[str, bytes] | None = None, overwrite: bool = False) -> None:
        from console.plugins import registry

        self.profile = profile
        self.registry = registry(plugins_dir)
        self.seed = int(profile.engine["seed"] if seed is None else seed)
        self.period_s = float(profile.engine["period_s"])
        self.period_ns = int(round(self.period_s * 1e9))
        self.realtime = realtime
        self.hang_s = profile.safety.plugin_timeout_s if own_process else max(
            profile.safety.plugin_timeout_s, SHARED_HANG_FLOOR_S)
        effective = profile.effective()
        base = PluginContext(seed=self.seed, period_s=self.period_s, user_dir=user_dir(),
                             profile_name=profile.name, profile=effective,
                             profile_path=profile.path, recorded=recorded)
        make = lambda kind, spec, role: self.registry.get(kind, spec.plugin)(  # noqa: E731
            spec.options, replace(base, role=role))
        self.sources: dict[str, InputSource] = {
            role: make("input", spec, role) for role, spec in profile.inputs.items()}
        self.mapper: Mapper = make("mapper", profile.mapper, "mapper")
        self.backend = make("backend", profile.backend, "backend")
        self.task: Task = make("task", profile.task, "task")
        self.sinks = {role: make("feedback", spec, role) for role, spec in profile.feedback.items()}
        # who each input is in fault messages (built once: the tick names them every time)
        self._input_names = {role: f"input {role}" for role in (*self.sources, "keyboard")}
        self._make = make
        self.fsm = ModeMachine()
        self.governor: Governor | None = None
        self.state: RobotState | None = None
        self.safety = SafetyStatus()
        self.latest: dict[str, Sample] = {}
        self.vibration = (0.0, 0.0, 0.0)
        self.keyboard = False
        self._kb: tuple[InputSource, Mapper] | None = None
        self.ticks = 0
        self.now_ns = 0
        self.trial = 0
        self.trial_running = False
        self.results: list[tuple[str, TrialResult]] = []
        self.events: collections.deque[str] = collections.deque(maxlen=12)
        self.safety_events: collections.Counter[str] = collections.Counter()
        self.tick_ns = np.zeros(RING, dtype=np.int64)
        self.deadline_misses = 0
        self.misses: collections.deque[DeadlineMiss] = collections.deque(maxlen=MISS_RING)
        self.stalls = 0
        """Plugin calls past ``hang_s`` that were the machine's, not the plugin's."""
        self._tick_usage: Any = None  # the loop thread's rusage at this tick's start
        self._stall_run = 0  # stalls in the events' last line
        self.stage_ns: dict[str, int] | None = (
            dict.fromkeys(("inputs", "fsm", "mapper", "governor", "backend", "task", "record"),
                          0) if stage_timing else None)
        self._stale = True
        self._gripper_out = 0.0
        self._p99_at = 0
        self._p99_us = 0.0
        self._active_prev: frozenset[Status] = frozenset()
        self.task_done = False
        self.record_path = Path(record) if record else None
        self.overwrite = overwrite  # the recording may replace an existing file
        self.recorder: Any = None
        self._opened = False
        self._homed_at = -1  # self.ticks when the task was last reset and the robot homed
        self._idle_request: IdleLatencyRequest | None = None

    # ------------------------------------------------------------------ lifecycle

    def open(self) -> None:
        """Open every plugin and the recording; home the robot."""
        if self._opened:
            return
        self._opened = True
        self.backend.open()
        limits = self.backend.limits()
        self.governor = Governor(self.profile.safety, limits, self.backend.jacobian)
        self._workspace = None if limits.workspace_min.size != 3 else (
            tuple(float(x) for x in limits.workspace_min),
            tuple(float(x) for x in limits.workspace_max))
        for src in self.sources.values():
            src.open()
        for sink in self.sinks.values():
            sink.open()
        if self.record_path is not None:
            if self.realtime and hasattr(os, "sched_getaffinity"):
                loop_core(os.sched_getaffinity(0))  # the writer keeps off the loop's core
            self._open_recording()
        self.state = self.backend.home(self.task.reset(self._trial_rng()))
        self._homed_at = self.ticks
        self.mapper.reset(self.state)
        self._hook("session_started", session=self)

    def close(self) -> None:
        """Stop the robot, close plugins, finish the recording, give the loop's core its
        idle states back (idempotent)."""
        if self._idle_request is not None:
            self._idle_request.release()
            self._idle_request = None
        if not self._opened:
            return
        self._opened = False
        if self.trial_running:
            self.stop_trial()
        for plugin in [*self.sources.values(), *self.sinks.values(), self.backend,
                       *(self._kb or ())[:1]]:
            try:
                plugin.close()
            except Exception as exc:  # closing must finish the others and the recording
                self.events.append(f"close {plugin.name}: {exc}")
        if self.recorder is not None:
            self.recorder.close(complete=True)
        self._hook("session_finished", session=self, results=[r for _, r in self.results])

    def _hook(self, name: str, **kwargs: Any) -> None:
        pm = self.registry.pm
        if pm is not None:
            getattr(pm.hook, name)(**kwargs)

    def _trial_rng(self) -> np.random.Generator:
        return np.random.default_rng([self.seed, self.trial])

    def start_trial(self) -> None:
        """Reset the task (seeded by the session's seed and the trial's number), home the
        robot, re-anchor, and start scoring. The first trial skips the reset only when
        nothing has ticked since ``open`` set the same scene: a console's operator drives
        the arm (and may move the object) before pressing ``t``."""
        if self.trial_running:
            return
        assert self.governor is not None
        if self.trial > 0 or self.ticks != self._homed_at:
            self.state = self.backend.home(self.task.reset(self._trial_rng()))
            self._homed_at = self.ticks
        self.trial += 1
        self.fsm.reset()
        self.governor.reset_motion()
        assert self.state is not None
        self.mapper.reset(self.state)
        self.trial_running = True
        self.task_done = False
        self._log_event("trial_start", {"trial": self.trial})

    def stop_trial(self) -> TrialResult:
        """End the running trial and keep its result."""
        result = self.task.result()
        if self.trial_running:
            self.trial_running = False
            rec = self.recorder
            if rec is not None and not self.realtime and rec.sync():  # no deadline here
                self._fault(f"recording failed: {rec.error}")  # as a real-time tick would
            if rec is not None and rec.error and result.success:
                result = dataclasses.replace(result, success=False)  # not a clean trial
            self.results.append((self.mapper.scale_label(), result))
            self._log_event("trial_stop", {"trial": self.trial})
            if self.recorder is not None:
                self.recorder.log("/trial/result", self.now_ns,
                                  {"trial": self.trial, "scale": self.mapper.scale_label(),
                                   **result.to_dict()})
        return result

    # ------------------------------------------------------------------ the tick

    def _call(self, who: str, fn: Callable, *args: Any, fallback: Any = None) -> Any:
        """Run a plugin method; an exception or a hang latches PLUGIN_FAULT."""
        t0 = _clock()
        try:
            out = fn(*args)
        except Exception as exc:
            self._fault(f"{who} raised {type(exc).__name__}: {exc}")
            return fallback
        elapsed = _clock() - t0
        if elapsed > self.hang_s:
            self._overran(who, elapsed)
        return out

    def _overran(self, who: str, elapsed: float) -> None:
        """A call took longer than ``hang_s``: a hang (PLUGIN_FAULT), unless the thread
        was kept from its CPU. In a real-time loop the thread's usage at the tick's start
        tells: a call that neither slept (no voluntary context switch) nor ran on the CPU
        for ``hang_s`` since then spent the time preempted, or on a virtual CPU the host
        had stopped (with paravirtual steal accounting, steal time is not the thread's CPU
        time; without it a stall still counts as a hang); that stall is recorded, and
        counted in ``stalls``, but blames no plugin."""
        at_start = self._tick_usage
        why = ""
        if at_start is not None:
            now = getrusage(RUSAGE_THREAD)
            cpu_s = (now.ru_utime + now.ru_stime) - (at_start.ru_utime + at_start.ru_stime)
            waits = now.ru_nvcsw - at_start.ru_nvcsw
            why = (f"; since the tick began {cpu_s * 1e3:.1f} ms on the CPU and "
                   f"{waits} voluntary context switch{'es' * (waits != 1)}")
            if waits == 0 and cpu_s <= self.hang_s:
                self.stalls += 1
                what = (f"{who} took {elapsed * 1e3:.1f} ms, {cpu_s * 1e3:.1f} ms of it on "
                        f"the CPU (the machine ran other work)")
                if self.events and self.events[-1].startswith("stall"):  # one line a run
                    self._stall_run += 1
                    self.events[-1] = f"stall ×{self._stall_run}: {what}"
                else:
                    self._stall_run = 1
                    self.events.append(f"stall: {what}")
                self._log_event("stall", {"call": who, "elapsed_ms": elapsed * 1e3,
                                          "cpu_ms": cpu_s * 1e3})
                return
        self._fault(f"{who} hung {elapsed * 1e3:.1f} ms (> {self.hang_s * 1e3:.1f} ms{why})")

    def _fault(self, reason: str) -> None:
        assert self.governor is not None
        if Status.PLUGIN_FAULT not in self.governor.latched:
            self.events.append(f"PLUGIN_FAULT: {reason}")
            self._log_event("plugin_fault", {"reason": reason})
        self.governor.latch(Status.PLUGIN_FAULT, reason)

    def tick(self, now_ns: int) -> None:
        """One control period at engine time ``now_ns``."""
        assert self.governor is not None and self.state is not None
        t_start = time.perf_counter_ns()
        st = self.stage_ns
        self.now_ns = now_ns
        state = self.state
        dt = self.period_s
        # inputs
        view = None
        events: list[ModeEvent] = []
        problem = ""
        sources = self.sources
        if self.keyboard and self._kb is not None:
            sources = {**sources, "keyboard": self._kb[0]}
        for role, src in sources.items():
            who = self._input_names[role]
            if type(src).observe is not InputSource.observe and self._call(
                    who, src.wants_view, now_ns, fallback=False):
                if view is None:  # a simulated operator looks: one view for all of them
                    view = self._call("task.view", self.task.view, state)
                    if isinstance(view, TaskView):
                        # ``_value_`` is what ``.value`` returns, without its two calls
                        view = view.on_console(self.fsm.mode._value_, self.mapper.scales(),
                                               self.safety.code, self.trial)
                    elif view is not None:
                        self._fault(f"task.view returned {type(view).__name__}, not a TaskView")
                        view = None
                if view is not None:
                    self._call(who, src.observe, state, view)
            sample = self._call(who, src.read, now_ns)
            if sample is None:
                continue
            if not isinstance(sample, Sample):
                self._fault(f"input {role} returned {type(sample).__name__}, not a Sample")
                continue
            if self.recorder is not None:  # with its gesture and truth
                self.recorder.log_sample(sample, now_ns)
            events.extend(sample.events)
            if not sample.valid:
                problem = f"input {role}: {sample.reason or 'invalid sample'}"
                continue
            self.latest[role] = sample
        age = self._input_age(now_ns, sources)
        if st is not None:
            t1 = time.perf_counter_ns()
            st["inputs"] += t1 - t_start
        # mode FSM
        self._apply_events(events, now_ns)
        stale = not math.isfinite(age) or age > self.profile.safety.input_timeout_s
        if self._stale and not stale:
            self._call("mapper.reset", self.mapper.reset, state)  # reacquired: re-anchor
        self._stale = stale
        if st is not None:
            t2 = time.perf_counter_ns()
            st["fsm"] += t2 - t1
        # map
        mapper = self._kb[1] if (self.keyboard and self._kb) else self.mapper
        samples = self.latest
        if mapper is not self.mapper:  # keyboard driving: the keyboard's sample only
            samples = {k: v for k, v in self.latest.items() if k == "keyboard"}
        cmd = self._call("mapper", mapper.map, samples, self.fsm.mode, state, dt)
        if not _valid_command(cmd):
            if cmd is not None:
                self._fault(f"mapper {mapper.name} returned garbage: {cmd!r:.80}")
            cmd = Command.hold()
        gripper = self.fsm.gripper if cmd.gripper is None else min(max(float(cmd.gripper), 0.0),
                                                                   1.0)
        if st is not None:
            t3 = time.perf_counter_ns()
            st["mapper"] += t3 - t2
        # govern
        twist, self.safety = self.governor.govern(cmd.twist, state, dt, input_age_s=age,
                                                  input_problem=problem)
        if self.safety.latched:
            gripper = self._gripper_out  # a latched stop leaves the gripper as it was
        self._gripper_out = gripper
        governed = Command(twist, gripper)
        self._count_safety(now_ns)
        if st is not None:
            t4 = time.perf_counter_ns()
            st["governor"] += t4 - t3
        # robot
        self._call("backend.send", self.backend.send, governed)
        self._call("backend.step", self.backend.step, dt)
        new_state = self._call("backend.state", self.backend.state, fallback=state)
        if not isinstance(new_state, RobotState):
            self._fault("backend.state returned garbage")
            new_state = state
        self.state = new_state
        if st is not None:
            t5 = time.perf_counter_ns()
            st["backend"] += t5 - t4
        # task and feedback
        if self.trial_running:
            status = self._call("task", self.task.update, new_state, self.safety, events)
            if status is not None and status.done:
                self.task_done = True
        for role, sink in self.sinks.items():
            fb = self._call(f"feedback {role}", sink.feed, new_state.force, new_state.torque,
                            self.safety)
            if fb is not None:
                self.vibration = tuple(float(x) for x in fb.vibration_hz)
        if st is not None:
            t6 = time.perf_counter_ns()
            st["task"] += t6 - t5
        rec = self.recorder
        if rec is not None:  # the per-tick channels as one record; /tf every 10th tick
            rec.log_tick(now_ns, cmd, governed, self.safety.code, new_state,
                         self.vibration if self.sinks else None, self.ticks % 10 == 0)
            if rec.error and Status.PLUGIN_FAULT not in self.governor.latched:
                self._fault(f"recording failed: {rec.error}")  # hold the robot
            if st is not None:
                st["record"] += time.perf_counter_ns() - t6
        self.tick_ns[self.ticks % RING] = time.perf_counter_ns() - t_start
        self.ticks += 1

    def _input_age(self, now_ns: int, sources: dict[str, InputSource]) -> float:
        """Age (s) of the stalest motion source's newest sample; inf before any sample."""
        if self.keyboard:
            sources = {"keyboard": sources["keyboard"]} if "keyboard" in sources else sources
        age = 0.0
        motion = False
        for role in sources:
            sample = self.latest.get(role)
            if sample is None:
                return math.inf
            if sample.motion:
                motion = True
                age = max(age, (now_ns - sample.t_ns) * 1e-9)
        return age if motion else 0.0

    def _apply_events(self, events: list[ModeEvent], now_ns: int) -> None:
        for ev in events:
            tr = self.fsm.handle(ev, now_ns)
            if tr is None:
                continue
            self.events.append(f"{tr.event.value}: {tr.old.value} → {tr.new.value}")
            if self.recorder is not None:
                self.recorder.log("/mode", now_ns, {"event": tr.event.value, "from": tr.old.value,
                                                    "to": tr.new.value,
                                                    "gripper": self.fsm.gripper})

    def _count_safety(self, now_ns: int) -> None:
        active = self.safety.active
        if active == self._active_prev:
            return
        for code in active - self._active_prev:
            self.safety_events[code.name] += 1
            self.events.append(f"{code.name}: {self.safety.message}" if code is self.safety.code
                               else code.name)
        if self.recorder is not None:
            self.recorder.log("/safety", now_ns, {
                "code": self.safety.code.name, "active": sorted(c.name for c in active),
                "latched": sorted(c.name for c in {*self.safety.latched, *(
                self.governor.latched if self.governor is not None else ())}),
                "message": self.safety.message})
        self._active_prev = active

    # ------------------------------------------------------------------ commands

    def apply(self, command: OperatorCommand) -> None:
        """Apply an operator command (between ticks)."""
        assert self.governor is not None and self.state is not None
        kind, value = command.kind, command.value
        self._log_event("operator", {"command": kind, "value": repr(value)})
        if kind == "estop":
            self.governor.latch(Status.ESTOP, "operator e-stop")
        elif kind == "recover":
            self.governor.recover()
            self.mapper.reset(self.state)
            self.events.append("recover: latches cleared; robot held until new motion")
        elif kind == "trial":
            self.stop_trial() if self.trial_running else self.start_trial()
        elif kind == "set_scale":
            name, new = value
            try:
                self.mapper.set_scale(name, float(new))
                self.mapper.reset(self.state)
            except ValueError as exc:
                self.events.append(f"scale: {exc}")
        elif kind == "clutch":
            self._apply_events([ModeEvent.CLUTCH], self.now_ns)
        elif kind == "mode_event":
            self._apply_events([ModeEvent(value)], self.now_ns)
        elif kind == "keyboard":
            self._set_keyboard(bool(value))
        elif kind == "key":
            if self.keyboard and self._kb is not None:
                self._kb[0].key(str(value), self.now_ns)
        else:
            raise EngineError(f"unknown operator command {kind!r}")

    def between_ticks(self, commands: Iterable[OperatorCommand]) -> bool:
        """What a console's engine does after each tick: apply the operator's commands
        (a bad one goes to ``events``), then end a trial whose task is done. Replaying a
        console session repeats exactly this. True when a command was applied."""
        applied = False
        for cmd in commands:
            try:
                self.apply(cmd)
            except ConsoleError as exc:
                self.events.append(str(exc))
            applied = True
        if self.task_done and self.trial_running:
            self.stop_trial()
        return applied

    def _set_keyboard(self, on: bool) -> None:
        if on and self._kb is None:
            src = self._make("input", PluginSpec("keyboard", self._defaults("input", "keyboard")),
                             "keyboard")
            mapper = self._make("mapper", PluginSpec(
                "passthrough", self._defaults("mapper", "passthrough")), "keyboard")
            src.open()
            self._kb = (src, mapper)
        self.keyboard = on
        assert self.state is not None
        (self._kb[1] if on and self._kb else self.mapper).reset(self.state)
        self.events.append(f"keyboard driving {'on' if on else 'off'}")

    def _defaults(self, kind: str, name: str) -> dict[str, Any]:
        return {o.name: o.default for o in self.registry.get(kind, name).options}

    # ------------------------------------------------------------------ reporting

    def tick_percentiles(self, recent: int | None = None) -> tuple[float, float]:
        """(p50, p99) tick cost in µs over the kept ticks, or the ``recent`` newest."""
        ticks = self._recent_ticks(RING if recent is None else recent)
        if not len(ticks):
            return 0.0, 0.0
        p50, p99 = np.percentile(ticks, [50, 99])
        return float(p50) / 1e3, float(p99) / 1e3

    def _recent_ticks(self, recent: int) -> np.ndarray:
        """The ``recent`` newest tick durations (ns; fewer before that many ticks)."""
        n, end = min(self.ticks, recent, RING), self.ticks % RING
        return self.tick_ns[end - n:end] if end >= n else np.concatenate(
            (self.tick_ns[end - n:], self.tick_ns[:end]))

    def _recent_p99(self) -> float:
        """The status panel's tick p99 (µs) over the last 1000 ticks, recomputed twice a
        second. ``np.percentile``'s value from one ``np.partition``: in the loop, with its
        caches cold, ``np.percentile`` itself took 0.26-0.66 ms (a 2 ms period)."""
        if self.ticks - self._p99_at >= 250 or self._p99_at == 0:
            self._p99_at = self.ticks
            ticks = self._recent_ticks(1000)
            if len(ticks):
                pos = 0.99 * (len(ticks) - 1)
                i, j = int(pos), min(int(pos) + 1, len(ticks) - 1)
                lo, hi = np.partition(ticks, (i, j))[[i, j]]
                self._p99_us = float(lo + (pos - i) * (hi - lo)) / 1e3
        return self._p99_us

    def snapshot(self) -> Snapshot:
        """The immutable view the UI draws."""
        st = self.state
        assert st is not None
        view = self._call("task.view", self.task.view, st)
        health = tuple(self._call(f"input {r}", s.health, self.now_ns)
                       for r, s in self.sources.items())
        cmd_target = None
        for sample in self.latest.values():
            if "target" in sample.values:
                cmd_target = tuple(float(x) for x in np.asarray(sample.values["target"])[:3])
        gesture = next((s.gesture for s in self.latest.values() if s.gesture is not None), None)
        return Snapshot(
            t_ns=self.now_ns, mode=self.fsm.mode.value, safety=self.safety, gesture=gesture,
            scales=tuple(self.mapper.scales().items()),
            force=tuple(float(x) for x in st.force), torque=tuple(float(x) for x in st.torque),
            vibration_hz=self.vibration, eef=tuple(float(x) for x in st.position),
            target=cmd_target,
            objects=tuple((k, tuple(float(x) for x in v[:3])) for k, v in
                          (view.objects.items() if view else ())),
            goals=tuple((k, tuple(float(x) for x in v[:4])) for k, v in
                        (view.goals.items() if view else ())),
            sources=tuple(h for h in health if h is not None),
            tick_p99_us=self._recent_p99(), deadline_misses=self.deadline_misses,
            recent_misses=tuple(self.misses),
            ticks=self.ticks, trial=self.trial, trial_running=self.trial_running,
            results=tuple(self.results), events=tuple(self.events),
            recording=str(self.record_path or ""),
            recording_bytes=int(getattr(self.recorder, "bytes_written", 0) or 0),
            profile=self.profile.name, keyboard=self.keyboard, workspace=self._workspace,
            f_threshold_n=self.profile.safety.f_threshold_n, f_max_n=self.profile.safety.f_max_n)

    def report(self, wall_s: float) -> dict[str, Any]:
        """The ``teleop run --json`` object."""
        result = self.results[-1][1] if self.results else self.task.result()
        p50, p99 = self.tick_percentiles()
        sim_s = self.ticks * self.period_s
        out: dict[str, Any] = {
            "profile": self.profile.name, "task": self.profile.task.plugin, "seed": self.seed,
            "scale": self.mapper.scale_label(), "ticks": self.ticks, "sim_time_s": sim_s,
            "wall_time_s": wall_s, "realtime_factor": sim_s / wall_s if wall_s > 0 else None,
            "deadline_misses": self.deadline_misses if self.realtime else None,
            "tick_p50_us": p50, "tick_p99_us": p99,
            "safety_events": dict(sorted(self.safety_events.items())),
            "latched": sorted(c.name for c in {*self.safety.latched, *(
                self.governor.latched if self.governor is not None else ())}),
        }
        out.update(result.to_dict())
        if self.record_path is not None:
            out["recording"] = str(self.record_path)
            out["recording_dropped"] = int(getattr(self.recorder, "dropped", 0) or 0)
            out["recording_error"] = str(getattr(self.recorder, "error", "") or "")
        return out

    # ------------------------------------------------------------------ recording

    def _open_recording(self) -> None:
        from console import __version__
        from console.recording import Recorder

        versions = {"teleop-console": __version__}
        for info in self.registry.infos():
            mod = info.cls.__module__.split(".")[0]
            versions.setdefault(mod, getattr(__import__(mod), "__version__", __version__))
        meta = {"profile_name": self.profile.name, "profile_text": self.profile.text,
                "task": self.profile.task.plugin, "mapper": self.profile.mapper.plugin,
                "operator": str(self.profile.operator.get("name", "")),
                "inputs": ",".join(f"{r}={s.plugin}" for r, s in self.profile.inputs.items()),
                "profile_sha256": self.profile.sha256, "seed": str(self.seed),
                "versions": versions, "period_s": str(self.period_s),
                "effective_profile": self.profile.effective()}  # replays --set/--task runs
        attachments = {}
        for plugin in [*self.sources.values(), self.mapper, self.backend, self.task,
                       *self.sinks.values()]:
            attachments.update(_attachments_of(plugin))
        meta["attachment_sha256"] = {name: hashlib.sha256(data).hexdigest()
                                     for name, (_, data) in sorted(attachments.items())}
        self.recorder = Recorder(self.record_path, metadata=meta, attachments=attachments,
                                 overwrite=self.overwrite)

    def _log_event(self, kind: str, data: dict) -> None:
        if self.recorder is not None:
            self.recorder.log("/trial/events", self.now_ns, {"event": kind, **data})

    # ------------------------------------------------------------------ loops

    def run(self, *, duration_s: float | None = None,
            stop: Callable[[], bool] | None = None) -> None:
        """Run one trial to its end (task done, ``duration_s`` or ``max_trial_s``)."""
        limit_s = duration_s if duration_s is not None else self.profile.engine["max_trial_s"]
        limit_ticks = max(1, int(round(limit_s / self.period_s)))
        self.start_trial()
        if self.realtime:
            self.run_realtime(until=lambda: self.task_done or self.ticks >= limit_ticks or bool(
                stop and stop()))
        else:
            while not self.task_done and self.ticks < limit_ticks:
                self.tick(self.ticks * self.period_ns)
        self.stop_trial()

    def claim_loop_thread(self, *, alone: bool = False) -> str:
        """Give the calling thread a real-time loop's scheduling; say what it got.

        The thread keeps to one CPU core, ``loop_core``'s (other processes, the UI's
        included, keep to the others) and asks for ``SCHED_FIFO`` at ``engine.rt_priority``, as
        ros2_control's controller manager does, so a wake-up at the deadline preempts
        whatever else the core runs. Without the privilege (``CAP_SYS_NICE`` or an
        ``rtprio`` limit) the loop keeps normal scheduling and the note says so; it is also
        added to the session's events. With ``alone`` (the process engine) every other
        thread of this process and of its child processes (the recording's writer, native
        library threads) moves to the remaining cores first, so the loop has its core to
        itself. While the session is open (until ``close()``) the core holds an
        ``IdleLatencyRequest`` of ``engine.rt_idle_latency_us`` (-1: none). Linux only;
        elsewhere nothing changes.
        """
        notes = []
        cores = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
        core = loop_core(cores) if cores else -1
        others = [c for c in cores if c != core]
        latency = int(self.profile.engine["rt_idle_latency_us"])
        if cores and latency >= 0 and self._idle_request is None:
            # before the moves below, so its guard process moves with the other children
            self._idle_request = IdleLatencyRequest(core, latency)
        if others:
            if alone:
                move_tasks(set(others), spare={threading.get_native_id()})
            os.sched_setaffinity(0, {core})  # this thread only (Linux)
            notes.append(f"loop on core {core}" + (
                f" alone (its process's other threads and children on {others})"
                if alone else ""))
        if self._idle_request is not None:
            notes.append(self._idle_request.note)
        prio = int(self.profile.engine["rt_priority"])
        if prio and hasattr(os, "sched_setscheduler"):
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
                notes.append(f"SCHED_FIFO priority {prio}")
            except OSError as exc:
                notes.append(f"normal scheduling (SCHED_FIFO {prio} not permitted: "
                             f"{exc.strerror})")
        note = ", ".join(notes)
        if note:
            self.events.append(f"engine: {note}")
        return note

    def run_realtime(self, until: Callable[[], bool], *,
                     between: Callable[[], None] | None = None) -> None:
        """Tick on absolute deadlines until ``until()``; ``between()`` runs after each tick.

        A period that ends past its deadline counts in ``deadline_misses`` and is kept, with
        where its time went, in ``misses``. While the loop runs, the objects that exist when
        it starts (modules, plugins, models) are frozen out of the garbage collector
        (``gc.freeze``, after a collection), so a full collection scans only what the loop
        made since: in the console's engine process an unfrozen one took ≈ 15 ms about once
        a minute, a missed deadline each time."""
        gc.collect()
        gc.freeze()
        try:
            t0 = time.monotonic_ns()
            k = 0
            while not until():
                start = t0 + k * self.period_ns
                deadline = start + self.period_ns
                t_tick = time.monotonic_ns()
                if RUSAGE_THREAD is not None:
                    self._tick_usage = getrusage(RUSAGE_THREAD)
                self.tick(t_tick)
                t_between = time.monotonic_ns()
                if between is not None:
                    between()
                k += 1
                now = time.monotonic_ns()
                if now > deadline:
                    self.deadline_misses += 1
                    self.misses.append(DeadlineMiss(now, (now - deadline) / 1e3,
                                                    (t_tick - start) / 1e3,
                                                    (t_between - t_tick) / 1e3,
                                                    (now - t_between) / 1e3))
                    behind = (now - deadline) // self.period_ns
                    k += int(behind)  # skip the periods already lost; never burst to catch up
                else:
                    time.sleep((deadline - now) / 1e9)
        finally:
            self._tick_usage = None
            gc.unfreeze()


RT_CORE_ENV = "TELEOP_RT_CORE"
"""Environment variable: the core a real-time loop takes (``loop_core``)."""


def device_interrupts(text: str) -> dict[int, int]:
    """Per CPU, the device interrupts counted in ``/proc/interrupts`` text: its numbered
    lines only (the local timer, rescheduling and other inter-processor interrupts come to
    every core alike)."""
    lines = text.splitlines()
    cpus = [int(c.removeprefix("CPU")) for c in lines[0].split()] if lines else []
    out = dict.fromkeys(cpus, 0)
    for line in lines[1:]:
        irq, _, counts = line.partition(":")
        if not irq.strip().isdigit():
            continue
        for cpu, n in zip(cpus, counts.split(), strict=False):  # then the chip, the name
            if not n.isdigit():
                break
            out[cpu] += int(n)
    return out


def loop_core(cores: Collection[int]) -> int:
    """The core a real-time loop takes, chosen once for a console and its processes.

    ``TELEOP_RT_CORE`` when set; else, of ``cores``, the one the machine's devices
    interrupt least (``/proc/interrupts`` since boot: a device's interrupt preempts
    whatever its core runs, the loop's wake-up too, and where interrupts cannot be moved,
    as in this project's VM, they all go to one core), the last on a tie or where that
    cannot be read. The choice is written to ``TELEOP_RT_CORE`` of this process, so the
    processes it starts from then on (the engine's, the recording's writer) agree.

    Raises:
        EngineError: ``TELEOP_RT_CORE`` is not one of ``cores``.
    """
    allowed = sorted(cores)
    given = os.environ.get(RT_CORE_ENV, "").strip()
    if given:
        if not (given.isdigit() and int(given) in allowed):
            raise EngineError(f"{RT_CORE_ENV}={given!r} is not one of this process's cores "
                              f"{allowed}")
        return int(given)
    try:
        counts = device_interrupts(Path("/proc/interrupts").read_text())
    except OSError:
        counts = {}
    core = quietest_core(allowed, counts)
    os.environ[RT_CORE_ENV] = str(core)
    return core


def quietest_core(cores: Collection[int], interrupts: dict[int, int]) -> int:
    """Of ``cores``, the one with the fewest ``interrupts``; the last on a tie or when a
    core has no count."""
    allowed = sorted(cores)
    if not all(c in interrupts for c in allowed):
        return allowed[-1]
    return min(reversed(allowed), key=interrupts.__getitem__)


def move_tasks(cores: set[int], *, spare: Collection[int] = ()) -> None:
    """Put every thread of this process and of its descendant processes on ``cores``.

    ``spare``: thread or process ids left as they are (a spared process's descendants
    too). Linux (``/proc``); tasks that exit meanwhile or refuse are skipped.
    """
    todo = [os.getpid()]
    while todo:
        pid = todo.pop()
        try:
            tids = [int(t) for t in os.listdir(f"/proc/{pid}/task")]
        except OSError:
            continue
        for tid in tids:
            if tid not in spare:
                with contextlib.suppress(OSError):
                    os.sched_setaffinity(tid, cores)
            with contextlib.suppress(OSError):
                kids = Path(f"/proc/{pid}/task/{tid}/children").read_text().split()
                todo.extend(k for k in map(int, kids) if k not in spare)


def _attachments_of(plugin: Any) -> Mapping[str, tuple[str, bytes]]:
    """``plugin.attachments()``, checked.

    Raises:
        EngineError: it raised, or returned something else than attachments; the message
            names the plugin.
    """
    from console.recording import attachments_problem

    who = f"plugin {type(plugin).name or type(plugin).__name__}"
    try:
        found = plugin.attachments()
    except Exception as exc:
        raise EngineError(f"{who}: attachments() raised {type(exc).__name__}: {exc}") from exc
    problem = attachments_problem(found)
    if problem:
        raise EngineError(f"{who}: attachments(): {problem}")
    return found


def run_headless(profile: Profile, *, seed: int | None = None, task: str | None = None,
                 operator: str | None = None, duration_s: float | None = None,
                 realtime: bool = False, record: str | Path | None = None,
                 plugins_dir: str | Path | None = None,
                 recorded: Mapping[str, bytes] | None = None,
                 overwrite: bool = False) -> dict[str, Any]:
    """Run one trial without a UI and return the report (the ``teleop run --json`` object);
    ``recorded``: the attachments of the recording a replay replays; ``overwrite``: the
    recording may replace an existing file."""
    if task:
        profile = profile.with_task(task)
    if operator:
        profile = profile.with_operator(operator)
    session = Session(profile, seed=seed, record=record, realtime=realtime,
                      plugins_dir=plugins_dir, recorded=recorded, overwrite=overwrite)
    try:
        session.open()
        if realtime:
            session.claim_loop_thread()
        t0 = time.perf_counter()  # the trial's wall time: loading the scene is not ticking
        session.run(duration_s=duration_s)
        wall_s = time.perf_counter() - t0
    finally:
        session.close()
    return session.report(wall_s)


# ---------------------------------------------------------------------- transports


class EngineHandle:
    """The UI's side of an engine: newest snapshot out, operator commands in."""

    def latest(self) -> Snapshot | None:
        """The newest snapshot (non-blocking), or None before the first."""
        raise NotImplementedError

    def send(self, command: OperatorCommand) -> None:
        """Queue an operator command (non-blocking)."""
        raise NotImplementedError

    def alive(self) -> bool:
        """True while the engine runs."""
        raise NotImplementedError

    def error(self) -> str:
        """Why the engine stopped ("" while alive or after a clean stop)."""
        raise NotImplementedError

    def close(self, timeout_s: float = 2.0) -> None:
        """Stop the engine (robot held, recording closed) and wait for it."""
        raise NotImplementedError


def _serve(session: Session, commands: Callable[[], OperatorCommand | None],
           publish: Callable[[Snapshot], None], keep_going: Callable[[], bool],
           viewer_wanted: bool = False, own_core: bool = False) -> None:
    """The engine side of both transports: real-time ticks, commands, snapshots, and the
    backend's viewer (synced at the snapshot rate) when asked for.

    With ``own_core`` the loop's thread claims real-time scheduling
    (``Session.claim_loop_thread(alone=True)``: ``loop_core``'s core to itself, ``SCHED_FIFO``
    where permitted) once every helper has started — the recording's writer process, the
    viewer's thread — because new threads and processes inherit their creator's core and
    policy, and those belong elsewhere (the claim moves them there).
    """
    every = max(1, int(round(1.0 / (session.profile.engine["snapshot_hz"] * session.period_s))))
    quit_flag = [False]
    urgent = [False]  # a command was applied: publish right after the next tick shows it
    viewer = None

    def between() -> None:
        if urgent[0] or session.ticks % every == 0:
            publish(session.snapshot())
            urgent[0] = False
            if viewer is not None:
                viewer.sync()
        pending = []
        while (cmd := commands()) is not None:
            if cmd.kind == "quit":
                quit_flag[0] = True
                break
            pending.append(cmd)
        urgent[0] = session.between_ticks(pending) or urgent[0]

    session.open()
    try:
        if viewer_wanted:
            try:
                viewer = session.backend.open_viewer()
            except ConsoleError as exc:
                session.events.append(f"viewer: {exc}")
        publish(session.snapshot())
        if own_core:
            session.claim_loop_thread(alone=True)
        session.run_realtime(until=lambda: quit_flag[0] or not keep_going(), between=between)
        publish(session.snapshot())
    finally:
        if viewer is not None:
            viewer.close()
        session.close()


class InlineEngine(EngineHandle):
    """The engine in a thread of this process (tests and embedding)."""

    def __init__(self, session: Session, viewer: bool = False) -> None:
        self._commands: queue.SimpleQueue[OperatorCommand] = queue.SimpleQueue()
        self._latest: Snapshot | None = None
        self._stop = threading.Event()
        self._error = ""
        self.session = session

        def target() -> None:
            try:
                _serve(session, self._next, self._publish, lambda: not self._stop.is_set(),
                       viewer)
            except Exception as exc:
                self._error = f"engine stopped: {type(exc).__name__}: {exc}"

        self._thread = threading.Thread(target=target, name="teleop-engine", daemon=True)
        self._thread.start()

    def _next(self) -> OperatorCommand | None:
        try:
            return self._commands.get_nowait()
        except queue.Empty:
            return None

    def _publish(self, snap: Snapshot) -> None:
        self._latest = snap

    def latest(self) -> Snapshot | None:
        return self._latest

    def send(self, command: OperatorCommand) -> None:
        self._commands.put(command)

    def alive(self) -> bool:
        return self._thread.is_alive()

    def error(self) -> str:
        return self._error

    def close(self, timeout_s: float = 2.0) -> None:
        self._stop.set()
        self._thread.join(timeout_s)


_FRAME_LEN = struct.Struct("<I")


class _FrameWriter:
    """The engine's end of the snapshot pipe: pickled frames written from the loop thread.

    ``multiprocessing.Queue`` pickles and writes in a feeder thread; when the OS preempts
    that thread while it holds the GIL, the real-time loop waits for the GIL (a priority
    inversion: with the dashboard up it cost 5× the headless missed deadlines). Here the
    loop pickles (≈10 µs) and writes what the non-blocking pipe takes; while a frame waits
    for room, newer snapshots are dropped (the UI only wants the newest).
    """

    def __init__(self, conn: Any) -> None:
        self._conn = conn  # keeps the descriptor open
        self._fd = conn.fileno()
        with contextlib.suppress(OSError, ImportError):
            import fcntl

            fcntl.fcntl(self._fd, 1031, 1 << 20)  # F_SETPIPE_SZ: 1 MiB of slack (Linux)
        os.set_blocking(self._fd, False)
        self._pending = memoryview(b"")

    def put(self, item: Any) -> bool:
        """Send ``item`` unless an earlier frame still waits for room (then drop it)."""
        if self._pending and not self._flush():
            return False
        blob = pickle.dumps(item, protocol=pickle.HIGHEST_PROTOCOL)
        self._pending = memoryview(_FRAME_LEN.pack(len(blob)) + blob)
        self._flush()
        return True

    def put_final(self, item: Any, timeout_s: float) -> None:
        """Send ``item`` after anything pending, waiting up to ``timeout_s`` for room."""
        end = time.monotonic() + timeout_s
        while not self.put(item):  # False while an earlier frame still waits for room
            if time.monotonic() > end:
                return
            select.select([], [self._fd], [], 0.05)
        while self._pending and not self._flush() and time.monotonic() < end:
            select.select([], [self._fd], [], 0.05)

    def _flush(self) -> bool:
        try:
            k = os.write(self._fd, self._pending)
        except BlockingIOError:
            return False
        except OSError:  # the UI is gone; the parent check ends the loop
            self._pending = memoryview(b"")
            return True
        self._pending = self._pending[k:]
        return not self._pending


class _FrameReader:
    """The UI's end of the snapshot pipe: every whole frame read so far, without blocking."""

    def __init__(self, conn: Any) -> None:
        self._conn = conn
        self._fd = conn.fileno()
        os.set_blocking(self._fd, False)
        self._buf = bytearray()

    def items(self) -> list[Any]:
        """The frames that arrived since the last call (oldest first)."""
        while True:
            try:
                chunk = os.read(self._fd, 1 << 20)
            except (BlockingIOError, OSError):
                break
            if not chunk:  # the engine closed its end
                break
            self._buf += chunk
        out = []
        buf, pos = self._buf, 0
        while len(buf) - pos >= 4:
            (n,) = _FRAME_LEN.unpack_from(buf, pos)
            if len(buf) - pos - 4 < n:
                break
            out.append(pickle.loads(buf[pos + 4:pos + 4 + n]))
            pos += 4 + n
        del buf[:pos]
        return out


def _process_main(profile: Profile, seed: int | None, record: str | None, viewer: bool,
                  commands: Any, snapshot_conn: Any) -> None:
    parent = mp.parent_process()
    snapshots = _FrameWriter(snapshot_conn)
    last_check = [0.0]

    def parent_alive() -> bool:
        now = time.monotonic()
        if now - last_check[0] < 0.1:
            return True
        last_check[0] = now
        return parent is None or parent.is_alive()

    def next_command() -> OperatorCommand | None:
        try:
            return commands.get_nowait()
        except queue.Empty:
            return None

    def publish(snap: Snapshot) -> None:
        snapshots.put(("snapshot", snap))  # dropped while the UI is behind: it wants the newest

    signal.signal(signal.SIGTERM, _terminated)
    try:
        session = Session(profile, seed=seed, record=record, realtime=True, own_process=True)
        _serve(session, next_command, publish, parent_alive, viewer, own_core=True)
    except BaseException as exc:
        text = str(exc) if isinstance(exc, ConsoleError) else "".join(
            traceback.format_exception_only(type(exc), exc)).strip()
        snapshots.put_final(("error", text), timeout_s=0.5)
        raise SystemExit(1) from None


def _terminated(signum: int, frame: Any) -> None:
    """SIGTERM in the engine process unwinds the loop, so the session still closes (robot
    held, recording finished, the core's idle states given back)."""
    raise SystemExit(f"engine process terminated (signal {signum})")


class ProcessEngine(EngineHandle):
    """The engine in its own OS process (spawned), for the UI."""

    def __init__(self, profile: Profile, *, seed: int | None = None,
                 record: str | Path | None = None, viewer: bool = False) -> None:
        ctx = mp.get_context("spawn")
        self._commands = ctx.Queue()
        snapshot_in, snapshot_out = ctx.Pipe(duplex=False)
        self._latest: Snapshot | None = None
        self._error = ""
        self._closing = False
        self.process = ctx.Process(target=_process_main, name="teleop-engine", daemon=True,
                                   args=(profile, seed, str(record) if record else None,
                                         viewer, self._commands, snapshot_out))
        self.process.start()
        snapshot_out.close()  # the child has its copy; EOF when it exits
        self._snapshots = _FrameReader(snapshot_in)

    def _drain(self) -> None:
        for kind, item in self._snapshots.items():
            if kind == "snapshot":
                self._latest = item
            else:
                self._error = str(item)

    def latest(self) -> Snapshot | None:
        self._drain()
        return self._latest

    def send(self, command: OperatorCommand) -> None:
        self._commands.put(command)

    def alive(self) -> bool:
        return self.process.is_alive()

    def error(self) -> str:
        self._drain()
        if self._error:
            return self._error
        code = self.process.exitcode
        if code is None or self._closing or code == 0:
            return ""
        return (f"engine process died (signal {-code})" if code < 0
                else f"engine process exited with code {code}")

    def close(self, timeout_s: float = 2.0) -> None:
        self._closing = True
        if self.process.is_alive():
            try:
                self._commands.put(OperatorCommand("quit"))
            except (OSError, ValueError):
                pass
            self.process.join(timeout_s)
        if self.process.is_alive():
            self.process.terminate()
            self.process.join(1.0)
        if self.process.is_alive():  # stuck where SIGTERM's handler cannot run
            self.process.kill()
            self.process.join(1.0)


def start_engine(profile: Profile, *, transport: str = "process", seed: int | None = None,
                 record: str | Path | None = None, viewer: bool = False) -> EngineHandle:
    """Start a real-time engine for the UI.

    Args:
        profile: the validated profile.
        transport: ``"process"`` (its own OS process) or ``"inline"`` (a thread here).
        seed: session seed. record: MCAP path (None = no recording).
        viewer: also open the backend's viewer (MuJoCo's passive viewer) in the engine.
    """
    if transport == "process":
        return ProcessEngine(profile, seed=seed, record=record, viewer=viewer)
    if transport == "inline":
        return InlineEngine(Session(profile, seed=seed, record=record, realtime=True), viewer)
    raise EngineError(f"unknown engine transport {transport!r}; transports: process, inline")
