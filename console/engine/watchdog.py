"""The loop's watchdog: a thread that sees a hang while the hung call has not returned.

The loop marks, at almost no cost (attribute stores), the plugin call it is in
(``Watchdog.call = (who, method, t0)``, ``Session._call``), the tick's stage
(``Watchdog.stage``) and each tick's end (``Watchdog.done``, ``perf_counter`` s). The
watchdog's thread wakes every ``min(timeout_s / 4, WAKE_MAX_S)``; when no tick has ended
for ``timeout_s`` it latches PLUGIN_FAULT naming the call and the stage, and commands the
backend to hold (``RobotBackend.hold()``) — neither waits for the loop. The event goes to
``pending``, a queue the loop thread (or ``Session.close``) drains into the recording.

A loop thread kept from its CPU (runnable, waiting on the run queue: the machine ran
other work) is stalled, not hung: the run-queue delay the kernel accounts to it
(``/proc/self/task/<tid>/schedstat``) does not count against ``timeout_s``, as
``Session._overran`` does not blame a plugin for it either. Nor is a loop still in its own
pacing sleep (``pacing``) past the deadline it asked for: on a virtual machine whose host
takes the loop's CPU away (steal time; pauses of ≈ 100 ms measured here) that sleep's timer
cannot fire, and the kernel accounts no run-queue delay for it.

``run_watched`` runs a real-time loop in a daemon thread so its caller returns
``EXIT_GRACE_S`` after a latch even when the hung call never returns.
"""

from __future__ import annotations

import collections
import contextlib
import os
import threading
import time
from collections.abc import Callable
from typing import Any

from console.engine.guard import raised
from console.types import Status

WAKE_MAX_S = 0.005
"""The watchdog thread's longest sleep between checks (s)."""
EXIT_GRACE_S = 0.5
"""How long ``run_watched`` waits, after a latch, for a loop that has not come back (s)."""

_clock = time.perf_counter


class Watchdog:
    """Judges, from its own thread, whether the loop still completes ticks.

    Args:
        timeout_s: no tick completed for this long (s, wall time less run-queue delay) is
            a hang.
        on_hang: called from the watchdog's thread with the reason, once (latching).
    """

    def __init__(self, timeout_s: float, on_hang: Callable[[str], None]) -> None:
        self.timeout_s = float(timeout_s)
        self.call: tuple[str, Callable, float] | None = None
        self.stage = ""
        self.done = 0.0
        """``perf_counter`` time (s) the loop last showed life: a tick ended, or its pacing
        sleep ended."""
        self.pacing = False
        """The loop is in its own sleep to the next deadline (never a hang: see ``_watch``)."""
        self.armed = False
        self.latched_at: float | None = None
        """``perf_counter`` time (s) of the watchdog's latch (None: none yet)."""
        self.alarm: threading.Event | None = None
        """Set at the latch (``run_watched`` waits on it, without polling)."""
        self.pending: collections.deque[dict[str, Any]] = collections.deque()
        """Events for the recording, appended here, drained by the loop's thread."""
        self._on_hang = on_hang
        self._quit = threading.Lock()  # held while the thread runs; released: stop
        self._thread: threading.Thread | None = None
        self._schedstat = ""
        self._sched: tuple | None = None  # the loop thread's (cores, policy, param)

    def start(self) -> None:
        """Start the watchdog's thread (a daemon; idempotent)."""
        if self._thread is None:
            self._quit.acquire()
            self._thread = threading.Thread(target=self._watch, name="teleop-watchdog",
                                            daemon=True)
            self._thread.start()

    def stop(self) -> None:
        """Stop the thread (idempotent)."""
        thread, self._thread = self._thread, None
        self.armed = False
        if thread is not None:
            self._quit.release()
            thread.join(1.0)

    def arm(self) -> None:
        """Start judging the calling thread's loop (call it from the loop's thread). The
        watchdog's thread then takes the loop thread's scheduling policy (``SCHED_FIFO``
        where the loop has it) on the cores the loop does not use: a thread of the loop's
        process preempted while it holds the GIL would delay the loop itself."""
        self._schedstat = f"/proc/self/task/{threading.get_native_id()}/schedstat"
        with contextlib.suppress(OSError, AttributeError):
            self._sched = (os.sched_getaffinity(0), os.sched_getscheduler(0),
                           os.sched_getparam(0))
        self.call = None
        self.done = _clock()
        self.armed = True

    def disarm(self) -> None:
        """Stop judging (the loop has ended)."""
        self.armed = False

    def _loop_times(self) -> tuple[float, float]:
        """The loop thread's CPU time and run-queue wait so far (s; 0, 0 where the kernel
        does not say)."""
        try:
            with open(self._schedstat, "rb") as f:
                cpu, delay = f.read().split()[:2]
            return int(cpu) * 1e-9, int(delay) * 1e-9
        except (OSError, ValueError):
            return 0.0, 0.0

    def _loop_runnable(self) -> bool:
        """The loop thread is running or waiting for a CPU now (state R): a wait under
        way is not in the run-queue delay yet."""
        try:
            with open(self._schedstat.replace("schedstat", "stat"), "rb") as f:
                return f.read().rpartition(b")")[2].split()[0] == b"R"
        except (OSError, IndexError):
            return False

    def _follow_loop(self, mine: set[int]) -> None:
        """Take the loop thread's policy, off its cores (see ``arm``)."""
        sched, self._sched = self._sched, None
        if sched is None:
            return
        with contextlib.suppress(OSError, AttributeError, TypeError):
            cores, policy, param = sched
            os.sched_setaffinity(0, (mine - cores) or mine)
            os.sched_setscheduler(0, policy, param)

    def _watch(self) -> None:
        mine: set[int] = set()
        with contextlib.suppress(OSError, AttributeError):
            mine = os.sched_getaffinity(0)
        wake = min(self.timeout_s / 4, WAKE_MAX_S)
        seen, cpu0, delay0 = -1.0, 0.0, 0.0
        while not self._quit.acquire(timeout=wake):  # (a C call: cheaper than an Event)
            if not self.armed or self.latched_at is not None:
                continue
            if self._sched is not None:
                self._follow_loop(mine)
            if self.pacing:  # read before ``done``: the loop writes them in the other order
                continue  # asleep to a deadline ≤ 1 period away: late only if its CPU was gone
            now = _clock()
            done = self.done
            if now - done <= wake:
                continue  # on time (no file read: this thread holds the GIL briefly)
            if done != seen:  # late: the run-queue delay is counted from here
                seen, (cpu0, delay0) = done, self._loop_times()
                continue
            if now - done <= self.timeout_s:
                continue
            cpu, delay = self._loop_times()
            if now - done - (delay - delay0) <= self.timeout_s or (
                    cpu - cpu0 <= self.timeout_s and self._loop_runnable()):
                continue  # kept from the CPU: a stall (the loop counts it when it returns)
            self.latched_at = now
            try:
                self._on_hang(self._reason(now, done))
            finally:  # whatever the hold did, the caller of run_watched must hear of it
                if self.alarm is not None:
                    self.alarm.set()
        self._quit.release()  # taken to stop: free for the next start()

    def _reason(self, now: float, done: float) -> str:
        """What hung, where, for how long."""
        call, stage = self.call, self.stage or "between ticks"
        if call is None:
            return (f"the loop hung ≥ {(now - done) * 1e3:.0f} ms in {stage} (no tick ended "
                    f"for > {self.timeout_s * 1e3:.1f} ms; watchdog)")
        who, fn, t0 = call  # who: the session's label of the plugin ("mapper incremental")
        method = getattr(fn, "__name__", "?")
        return (f"{who}: {method}() hung ≥ {(now - t0) * 1e3:.0f} ms (stage {stage}; "
                f"no tick ended for > {self.timeout_s * 1e3:.1f} ms; watchdog)")


