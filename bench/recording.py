"""Recording benchmark (DESIGN.md §15): tick cost with and without recording, same run.

One engine session (default ``demo-leap``: the gesture scheme, the embedded default) ticks
in simulated time; blocks of ``BLOCK`` ticks alternate between recording on and
off (the engine records whenever ``session.recorder`` is set), so both conditions share
the process, the warm caches and the machine's load. Per block we measure

- wall time per tick (what a deadline sees),
- the engine process's CPU time per tick (all its threads),
- the tick thread's CPU time per tick, and
- the CPU time spent inside the recorder's calls (``log``, ``log_tick``, ``log_sample``;
  thread CPU clock around each call, less the clock's own cost measured beforehand;
  ``timed`` blocks only),

and report medians over blocks, the overhead (the median of each recorded block's ratio to
the unrecorded blocks on either side of it), the recording's cost in the tick thread in µs
(the median of each recorded block's difference to its neighbours: the recorder's calls
and what they cost the rest of the tick through the caches; the writer process works up
to ≈60 ms behind, so some of what it costs the tick lands on the neighbours), the
writer process's CPU per message and per recorded tick (it runs on the other core, but on
a 2-core machine it competes with the engine, so it is compared with the tick's own CPU
time), the file size per minute of session and the load average. A paced part then ticks
at 500 Hz with and without recording.

Conditions, in turn: ``off`` (no recording), ``engine`` (the engine's recording calls as
they are: one ``Recorder.log_tick`` per tick, plus ``log_sample`` for the inputs), ``off``
again, ``timed`` (as ``engine``, with the recorder's calls timed; only for the CPU spent in
them, so the clock's own cost stays out of the overhead).

Run: ``.venv/bin/python bench/recording.py [PROFILE] [TICKS]``; without a profile it measures
each of ``PROFILES`` in turn and ends with a summary line per profile: the target is judged
on ``JUDGED``, ``FLOOR`` is reported beside them.
"""

from __future__ import annotations

import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

BLOCK = 250
RT_BLOCKS = 5  # 1-s blocks per condition in the paced part


def _proc_cpu_s(pid: int) -> float:
    """utime + stime of a process (s), from /proc."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


CONDITIONS = ("off", "engine", "timed")


def _paired_overhead(blocks: list[tuple[str, float]], cond: str) -> float:
    """Median over the ``cond`` blocks of (block / mean of the unrecorded blocks on either
    side) - 1: the machine's load drifts, neighbours share it."""
    return statistics.median([
        x / ((blocks[i - 1][1] + blocks[i + 1][1]) / 2)
        for i, (c, x) in enumerate(blocks[:-1]) if c == cond and i > 0]) - 1


def _paired_delta(blocks: list[tuple[str, float]], cond: str) -> float:
    """Median over the ``cond`` blocks of block - mean of the unrecorded blocks on either
    side (s per tick)."""
    return statistics.median([
        x - (blocks[i - 1][1] + blocks[i + 1][1]) / 2
        for i, (c, x) in enumerate(blocks[:-1]) if c == cond and i > 0])


