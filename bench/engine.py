"""Engine tick cost by stage on the point backend, and the headless realtime factor.

Peers measured in the same run: the 2 ms control period (the budget) and the bare
backend step (what the loop costs beyond the robot itself).
Run: .venv/bin/python bench/engine.py [--ticks N]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from console.engine import Session, run_headless
from console.engine.session import STAGES
from console.profiles import parse_profile
from console.types import Command, TaskSetup

ROOT = Path(__file__).resolve().parent.parent


def watchdog_cost(session: Session, tick_p50_us: float, n: int = 200_000) -> None:
    """The loop's watchdog marks per tick (the stage names, the plugin calls, the tick's
    end: what ``Session.tick`` and ``Session._call`` store), timed as the tick runs them,
    and the watchdog thread's own CPU time per tick over a real-time second."""
    calls = [0]
    inner = session._call

    def counting(*args, **kwargs):
        calls[0] += 1
        return inner(*args, **kwargs)

    session._call = counting
    for _ in range(1000):
        session.tick((session.ticks + 1) * session.period_ns)
    session._call = inner
    per_tick = calls[0] / 1000
    wd, fn, clock = session.watchdog, session.backend.step, time.perf_counter
    stages = (*STAGES, "")  # "": the tick's end
    rounds = int(round(per_tick))
    t0 = time.perf_counter_ns()
    for _ in range(n):
        for stage in stages:
            wd.stage = stage
        for _ in range(rounds):
            wd.call = ("backend.step", fn, clock())
            wd.call = None
        wd.done = t0 * 1e-9
    marks_us = (time.perf_counter_ns() - t0) / n / 1e3
    # the clock() in the loop above is the one _call takes anyway: take it out again
    t0 = time.perf_counter_ns()
    for _ in range(n):
        for _ in range(rounds):
            clock()
    marks_us -= (time.perf_counter_ns() - t0) / n / 1e3
    print(f"watchdog marks: {marks_us * 1e3:.0f} ns/tick ({per_tick:.1f} plugin calls a tick) "
          f"= {marks_us / tick_p50_us:.3f} of the tick's p50 (target ≤ 2 µs)")
    ticks0, cpu_id = session.ticks, None
    thread = session.watchdog._thread
    if thread is not None and hasattr(time, "pthread_getcpuclockid"):
        cpu_id = time.pthread_getcpuclockid(thread.ident)
        cpu0 = time.clock_gettime(cpu_id)
        session.realtime = True
        t_end = time.monotonic() + 1.0
        session.run_realtime(until=lambda: time.monotonic() >= t_end)
        session.realtime = False
        cpu_us = (time.clock_gettime(cpu_id) - cpu0) * 1e6
        ticks = session.ticks - ticks0
        print(f"watchdog thread: {cpu_us / ticks:.2f} µs of CPU per tick over 1 s real time "
              f"({ticks} ticks)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--ticks", type=int, default=20000)
    args = ap.parse_args()
    text = (ROOT / "profiles/demo-point.toml").read_text().replace(
        'plugin = "reach"', 'plugin = "free"').replace(
        "speed = 0.1", "speed = 0.1\nwaypoints = [0.7, 0.2, 0.3, 0.3, -0.2, 0.2]\nloop = true")
    profile = parse_profile(text, path=ROOT / "profiles/demo-point.toml")
    session = Session(profile, stage_timing=True)
    session.open()
    session.start_trial()
    for k in range(args.ticks):
        session.tick(k * session.period_ns)
    n = args.ticks
    p50, p99 = session.tick_percentiles()
    print(f"engine tick, point backend, {n} ticks: p50 {p50:.1f} µs, p99 {p99:.1f} µs")
    for stage, ns in session.stage_ns.items():
        print(f"  {stage:<9} {ns / n / 1e3:7.2f} µs/tick")
    watchdog_cost(session, p50)
    session.close()

    backend = session.backend
    backend.open()
    backend.home(TaskSetup())
    cmd = Command(np.array([0, 0, 0, 0.01, 0, 0]))
    t0 = time.perf_counter()
    for _ in range(n):
        backend.send(cmd)
        backend.step(0.002)
        backend.state()
    bare_us = (time.perf_counter() - t0) / n * 1e6
    print(f"peer: bare point backend send+step+state {bare_us:.1f} µs -> engine/backend "
          f"{p50 / bare_us:.1f}x")
    print(f"peer: 2 ms period -> tick p99 is {p99 / 2000:.3f} of the budget")

    report = run_headless(parse_profile((ROOT / "profiles/demo-point.toml").read_text(),
                                        path=ROOT / "profiles/demo-point.toml"), seed=1)
    print(f"headless reach trial: {report['ticks']} ticks, realtime factor "
          f"{report['realtime_factor']:.1f}, success {report['success']}")


if __name__ == "__main__":
    main()