def latch_and_hold(session: Any, reason: str) -> None:
    """The watchdog's action (its thread): latch PLUGIN_FAULT with the ramp at zero, hold
    the backend (a raising ``hold`` is itself recorded), queue the event."""
    session.governor.hold(Status.PLUGIN_FAULT, reason)
    event: dict[str, Any] = {"reason": reason, "watchdog": True,
                             "at_ns": time.monotonic_ns()}
    t0 = _clock()
    try:
        session.backend.hold()
        event["hold"] = "ok"
    except BaseException as exc:  # a plugin's SystemExit too: this thread must go on
        event["hold"] = raised(exc)
    event["hold_ms"] = (_clock() - t0) * 1e3
    session.watchdog.pending.append(event)


def run_watched(session: Any, until: Callable[[], bool]) -> None:
    """``session.run_realtime(until)`` in a daemon thread; returns when the loop ends, or
    ``EXIT_GRACE_S`` after the watchdog latched while the loop has not come back (the
    session is then ``abandoned``: the loop ends when its call returns, if ever).

    Raises:
        what the loop raised (unless abandoned); an exception in the caller (Ctrl-C) asks
        the loop to end and waits for it up to ``EXIT_GRACE_S`` first.
    """
    ended, wake = threading.Event(), threading.Event()  # wake: the loop ended, or a latch
    errors: list[BaseException] = []
    wd = session.watchdog
    wd.alarm = wake

    def loop() -> None:
        session.loop_thread = threading.get_ident()
        try:
            session.run_realtime(until=lambda: session.abandoned or until())
        except BaseException as exc:  # handed to the caller's thread
            if not session.abandoned:
                errors.append(exc)
        finally:
            ended.set()
            wake.set()

    thread = threading.Thread(target=loop, name="teleop-loop", daemon=True)
    thread.start()
    try:  # no polling: another thread waking in the loop's process may delay it (GIL)
        if wd.latched_at is None:
            wake.wait()  # the loop ended, or the watchdog latched
        latched = wd.latched_at
        if latched is not None and not ended.wait(max(latched + EXIT_GRACE_S - _clock(), 0)):
            session.abandoned = True
    except BaseException:
        session.abandoned = True
        ended.wait(EXIT_GRACE_S)
        raise
    finally:
        wd.alarm = None
    if errors:
        raise errors[0]


def drain_events(session: Any) -> None:
    """Move the watchdog's pending events into the session's events and recording (the
    loop's thread, or ``close`` once the loop is stopped or left behind)."""
    pending = session.watchdog.pending
    while pending:
        event = pending.popleft()
        back, session._hang_returned = session._hang_returned, ""
        if back:  # the hung call came back: what it told, in the same event
            event["returned"] = back.removeprefix("; ")
            session.governor.reasons[Status.PLUGIN_FAULT] = event["reason"] + back
        hold = "" if event["hold"] == "ok" else f"; backend.hold() {event['hold']}"
        session.events.append(f"PLUGIN_FAULT: {event['reason']}{hold}{back}")
        session._fault_said = True
        session._log_event("plugin_fault", event)