def main(profile_name: str = "demo-leap", ticks: int = 30_000) -> dict:
    from console.engine import Session
    from console.profiles import load_profile
    from console.recording import open_reader

    load0 = os.getloadavg()
    profile = load_profile(profile_name)
    session = Session(profile, seed=0)
    session.open()
    session.start_trial()
    path = Path(tempfile.mkdtemp(prefix="bench-rec-")) / "bench.mcap"
    session.record_path = path
    session._open_recording()  # the engine's own metadata and Recorder call
    # the loop's scheduling, as the console's engine claims it once the writer has started
    # (its own core, SCHED_FIFO where permitted; the writer process runs elsewhere)
    scheduling = session.claim_loop_thread()
    rec = session.recorder
    inside = [0, 0]  # CPU ns inside the recorder's calls, calls
    timed = {name: getattr(rec, name) for name in ("log", "log_tick", "log_sample")}

    def timer(real):
        def call(*args, **kw):  # CPU time inside the recorder's call, in the tick thread
            t = time.thread_time_ns()
            real(*args, **kw)
            inside[0] += time.thread_time_ns() - t
            inside[1] += 1
        return call

    def nothing(*args, **kw):
        pass

    probe = timer(nothing)  # what the timer itself costs per call (subtracted)
    for _ in range(20_000):
        probe()
    timer_ns = inside[0] / inside[1]
    inside[:] = [0, 0]
    timers = {name: timer(real) for name, real in timed.items()}
    writer_pid = rec._proc.pid
    writer_cpu0 = _proc_cpu_s(writer_pid)
    period = session.period_ns
    wall: dict[str, list[float]] = {c: [] for c in CONDITIONS}
    cpu: dict[str, list[float]] = {c: [] for c in CONDITIONS}
    main_cpu: dict[str, list[float]] = {c: [] for c in CONDITIONS}
    blocks: list[tuple[str, float, float, float]] = []  # (condition, wall, CPU, tick-thread
    # CPU per tick) in order
    k = 0
    session.recorder = None
    for _ in range(BLOCK):  # warm-up
        session.tick(k * period)
        k += 1
    i = 0
    rec_ticks = 0
    while k < ticks + BLOCK:
        cond = ("off", "engine", "off", "timed")[i % 4]
        i += 1
        session.recorder = None if cond == "off" else rec
        for name in timed:
            setattr(rec, name, (timers if cond == "timed" else timed)[name])
        c0, w0, m0 = time.process_time(), time.perf_counter(), time.thread_time()
        for _ in range(BLOCK):
            session.tick(k * period)
            k += 1
        w1, c1, m1 = time.perf_counter(), time.process_time(), time.thread_time()
        main_cpu[cond].append((m1 - m0) / BLOCK)
        blocks.append((cond, (w1 - w0) / BLOCK, (c1 - c0) / BLOCK, (m1 - m0) / BLOCK))
        wall[cond].append((w1 - w0) / BLOCK)
        cpu[cond].append((c1 - c0) / BLOCK)
        rec_ticks += BLOCK if cond != "off" else 0
    for name, real in timed.items():
        setattr(rec, name, real)
    # paced at 500 Hz (what the UI's engine process does): tick durations and misses
    rt: dict[str, list[float]] = {"off": [], "engine": []}
    misses = {"off": 0, "engine": 0}
    for j in range(2 * RT_BLOCKS):
        cond = ("off", "engine")[j % 2]
        session.recorder = None if cond == "off" else rec
        first, m0 = session.ticks, session.deadline_misses
        session.run_realtime(until=lambda first=first: session.ticks - first >= 500)
        rt[cond].extend(session.tick_ns[first % len(session.tick_ns):
                                         session.ticks % len(session.tick_ns)] / 1e3)
        misses[cond] += session.deadline_misses - m0
        rec_ticks += (session.ticks - first) if cond == "engine" else 0
    rec.flush()
    time.sleep(0.2)
    writer_cpu1 = _proc_cpu_s(writer_pid)  # before close: the process still exists
    t0 = time.perf_counter()
    rec.close()
    drain_s = time.perf_counter() - t0
    session.recorder = None
    session.close()
    size = path.stat().st_size
    r = open_reader(path)
    n_msgs = sum(r.counts.values())
    shutil.rmtree(path.parent)
    med_w = {c: statistics.median(v) for c, v in wall.items()}
    med_c = {c: statistics.median(v) for c, v in cpu.items()}
    return {
        "profile": profile_name, "block": BLOCK,
        **{f"ticks_{c}": len(wall[c]) * BLOCK for c in CONDITIONS},
        **{f"tick_wall_us_{c}": med_w[c] * 1e6 for c in CONDITIONS},
        **{f"tick_cpu_us_{c}": med_c[c] * 1e6 for c in CONDITIONS},
        **{f"tick_main_cpu_us_{c}": statistics.median(main_cpu[c]) * 1e6 for c in CONDITIONS},
        "overhead_wall_engine": _paired_overhead([(c, w) for c, w, _, _ in blocks], "engine"),
        "overhead_cpu_engine": _paired_overhead([(c, x) for c, _, x, _ in blocks], "engine"),
        "cost_us_engine": _paired_delta([(c, m) for c, _, _, m in blocks], "engine") * 1e6,
        "log_us_per_tick": (inside[0] - inside[1] * timer_ns) / 1e3 / (len(wall["timed"])
                                                                      * BLOCK),
        "log_calls_per_tick": inside[1] / (len(wall["timed"]) * BLOCK),
        "messages": n_msgs, "messages_per_tick": n_msgs / max(rec_ticks, 1),
        "writer_cpu_us_per_message": (writer_cpu1 - writer_cpu0) / max(n_msgs, 1) * 1e6,
        "writer_cpu_us_per_tick": (writer_cpu1 - writer_cpu0) / max(rec_ticks, 1) * 1e6,
        "dropped": rec.dropped, "error": rec.error, "close_drain_s": drain_s,
        "file_bytes": size, "mb_per_minute": size / 1e6 / (rec_ticks * session.period_s / 60),
        "complete": r.complete, "scheduling": scheduling,
        "load_before": load0, "load_after": os.getloadavg(),
        **{f"rt_tick_p50_us_{c}": float(np.percentile(v, 50)) for c, v in rt.items()},
        **{f"rt_tick_p99_us_{c}": float(np.percentile(v, 99)) for c, v in rt.items()},
        **{f"rt_miss_pct_{c}": 100 * misses[c] / max(len(rt[c]), 1) for c in rt},
    }


