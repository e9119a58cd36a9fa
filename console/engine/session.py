"""The fixed-rate control loop (DESIGN.md §3).

``Session`` builds the plugins a profile names and runs ticks: read the newest sample of
each source (never blocking), update the mode FSM, map, govern, send, step, read the
state, score the task, feed back, record. Headless runs use simulated time
(``now = tick · period``) and are deterministic for a seed; real-time runs pace the loop
on absolute deadlines of ``time.monotonic_ns``. Between ticks the session applies the
operator's commands (``apply``, a table by ``CommandKind``).
"""

from __future__ import annotations

import collections
import dataclasses
import math
import os
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

try:  # the thread's CPU time and context switches (Linux): hangs told from stalls
    from resource import RUSAGE_THREAD, getrusage
except ImportError:  # pragma: no cover - not Linux
    RUSAGE_THREAD = None  # type: ignore[misc, assignment]

from console.engine.commands import CommandKind, OperatorCommand
from console.engine.eventlog import EventLog
from console.engine.guard import (
    Guarded,
    SignalMark,
    construct,
    is_shutdown,
    label,
    raised,
    signals_seen,
    wrong_type,
)
from console.engine.loop import Loop
from console.engine.outputs import RING, Outputs
from console.engine.peaks import PeakHold
from console.engine.realtime import IdleLatencyRequest
from console.engine.sinks import log_other_sinks
from console.engine.validity import Validity
from console.engine.watchdog import Watchdog, drain_events, latch_and_hold, run_watched
from console.errors import ConsoleError, EngineError
from console.interfaces import InputSource, Mapper, PluginContext, Task
from console.modes import ModeMachine
from console.plugins import Registry
from console.plugins import registry as load_registry
from console.profiles import Profile, user_dir
from console.recording.scene import scene_entities
from console.safety import Governor
from console.scales import ratio_notation
from console.types import (
    Command,
    DeadlineMiss,
    Feedback,
    Limits,
    Mode,
    ModeEvent,
    RobotState,
    SafetyStatus,
    Sample,
    Status,
    TaskStatus,
    TaskView,
    TrialResult,
)

_clock = time.perf_counter  # the plugin-call timer (s), bound once: the tick times 8 calls

MISS_RING = 64
"""Missed deadlines kept with their timing (``Session.misses``, ``Snapshot.recent_misses``)."""
SHARED_HANG_FLOOR_S = 0.25
"""Engines sharing their process (headless, inline) call a plugin hung only past this:
there the GIL and the host delay calls by more than a real-time deadline."""
_MODES = tuple(Mode)
STAGES = ("inputs", "fsm", "mapper", "governor", "backend", "task", "record")
"""The tick's stages, in order (``Session.stage_ns``)."""


class LoopAbandoned(BaseException):  # noqa: N818 - not an error: the loop's way out
    """Ends the loop's thread of an abandoned session when its hung call returns."""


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


