"""The real-time loop of a ``Session``: its thread's scheduling and the paced ticks.

``Loop`` is a part of ``Session`` (a mixin): ``claim_loop_thread`` gives the calling
thread the loop's core and priority, ``run_realtime`` ticks on absolute deadlines with the
watchdog armed and the governor given each tick's measured ``dt``.
"""

from __future__ import annotations

import contextlib
import gc
import os
import threading
import time
from collections.abc import Callable
from typing import Any

try:  # the thread's CPU time and context switches (Linux): hangs told from stalls
    from resource import RUSAGE_THREAD, getrusage
except ImportError:  # pragma: no cover - not Linux
    RUSAGE_THREAD = None  # type: ignore[misc, assignment]

from console.engine.realtime import IdleLatencyRequest, claim_core, claim_fifo, loop_core
from console.errors import EngineError
from console.types import DeadlineMiss


class Loop:
    """The session's real-time loop (see the module docstring)."""

    # what the loop reads of its Session (declared for the type checker)
    profile: Any
    events: Any
    watchdog: Any
    period_ns: int
    deadline_misses: int
    misses: Any
    core: int | None
    tick: Any
    _idle_request: IdleLatencyRequest | None
    _tick_usage: Any
    _claimed: tuple[int, int, Any, set[int]] | None  # (tid, policy, param, cores) before
    _tick_sched: bytes | None
    _sched_fd: int | None

    def claim_loop_thread(self, *, alone: bool = False) -> str:
        """Give the calling thread a real-time loop's scheduling; say what it got.

        The thread keeps to one CPU core, ``core`` (other processes, the UI's
        included, keep to the others) and asks for ``SCHED_FIFO`` at ``engine.rt_priority``, as
        ros2_control's controller manager does, so a wake-up at the deadline preempts
        whatever else the core runs. Without the privilege (``CAP_SYS_NICE`` or an
        ``rtprio`` limit) the loop keeps normal scheduling and the note says so; it is also
        added to the session's events. With ``alone`` (the process engine) every other
        thread of this process and of its child processes (the recording's writer, native
        library threads) moves to the remaining cores first, so the loop has its core to
        itself. While the session is open (until ``close()``) the core holds an
        ``IdleLatencyRequest`` of ``engine.rt_idle_latency_us`` (-1: none), and ``close()``
        gives the thread back the policy, priority and cores it had before the first claim
        (``restore_loop_thread``). Linux only; elsewhere nothing changes.
        """
        if self._claimed is None and hasattr(os, "sched_getscheduler"):
            self._claimed = (threading.get_native_id(), os.sched_getscheduler(0),
                             os.sched_getparam(0), os.sched_getaffinity(0))
        notes = []
        cores = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
        core = self._loop_core()
        if cores and core not in cores:
            raise EngineError(f"the loop's core {core} is not one of its thread's cores {cores}")
        others = [c for c in cores if c != core]
        latency = int(self.profile.engine["rt_idle_latency_us"])
        if cores and latency >= 0 and self._idle_request is None:
            # before the moves below, so its guard process moves with the other children
            self._idle_request = IdleLatencyRequest(core, latency)
        notes.append(claim_core(core, others, alone=alone))
        if self._idle_request is not None:
            notes.append(self._idle_request.note)
        notes.append(claim_fifo(int(self.profile.engine["rt_priority"])))
        notes = [n for n in notes if n]
        note = ", ".join(notes)
        if note:
            self.events.append(f"engine: {note}")
        return note

    def restore_loop_thread(self) -> None:
        """Give the thread ``claim_loop_thread`` claimed the scheduling policy, priority
        and cores it had before (from any thread; idempotent)."""
        claimed, self._claimed = self._claimed, None
        if claimed is None:
            return
        tid, policy, param, cores = claimed
        with contextlib.suppress(ProcessLookupError):  # that thread has ended: nothing to do
            os.sched_setscheduler(tid, policy, param)
            os.sched_setaffinity(tid, cores)

    def _loop_core(self) -> int:
        """``core``, or ``loop_core``'s choice among this thread's cores (kept in ``core``;
        -1 where the platform has no affinity)."""
        if self.core is None:
            if not hasattr(os, "sched_getaffinity"):
                return -1
            self.core = loop_core(os.sched_getaffinity(0))
        return self.core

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
        self.watchdog.arm()
        with contextlib.suppress(OSError, AttributeError):  # (``Session._queued_s``)
            self._sched_fd = os.open(
                f"/proc/self/task/{threading.get_native_id()}/schedstat", os.O_RDONLY)
        sched = self._sched_fd
        try:
            t0 = time.monotonic_ns()
            k = 0
            previous = 0  # the previous tick's start (ns)
            while not until():
                start = t0 + k * self.period_ns
                deadline = start + self.period_ns
                t_tick = time.monotonic_ns()
                if RUSAGE_THREAD is not None:
                    self._tick_usage = getrusage(RUSAGE_THREAD)
                    if sched is not None:
                        self._tick_sched = os.pread(sched, 64, 0)
                self.tick(t_tick, (t_tick - previous) * 1e-9 if previous else None)
                previous = t_tick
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
                    wd = self.watchdog
                    wd.pacing = True
                    time.sleep((deadline - now) / 1e9)
                    wd.done = time.perf_counter()  # the watchdog's clock; then pacing ends
                    wd.pacing = False
        finally:
            self.watchdog.disarm()
            self._tick_usage = self._tick_sched = None
            if sched is not None:
                self._sched_fd = None
                os.close(sched)
            gc.unfreeze()
