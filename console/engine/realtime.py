"""Real-time scheduling for the engine's loop (Linux): which core, SCHED_FIFO, PM QoS.

``loop_core`` chooses the loop's core once for a console and its processes (the user's
``TELEOP_RT_CORE``, else the core the devices interrupt least); the choice is then passed
explicitly: to the engine process, to the ``Session``, to the recording's writer.
``claim_core`` gives the calling thread that core (and ``SCHED_FIFO`` where permitted);
``IdleLatencyRequest`` keeps the core out of slow idle states while the loop runs.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import threading
from collections.abc import Collection
from pathlib import Path

from console.errors import EngineError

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
            assert guard.stdin is not None  # started with stdin=PIPE
            guard.stdin.close()  # its check finds the file no longer ours
            with contextlib.suppress(subprocess.TimeoutExpired):
                guard.wait(1.0)


_RESTORE_SH = 'while read -r _; do :; done; read -r v < "$1"; [ "$v" = "$2" ] && echo "$3" > "$1"'
"""``IdleLatencyRequest``'s guard: at EOF on stdin, FILE ($1) gets BEFORE ($3) back if it
still holds OURS ($2)."""


def _resume_limit(text: str) -> str:
    """A ``pm_qos_resume_latency_us`` reading in words ("0" is no limit, "n/a" is 0 µs)."""
    return {"0": "no limit", "n/a": "0 µs"}.get(text, f"{text} µs")


RT_CORE_ENV = "TELEOP_RT_CORE"
"""Environment variable: the core the user gives real-time loops (``loop_core``)."""

_chosen: dict[tuple[int, ...], int] = {}
"""``loop_core``'s choices in this process, by the cores it chose among."""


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
    """The core a real-time loop takes, chosen once in this process for ``cores``.

    ``TELEOP_RT_CORE`` when the user sets it; else, of ``cores``, the one the machine's
    devices interrupt least (``/proc/interrupts`` since boot: a device's interrupt preempts
    whatever its core runs, the loop's wake-up too, and where interrupts cannot be moved,
    as in this project's VM, they all go to one core), the last on a tie or where that
    cannot be read. Later calls return the same choice; the processes a console starts
    (the engine's, the recording's writer) are given it explicitly.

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
    key = tuple(allowed)
    if key not in _chosen:
        try:
            counts = device_interrupts(Path("/proc/interrupts").read_text())
        except OSError:
            counts = {}
        _chosen[key] = quietest_core(allowed, counts)
    return _chosen[key]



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



def claim_core(core: int, others: list[int], *, alone: bool) -> str:
    """Keep the calling thread to ``core``; what was done, in words ("" without ``others``,
    the cores the rest keeps to: then nothing changes).

    With ``alone`` every other thread of this process and of its child processes moves to
    ``others`` first, so the thread has its core to itself. Linux only.
    """
    if not others:
        return ""
    if alone:
        move_tasks(set(others), spare={threading.get_native_id()})
    os.sched_setaffinity(0, {core})  # this thread only (Linux)
    return f"loop on core {core}" + (
        f" alone (its process's other threads and children on {others})" if alone else "")


def claim_fifo(priority: int) -> str:
    """Ask for ``SCHED_FIFO`` at ``priority`` for the calling thread; what it got ("" for
    priority 0 or where the call does not exist)."""
    if not priority or not hasattr(os, "sched_setscheduler"):
        return ""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return f"SCHED_FIFO priority {priority}"
    except OSError as exc:
        return f"normal scheduling (SCHED_FIFO {priority} not permitted: {exc.strerror})"