TARGET = 0.10
"""Recording overhead ≤ 10 % of tick time (DESIGN.md §15)."""
JUDGED = ("demo-leap", "demo-imu")
"""The operator schemes' demo profiles (the gesture scheme, the embedded default; the
IMU-CWR scheme): ``TARGET`` is judged on their ticks (CHANGELOG, Decided)."""
FLOOR = "demo-mujoco"
"""The oracle operator through the passthrough mapper: the cheapest tick (no input
decoding, no scheme), so the recording's fixed cost is its largest share there."""
PROFILES = (*JUDGED, FLOOR)


def report(res: dict) -> None:
    """Print one profile's figures."""
    print(f"profile {res['profile']}: blocks of {BLOCK} ticks in one session, "
          f"off / engine / off / timed in turn ({res['ticks_off']} / {res['ticks_engine']} / "
          f"{res['ticks_timed']} ticks)")
    for c, label in (("off", "no recording"), ("engine", "recording")):
        line = (f"  {label:<31} tick wall {res[f'tick_wall_us_{c}']:7.1f} us  "
                f"CPU {res[f'tick_cpu_us_{c}']:7.1f} us "
                f"(tick thread {res[f'tick_main_cpu_us_{c}']:6.1f} us)")
        if c != "off":
            line += (f"   overhead wall {res[f'overhead_wall_{c}'] * 100:+5.1f} %  "
                     f"CPU {res[f'overhead_cpu_{c}'] * 100:+5.1f} %"
                     f"\n{'':<33}recording's cost in the tick thread "
                     f"{res['cost_us_engine']:+5.1f} us per tick, of which CPU in the "
                     f"recorder's calls (timed blocks) {res['log_us_per_tick']:4.1f} us "
                     f"({res['log_calls_per_tick']:.2f} calls per tick)")
        print(line)
    print(f"  {res['messages']} messages ({res['messages_per_tick']:.2f} per recorded tick); "
          f"writer process {res['writer_cpu_us_per_message']:.1f} us CPU per message = "
          f"{res['writer_cpu_us_per_tick']:.1f} us per tick "
          f"({res['writer_cpu_us_per_tick'] / res['tick_cpu_us_off']:.2f} x the tick's CPU)")
    print(f"  paced loop: {res['scheduling']}")
    for c, label in (("off", "paced 500 Hz, no recording"), ("engine", "paced 500 Hz, recording")):
        print(f"  {label:<31} tick p50 {res[f'rt_tick_p50_us_{c}']:7.1f} us  "
              f"p99 {res[f'rt_tick_p99_us_{c}']:7.1f} us  missed {res[f'rt_miss_pct_{c}']:.2f} %")
    print(f"  file {res['file_bytes'] / 1e6:.2f} MB = {res['mb_per_minute']:.2f} MB per minute "
          f"of session; dropped {res['dropped']}; complete {res['complete']}; "
          f"close drained in {res['close_drain_s']:.2f} s")
    before, after = (", ".join(f"{x:.2f}" for x in res[k]) for k in ("load_before", "load_after"))
    print(f"  load average (1, 5, 15 min) before {before}; after {after}")


if __name__ == "__main__":
    args = sys.argv[1:]
    ticks = int(args[1]) if len(args) > 1 else 30_000
    results = [main(name, ticks) for name in (args[:1] or PROFILES)]
    for res in results:
        report(res)
    if len(results) > 1:
        print(f"summary (target: overhead <= {TARGET:.0%} on {' and '.join(JUDGED)}):")
        for res in results:
            over = res["overhead_wall_engine"]
            verdict = (("met" if over <= TARGET else "NOT MET") if res["profile"] in JUDGED
                       else "floor case, not judged")
            print(f"  {res['profile']:<12} overhead wall {over * 100:+5.1f} %  on a "
                  f"{res['tick_wall_us_off']:5.1f} us tick "
                  f"({res['cost_us_engine']:+.1f} us); {res['mb_per_minute']:.2f} MB per "
                  f"minute: {verdict}")