class Session(Guarded, Outputs, Loop):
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
        core: the CPU core a real-time loop takes (None: ``loop_core``'s choice); the
            recording's writer keeps off it.
        foxglove: (host, port): the recording's writer process also serves every message
            live through foxglove-sdk's WebSocket server (with no ``record``, streaming
            only); None: off.
    """

    def __init__(self, profile: Profile, *, seed: int | None = None,
                 record: str | Path | None = None, realtime: bool = False,
                 stage_timing: bool = False, plugins_dir: str | Path | None = None,
                 own_process: bool = False, recorded: Mapping[str, bytes] | None = None,
                 core: int | None = None, overwrite: bool = False,
                 registry: Registry | None = None,
                 foxglove: tuple[str, int] | None = None) -> None:
        self.profile = profile
        self.foxglove = foxglove
        self.registry = registry or load_registry(plugins_dir or profile.plugins_dir)
        self.seed = int(profile.engine["seed"] if seed is None else seed)
        self.period_s = float(profile.engine["period_s"])
        self.period_ns = int(round(self.period_s * 1e9))
        self.realtime = realtime
        self.hang_s = profile.safety.plugin_timeout_s if own_process else max(
            profile.safety.plugin_timeout_s, SHARED_HANG_FLOOR_S)
        watch_s = profile.safety.watchdog_s or 2 * self.period_s + profile.safety.plugin_timeout_s
        self.watchdog = Watchdog(watch_s if own_process else max(watch_s, SHARED_HANG_FLOOR_S),
                                 lambda reason: latch_and_hold(self, reason))
        self.abandoned = False
        """A latched loop that did not come back was left behind (``run_watched``): when
        its call returns, the loop ends there (``LoopAbandoned``), recording nothing."""
        self.loop_thread: int | None = None
        """``threading.get_ident()`` of the thread ``run_watched`` runs the loop in."""
        effective = profile.effective()
        base = PluginContext(seed=self.seed, period_s=self.period_s, user_dir=user_dir(),
                             profile_name=profile.name, profile=effective,
                             profile_path=profile.path, recorded=recorded)
        make = lambda kind, spec, role: construct(  # noqa: E731
            self.registry.get(kind, spec.plugin), kind, role, spec.options,
            replace(base, role=role))
        self.sources: dict[str, InputSource] = {
            role: make("input", spec, role) for role, spec in profile.inputs.items()}
        self.mapper: Mapper = make("mapper", profile.mapper, "mapper")
        self.backend = make("backend", profile.backend, "backend")
        self.task: Task = make("task", profile.task, "task")
        self.sinks = {role: make("feedback", spec, role) for role, spec in profile.feedback.items()}
        # who each plugin is in fault lines (built once: the tick names them every time)
        self._who: dict[int, str] = {
            id(self.mapper): label("mapper", "mapper", self.mapper),
            id(self.backend): label("backend", "backend", self.backend),
            id(self.task): label("task", "task", self.task),
            **{id(src): label("input", role, src) for role, src in self.sources.items()},
            **{id(sink): label("feedback", role, sink) for role, sink in self.sinks.items()}}
        self._input_names = {role: self._name(src) for role, src in self.sources.items()}
        self._make = make
        self.validity = Validity(profile.safety.valid_resume_s)
        """INVALID_INPUT episodes and rejected samples per source (``rejected``)."""
        self._reanchor = False  # an invalid episode closed this tick: re-anchor first
        self._signals = SignalMark()
        self.fsm = ModeMachine()
        self.governor: Governor | None = None
        self.state: RobotState | None = None
        self.safety = SafetyStatus()
        self.latest: dict[str, Sample] = {}
        self.vibration = (0.0, 0.0, 0.0)
        """The first feedback sink's output (Hz per axis of ``B``); all: ``feedback``."""
        self.feedback: dict[str, tuple[float, float, float]] = dict.fromkeys(
            self.sinks, (0.0, 0.0, 0.0))
        """Each feedback sink's latest output by role (Hz per axis of ``B``)."""
        self.keyboard = False
        self._kb: tuple[InputSource, Mapper] | None = None
        self.ticks = 0
        self.now_ns = 0
        self.trial = 0
        self.trial_running = False
        self.results: list[tuple[str, TrialResult]] = []
        self.t0_ns: int | None = None
        """Engine time of the first tick (session time 0 of the log)."""
        self.events = EventLog(self._session_s)
        self.peaks = PeakHold()
        """|F| peaks of the last 2 s (``Snapshot.force_peak``)."""
        self.safety_events: collections.Counter[str] = collections.Counter()
        self.stale_reason = ""
        """Why the input went stale, the first time a source said why: the problems of the
        sources then (``report``'s ``stale_input_reason``)."""
        self.tick_ns = np.zeros(RING, dtype=np.int64)
        self.deadline_misses = 0
        self.misses: collections.deque[DeadlineMiss] = collections.deque(maxlen=MISS_RING)
        self.stalls = 0
        """Plugin calls past ``hang_s`` that were the machine's, not the plugin's."""
        self._tick_usage: Any = None  # the loop thread's rusage at this tick's start
        self._tick_sched: bytes | None = None  # ... its schedstat then (``_queued_s``)
        self._sched_fd: int | None = None  # the loop thread's schedstat, open (run_realtime)
        self._fault_said = False  # PLUGIN_FAULT's event line is in ``events`` already
        self._hang_returned = ""  # what a call the watchdog latched on told when it returned
        self._stall_run = 0  # stalls in the events' last line
        self.stage_ns: dict[str, int] | None = None
        if stage_timing:
            self.stage_ns = dict.fromkeys(STAGES, 0)
            for name, attr in zip(STAGES, ("_inputs", "_fsm", "_map", "_govern", "_robot",
                                           "_feed", "_record"), strict=True):
                setattr(self, attr, self._timed(name, getattr(self, attr)))
        self._stale = True
        self._events_origin = "device"  # where this tick's mode events came from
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
        self._scene: list | None = None  # the /scene entities last recorded
        self._idle_request: IdleLatencyRequest | None = None
        self._claimed: tuple[int, int, Any, set[int]] | None = None  # (``claim_loop_thread``)
        self.core = core
        """The real-time loop's core (None: ``loop_core``'s, once it is needed)."""
        self._handlers: dict[str, Callable[[Any], None]] = {  # CommandKind -> handler
            CommandKind.ESTOP: self._estop, CommandKind.RECOVER: self._recover,
            CommandKind.TRIAL: self._toggle_trial, CommandKind.SET_SCALE: self._set_scale,
            CommandKind.CLUTCH: self._clutch, CommandKind.MODE_EVENT: self._mode_event,
            CommandKind.KEYBOARD: self._keyboard, CommandKind.KEY: self._key}

    # ------------------------------------------------------------------ lifecycle

    def open(self) -> None:
        """Open every plugin and the recording; home the robot."""
        if self._opened:
            return
        self._opened = True
        self._signals.on()
        backend = self.backend
        self._setup(backend, backend.open)
        limits = self._setup(backend, backend.limits, expect=Limits)
        self.governor = Governor(self.profile.safety, limits, self._jacobian,
                                 period_s=self.period_s)
        self.watchdog.start()
        self._workspace = None if limits.workspace_min.size != 3 else (
            tuple(float(x) for x in limits.workspace_min),
            tuple(float(x) for x in limits.workspace_max))
        for plugin in [*self.sources.values(), *self.sinks.values()]:
            self._setup(plugin, plugin.open)
        if self.record_path is not None or self.foxglove:
            self._open_recording()
        setup = self._setup(self.task, self.task.reset, self._trial_rng())
        self.state = self._setup(backend, backend.home, setup, expect=RobotState)
        self._homed_at = self.ticks
        self._setup(self.mapper, self.mapper.reset, self.state)
        if self.recorder is not None:
            self._log_mode_state(self.fsm.mode)
            self._log_scene(opening=True)
        self._hook("session_started", session=self)

    def close(self) -> None:
        """Stop the robot, close plugins, finish the recording, give the loop's core its
        idle states back and the loop's thread its scheduling (idempotent)."""
        if self._idle_request is not None:
            self._idle_request.release()
            self._idle_request = None
        self.restore_loop_thread()
        if not self._opened:
            return
        self._opened = False
        if self.trial_running:
            self.stop_trial()
        self.watchdog.stop()
        drain_events(self)
        if self.safety_events.get(Status.STALE_INPUT.name):
            self._note_stale_reason()  # the sources' last word, before they close
        self._command_zero()
        for plugin in [*self.sources.values(), *self.sinks.values(), self.backend,
                       *(self._kb or ())[:1]]:
            self._close_plugin(plugin)  # closing must finish the others and the recording
        self._log_event("session_end", {"rejected_samples": dict(self.validity.rejected)})
        if self.recorder is not None:
            self.recorder.close(complete=True)
        self._hook("session_finished", session=self, results=[r for _, r in self.results])
        self._signals.off()

    def _command_zero(self) -> None:
        """Send the backend a zero twist (the gripper as it was) and record it as the last
        ``/command/governed``, at the next tick's time, so a session stopped mid-motion ends
        commanding no motion."""
        if self.governor is None:
            return
        zero = Command(np.zeros(6), self._gripper_out)
        self._call(self._name(self.backend), self.backend.send, zero)
        if self.recorder is not None:
            self.recorder.log("/command/governed", self.now_ns + self.period_ns, {
                "twist": zero.twist, "gripper": zero.gripper, "code": self.safety.code.name})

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
            setup = self._call(self._name(self.task), self.task.reset, self._trial_rng())
            if setup is not None:
                self.state = self._call(self._name(self.backend), self.backend.home, setup,
                                        fallback=self.state, expect=RobotState)
            self._homed_at = self.ticks
            self._log_scene()
        self.trial += 1
        self.fsm.reset()
        self.governor.reset_motion()
        assert self.state is not None
        self._call(self._name(self.mapper), self.mapper.reset, self.state)
        self.trial_running = True
        self.task_done = False
        self._log_event("trial_start", {"trial": self.trial})

    def stop_trial(self) -> TrialResult:
        """End the running trial and keep its result: failed (``success`` False) when the
        task's ``result()`` fails or a PLUGIN_FAULT is latched."""
        result = self._trial_result()
        if self.trial_running:
            self.trial_running = False
            rec = self.recorder
            if rec is not None and not self.realtime and rec.sync():  # no deadline here
                self._fault(f"recording failed: {rec.error}")  # as a real-time tick would
            if rec is not None and rec.error and result.success:
                result = dataclasses.replace(result, success=False)  # not a clean trial
            scale = self._scale_label()
            self.results.append((scale, result))
            self._log_event("trial_stop", {"trial": self.trial,
                                           "rejected_samples": dict(self.validity.rejected)})
            if self.recorder is not None:
                notation = ratio_notation(type(self.mapper).scale_specs)
                self.recorder.log("/trial/result", self.now_ns,
                                  {"trial": self.trial, "scale": scale,
                                   **({"scale_notation": notation} if notation else {}),
                                   **result.to_dict()})
        return result

    # ------------------------------------------------------------------ the tick

    def _call(self, who: str, fn: Callable, *args: Any, fallback: Any = None,
              expect: type | tuple[type, ...] | None = None) -> Any:
        """Run a plugin method, ``who`` naming its plugin (``guard.label``). Whatever it
        raises (``BaseException`` too: a plugin's own ``SystemExit`` or
        ``KeyboardInterrupt``; a real SIGINT's passes through), a result that is not an
        ``expect``, or a hang latches PLUGIN_FAULT naming plugin and method; ``fallback``
        is returned instead. The watchdog sees the call while it runs."""
        before = signals_seen()
        wd = self.watchdog
        t0 = _clock()
        wd.call = (who, fn, t0)  # what the watchdog names if the call hangs
        try:
            out = fn(*args)
        except BaseException as exc:
            wd.call = None
            if self.abandoned:
                self._stop_if_abandoned()
            if is_shutdown(exc, before):
                raise
            self._fault(f"{who}: {fn.__name__}() {raised(exc)}")
            return fallback
        wd.call = None
        if self.abandoned:
            self._stop_if_abandoned()
        elapsed = _clock() - t0
        if elapsed > self.hang_s:
            self._overran(f"{who}: {fn.__name__}()", elapsed)
        if expect is not None and not isinstance(out, expect):
            self._fault(f"{who}: {fn.__name__}() {wrong_type(out, expect)}")
            return fallback
        return out

    def _overran(self, who: str, elapsed: float) -> None:
        """A call took longer than ``hang_s``: a hang (PLUGIN_FAULT), unless the thread
        was kept from its CPU. In a real-time loop the thread's usage and run-queue wait
        (schedstat) since the tick's start tell: a call whose time less that wait is within
        ``hang_s`` waited for a CPU, and one that neither slept (no voluntary context
        switch) nor ran on the CPU for ``hang_s`` spent it on a virtual CPU the host had
        stopped (with paravirtual steal accounting, steal time is not the thread's CPU
        time); that stall is recorded, and counted in ``stalls``, but blames no plugin. A
        call that slept past ``hang_s`` is a hang however loaded the machine is. After a
        watchdog latch, what the call tells when it returns goes into the watchdog's one
        event (``drain_events``)."""
        at_start = self._tick_usage
        why, stalled, cpu_s = "", False, 0.0
        if at_start is not None:
            now = getrusage(RUSAGE_THREAD)
            cpu_s = (now.ru_utime + now.ru_stime) - (at_start.ru_utime + at_start.ru_stime)
            waits = now.ru_nvcsw - at_start.ru_nvcsw
            queued_s = self._queued_s()
            why = (f"; since the tick began {cpu_s * 1e3:.1f} ms on the CPU and "
                   f"{waits} voluntary context switch{'es' * (waits != 1)}, "
                   f"{queued_s * 1e3:.1f} ms waiting for a CPU")
            stalled = elapsed - queued_s <= self.hang_s or (waits == 0 and cpu_s <= self.hang_s)
        if self.watchdog.latched_at is not None:  # it latched first, naming the call
            if not self._hang_returned:
                self._hang_returned = f"; the call returned after {elapsed * 1e3:.1f} ms{why}"
            return
        if stalled:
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

    def _stop_if_abandoned(self) -> None:
        """On the loop's thread of an abandoned session (``run_watched`` left it behind in
        a hung call and closed the session): end the loop here, recording nothing more.

        Raises:
            LoopAbandoned: on that thread (``run_watched`` expects it).
        """
        if threading.get_ident() == self.loop_thread:
            raise LoopAbandoned(f"{self.profile.name}: the loop was left behind")

    def _queued_s(self) -> float:
        """The loop thread's run-queue wait since the tick began (s; 0 where unknown)."""
        fd, at_start = self._sched_fd, self._tick_sched
        if fd is None or at_start is None:
            return 0.0
        try:
            return (int(os.pread(fd, 64, 0).split()[1]) - int(at_start.split()[1])) * 1e-9
        except (OSError, ValueError, IndexError):
            return 0.0

    def _session_s(self) -> float:
        """Session time (s since the first tick; 0 before it)."""
        return 0.0 if self.t0_ns is None else max(0, self.now_ns - self.t0_ns) * 1e-9

    def _note_stale_reason(self) -> None:
        """Keep why the input is stale: the sources' problems, a named error over a bare
        "not connected" (a device's first connect may still be under way)."""
        why = self.source_problems()
        if why and (not self.stale_reason or ("not connected" in self.stale_reason
                                              and "not connected" not in why)):
            self.stale_reason = why

    def _fault(self, reason: str) -> None:
        """Latch PLUGIN_FAULT: the first fault is one event line and one recorded event."""
        assert self.governor is not None
        if Status.PLUGIN_FAULT not in self.governor.latched:
            origin = "recording" if reason.startswith("recording") else "engine"
            self.events.append(f"PLUGIN_FAULT: {reason}", origin)
            self._fault_said = True  # (``_count_safety`` adds no second line)
            self._log_event("plugin_fault", {"reason": reason})
        self.governor.latch(Status.PLUGIN_FAULT, reason)

    def tick(self, now_ns: int, dt_s: float | None = None) -> None:
        """One control period at engine time ``now_ns``: the ``STAGES`` in order.
        ``dt_s``: the time since the previous tick began (s; real time), which the governor
        limits acceleration over (None: the period)."""
        assert self.governor is not None and self.state is not None
        t_start = time.perf_counter_ns()
        wd = self.watchdog
        if wd.pending:
            drain_events(self)
        self.now_ns = now_ns
        if self.t0_ns is None:
            self.t0_ns = now_ns
        state, dt = self.state, self.period_s
        wd.stage = "inputs"
        events, age, problem = self._inputs(now_ns, state)
        wd.stage = "fsm"
        self._fsm(events, now_ns, age, state)
        wd.stage = "mapper"
        cmd, gripper = self._map(state, dt)
        wd.stage = "governor"
        governed = self._govern(cmd, gripper, state, dt_s or dt, age, problem)
        wd.stage = "backend"
        new_state = self._robot(governed, state, dt)
        self.peaks.add(now_ns, new_state.force)
        wd.stage = "task"
        self._feed(new_state, events)
        wd.stage = "record"
        self._record(now_ns, cmd, governed, new_state)
        wd.stage = ""
        t_end = time.perf_counter_ns()
        wd.done = t_end * 1e-9  # the watchdog's clock: perf_counter (s)
        self.tick_ns[self.ticks % RING] = t_end - t_start
        self.ticks += 1

    def _timed(self, name: str, stage: Callable) -> Callable:
        """``stage``, adding its cost (ns) to ``stage_ns[name]`` at each call."""
        acc = self.stage_ns
        assert acc is not None
        clock = time.perf_counter_ns

        def timed(*args: Any) -> Any:
            t0 = clock()
            try:
                return stage(*args)
            finally:
                acc[name] += clock() - t0

        return timed

    def _inputs(self, now_ns: int, state: RobotState) -> tuple[list[ModeEvent], float, str]:
        """Read every source (a simulated operator looks first): (mode events, input age
        (s), the last invalid sample's problem or "")."""
        view = None
        events: list[ModeEvent] = []
        sources = self.sources
        if self.keyboard and self._kb is not None:
            sources = {**sources, "keyboard": self._kb[0]}
        for role, src in sources.items():
            who = self._input_names[role]
            if type(src).observe is not InputSource.observe and self._call(
                    who, src.wants_view, now_ns, fallback=False):
                if view is None:  # a simulated operator looks: one view for all of them
                    view = self._call(self._name(self.task), self.task.view, state,
                                      expect=TaskView)
                    if view is not None:
                        # ``_value_`` is what ``.value`` returns, without its two calls
                        view = view.on_console(self.fsm.mode._value_, self._scales(),
                                               self.safety.code, self.trial)
                if view is not None:
                    self._call(who, src.observe, state, view)
            sample = self._call(who, src.read, now_ns, expect=(Sample, type(None)))
            if sample is None or sample is self.latest.get(role):
                continue
            if self.recorder is not None:  # with its gesture and truth
                self.recorder.log_sample(sample, now_ns)
            if sample.events:
                events.extend(sample.events)
                self._events_origin = ("key" if role == "keyboard" else "gesture"
                                       if sample.gesture is not None else "device")
            self._judge(role, src, sample, now_ns)
        self._close_episodes(now_ns)
        return events, self._input_age(now_ns, sources), self.validity.problem()

    def _fsm(self, events: list[ModeEvent], now_ns: int, age: float, state: RobotState) -> None:
        """The mode FSM takes the events; a source that is fresh again re-anchors."""
        self._apply_events(events, now_ns, self._events_origin)
        stale = not math.isfinite(age) or age > self.profile.safety.input_timeout_s
        if (self._stale and not stale) or self._reanchor:  # reacquired, or valid again
            mapper = self._kb[1] if (self.keyboard and self._kb) else self.mapper
            self._call(self._name(mapper), mapper.reset, state)
            self._reanchor = False
        self._stale = stale

    def _map(self, state: RobotState, dt: float) -> tuple[Command, float]:
        """The mapper's command (hold when it fails) and the gripper it asks for (0-1)."""
        mapper = self._kb[1] if (self.keyboard and self._kb) else self.mapper
        samples = self.latest
        if mapper is not self.mapper:  # keyboard driving: the keyboard's sample only
            samples = {k: v for k, v in self.latest.items() if k == "keyboard"}
        who = self._name(mapper)
        cmd = self._call(who, mapper.map, samples, self.fsm.mode, state, dt)
        if not _valid_command(cmd):
            if cmd is not None:
                self._fault(f"{who}: map() returned garbage: {cmd!r:.80}")
            cmd = Command.hold()
        elif self._implausible(who, cmd.twist):
            cmd = Command.hold()
        gripper = self.fsm.gripper if cmd.gripper is None else min(max(float(cmd.gripper), 0.0),
                                                                   1.0)
        return cmd, gripper

    def _govern(self, cmd: Command, gripper: float, state: RobotState, dt: float, age: float,
                problem: str) -> Command:
        """The governed command; a latched stop leaves the gripper as it was."""
        assert self.governor is not None  # made by open()
        twist, self.safety = self.governor.govern(cmd.twist, state, dt, input_age_s=age,
                                                  input_problem=problem)
        if self.safety.latched:
            gripper = self._gripper_out
        self._gripper_out = gripper
        self._count_safety(self.now_ns)
        return Command(twist, gripper)

    def _robot(self, governed: Command, state: RobotState, dt: float) -> RobotState:
        """Send, step, and read the robot; the previous state when the backend fails."""
        who = self._name(self.backend)
        self._call(who, self.backend.send, governed)
        self._call(who, self.backend.step, dt)
        new_state = self._call(who, self.backend.state, fallback=state, expect=RobotState)
        self.state = new_state
        return new_state

    def _feed(self, new_state: RobotState, events: list[ModeEvent]) -> None:
        """Score the running trial; feed the wrench back."""
        if self.trial_running:
            status = self._call(self._name(self.task), self.task.update, new_state, self.safety,
                                events, expect=TaskStatus)
            if status is not None and status.done:
                self.task_done = True
        for role, sink in self.sinks.items():
            fb = self._call(self._name(sink), sink.feed, new_state.force, new_state.torque,
                            self.safety, expect=Feedback)
            if fb is not None:
                x, y, z = (float(v) for v in fb.vibration_hz)
                self.feedback[role] = (x, y, z)
        if self.feedback:
            self.vibration = next(iter(self.feedback.values()))

    def _record(self, now_ns: int, cmd: Command, governed: Command,
                new_state: RobotState) -> None:
        """The per-tick channels as one record; /tf every 10th tick. A failed recording
        holds the robot."""
        rec = self.recorder
        if rec is not None:
            if self.ticks % 10:
                rec.log_tick(now_ns, cmd, governed, self.safety.code, new_state,
                             self.vibration if self.sinks else None)
            else:  # /tf with the arm's links and the operator's frames
                rec.log_tick(now_ns, cmd, governed, self.safety.code, new_state,
                             self.vibration if self.sinks else None, True,
                             self._call(self._name(self.backend), self.backend.frames,
                                        new_state, expect=Mapping),
                             self._call(self._name(self.mapper), self.mapper.frames,
                                        expect=Mapping))
            if len(self.feedback) > 1:
                log_other_sinks(rec, now_ns, self.feedback)
            if rec.error and self.governor is not None \
                    and Status.PLUGIN_FAULT not in self.governor.latched:
                self._fault(f"recording failed: {rec.error}")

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

    def _apply_events(self, events: list[ModeEvent], now_ns: int, origin: str = "key") -> None:
        """Mode events from ``origin`` (a ``LOG_ORIGINS`` name) into the FSM."""
        for ev in events:
            tr = self.fsm.handle(ev, now_ns)
            if tr is None:
                continue
            self.events.append(f"{tr.event.value}: {tr.old.value} → {tr.new.value}", origin)
            if self.recorder is not None:
                self.recorder.log("/mode", now_ns, {"event": tr.event.value, "from": tr.old.value,
                                                    "to": tr.new.value,
                                                    "gripper": self.fsm.gripper})
                self._log_mode_state(tr.new)

    def _log_mode_state(self, mode: Mode) -> None:
        """``/mode/state``: the mode from now on (Foxglove's State Transitions panel)."""
        if self.recorder is not None:
            self.recorder.log("/mode/state", self.now_ns, {"mode": mode.value,
                                                           "index": _MODES.index(mode)})

    def _log_scene(self, opening: bool = False) -> None:
        """``/scene`` when the backend's shapes or the task's goal areas changed (after a
        home); a bad shape is one event line and no scene, never a fault. ``opening``: the
        session is opening (no tick yet), so the calls are ``_setup``'s, whose time is not
        judged (a loaded host's slow first ``scene()`` is no hang)."""
        if self.recorder is None or self.state is None:
            return
        if opening:
            shapes = self._setup(self.backend, self.backend.scene, expect=tuple)
            view = self._setup(self.task, self.task.view, self.state, expect=TaskView)
        else:
            shapes = self._call(self._name(self.backend), self.backend.scene, expect=tuple)
            view = self._call(self._name(self.task), self.task.view, self.state,
                              expect=TaskView)
        try:
            entities = scene_entities(shapes or (), view.goals if view is not None else {})
        except ValueError as exc:
            self.events.append(f"{self._name(self.backend)}: {exc}")
            return
        if entities != self._scene:
            self._scene = entities
            self.recorder.log("/scene", self.now_ns, {"entities": entities})

    def _count_safety(self, now_ns: int) -> None:
        """Count and show the statuses that became active (a PLUGIN_FAULT that ``_fault``
        or the watchdog's event already showed is not shown again); record ``/safety``."""
        active = self.safety.active
        if active == self._active_prev:
            return
        if self.watchdog.pending:  # a watchdog latch: its event line first
            drain_events(self)
        for code in active - self._active_prev:
            self.safety_events[code.name] += 1
            if code is Status.STALE_INPUT:
                self._note_stale_reason()
            if code is Status.PLUGIN_FAULT and self._fault_said:
                self._fault_said = False
                continue
            self.events.append(f"{code.name}: {self.safety.message}" if code is self.safety.code
                               else code.name, "governor")
        if self.recorder is not None:
            self.recorder.log("/safety", now_ns, {
                "code": self.safety.code.name, "active": sorted(c.name for c in active),
                "latched": sorted(c.name for c in {*self.safety.latched, *(
                self.governor.latched if self.governor is not None else ())}),
                "message": self.safety.message})
        self._active_prev = active

    # ------------------------------------------------------------------ commands

    def apply(self, command: OperatorCommand) -> None:
        """Apply an operator command (between ticks).

        Raises:
            EngineError: a kind the session has no handler for (``quit`` is the transport's).
        """
        assert self.governor is not None and self.state is not None
        kind, value = command.kind, command.value
        self._log_event("operator", {"command": str(kind), "value": repr(value)})
        handler = self._handlers.get(kind)
        if handler is None:
            raise EngineError(f"unknown operator command {str(kind)!r}")
        handler(value)

    def _estop(self, _: Any) -> None:
        assert self.governor is not None  # commands are served once the session is open
        self.governor.latch(Status.ESTOP, "operator e-stop")

    def _recover(self, _: Any) -> None:
        assert self.governor is not None and self.state is not None  # the session is open
        self.governor.recover()
        self.watchdog.latched_at = None  # it judges again
        self._fault_said = False
        self._hang_returned = ""
        self._call(self._name(self.mapper), self.mapper.reset, self.state)
        self.events.append("recover: latches cleared; robot held until new motion", "key")

    def _toggle_trial(self, _: Any) -> None:
        if self.trial_running:
            self.stop_trial()
            self.events.append(f"trial {self.trial} stopped by the operator", "key")
        else:
            self.start_trial()
            self.events.append(f"trial {self.trial} started", "key")

    def _clutch(self, _: Any) -> None:
        self._apply_events([ModeEvent.CLUTCH], self.now_ns)

    def _mode_event(self, value: str) -> None:
        self._apply_events([ModeEvent(value)], self.now_ns)

    def _keyboard(self, value: Any) -> None:
        self._set_keyboard(bool(value))

    def _key(self, value: Any) -> None:
        if self.keyboard and self._kb is not None:
            self._call(self._name(self._kb[0]), self._kb[0].key, str(value), self.now_ns)

    def between_ticks(self, commands: Iterable[OperatorCommand]) -> bool:
        """What a console's engine does after each tick: apply the operator's commands
        (a bad one goes to ``events``), then end a trial whose task is done. Replaying a
        console session repeats exactly this. True when a command was applied."""
        applied = False
        for cmd in commands:
            try:
                self.apply(cmd)
            except ConsoleError as exc:
                self.events.append(str(exc), "key")
            applied = True
        if self.task_done and self.trial_running:
            self.stop_trial()
            self.events.append(f"trial {self.trial} done: the task is complete", "engine")
        return applied

    # ------------------------------------------------------------------ loops

    def run(self, *, duration_s: float | None = None,
            stop: Callable[[], bool] | None = None, origin_ns: int = 0) -> None:
        """Run one trial to its end: task done, ``duration_s`` or ``max_trial_s`` (real
        time: wall seconds; else simulated), ``stop()`` (polled once per tick), or a latched
        PLUGIN_FAULT or ROBOT_FAULT once the robot has stopped. Real time: the loop runs in a
        thread of its own (``run_watched``), and this returns at most ``EXIT_GRACE_S`` after
        the watchdog latched even when the hung call never returns. Simulated: the first
        tick is at engine time ``origin_ns`` (a replay of a real-time recording: its first
        tick's time)."""
        limit_s = duration_s if duration_s is not None else self.profile.engine["max_trial_s"]
        limit_ticks = max(1, int(round(limit_s / self.period_s)))
        self.start_trial()
        if self.realtime:
            t_end = time.monotonic() + limit_s
            run_watched(self, lambda: self.task_done or self._fault_stopped() or (
                time.monotonic() >= t_end) or bool(stop and stop()))
        else:
            self.watchdog.arm()
            try:
                while not self.task_done and self.ticks < limit_ticks and not (
                        stop and stop()) and not self._fault_stopped():
                    self.tick(origin_ns + self.ticks * self.period_ns)
            finally:
                self.watchdog.disarm()
        self.stop_trial()

    def _fault_stopped(self) -> bool:
        """PLUGIN_FAULT or ROBOT_FAULT is latched, a tick has governed (and recorded) the
        latch, and the governed output is zero."""
        gov = self.governor
        assert gov is not None  # the session is open
        latched = self.safety.latched
        return (Status.PLUGIN_FAULT in latched or Status.ROBOT_FAULT in latched) \
            and not any(gov.previous)
