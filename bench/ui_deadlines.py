"""Dashboard vs headless: missed deadlines at 500 Hz, and the console's first paint (DESIGN §15).

In one run, on the same profile (``profiles/demo-point.toml`` with the endless ``free``
task, so nothing ends early, and the script looping round a square so the EEF, the
workspace views and the status rows keep changing), two arms:

1. **headless**: the engine alone in this process, real-time (``claim_loop_thread`` then
   ``Session.run_realtime``, exactly what ``teleop run --headless --realtime`` does);
2. **dashboard**: ``create_app(engine="process")`` running on a real pseudo-terminal
   (160×48) in a child process, so Textual renders and writes every frame as it would in
   a person's terminal, with the engine in its own OS process (§3). While it runs, this
   process (it reads the terminal) keeps off the engine's core, as the console's own
   threads and children do.

The arms are interleaved in ``BLOCKS`` (6) blocks each of ``SECONDS / BLOCKS``
(default 60 s per arm, so 10 s blocks), in ABBA order (H D, D H, H D, …), each block
after its own warm-up: on a shared machine the other work drifts over minutes, and two
60 s arms one after the other compared the drift as much as the dashboard. The figure is
missed deadlines / ticks over all of an arm's blocks; the per-block counts are printed,
and each arm's misses split by where the missed period's time went (a late wake-up: the
loop was not run at its deadline, by the OS or, in a VM, the host; a long tick; a long
``between``: snapshot publish, commands) and
how many were stalls of ≥ 20 ms (the loop got no CPU at all: other work on the machine).
Each block also notes the CPU time other processes' real-time tasks kept to the engine's
core used meanwhile (another session's ``SCHED_FIFO`` loop at the same priority holds the
core until it sleeps), and the ratio comes with a 90 % interval from drawing the block
pairs with replacement: at a few misses a minute, in bursts, one run resolves the
ratio only roughly. Targets: dashboard ≤ 1 % and ≤ 1.5× headless. Every miss is listed
(its block, when in the block's window, how late, and the period's wake-up / tick /
between), and per arm the idle states the engine's core entered (Linux cpuidle: with the
loop's PM QoS request, ``engine.rt_idle_latency_us``, only ``POLL``) and the host's steal
time on it. Each dashboard block starts a new console, so what an engine process does only
after more than a block's seconds is not measured here.

3. **e-stop** through the process transport, 50 presses on the last dashboard block:
   key to the latch seen in the engine's snapshot, and to ESTOP in the mode panel
   (≤ 50 ms p99).

4. **first paint**: ``teleop console --profile P --no-record`` on a pseudo-terminal; the
   time from spawn to the first frame showing the dashboard (the footer's keys and the
   panel titles), and to the first engine snapshot on screen. Target ≤ 2 s.

Run: ``.venv/bin/python bench/ui_deadlines.py [SECONDS] [--set=K=V]…`` (profile overrides
for both arms, e.g. ``--set=engine.rt_idle_latency_us=-1``). The machine's load average is
printed with the figures (at the start and end, and at each block's start): on a shared
2-core box other work moves both numbers.
"""

from __future__ import annotations

import fcntl
import json
import os
import pty
import select
import struct
import subprocess
import sys
import tempfile
import termios
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PROFILE = ROOT / "profiles" / "demo-point.toml"
PY = sys.executable
WARMUP_S = 3.0
BLOCKS = 6
COLS, ROWS = 160, 48
STALL_US = 20_000.0
"""A missed period this late (µs) is a stall: the loop got no CPU at all."""


SQUARE = [0.35, -0.1, 0.25, 0.55, -0.1, 0.25, 0.55, 0.1, 0.25, 0.35, 0.1, 0.25]
"""The script's loop in B (m): a 20 cm square at z = 0.25 m."""


OVERRIDES: list[str] = []
"""``--set K=V`` from the command line: profile overrides for both arms."""


def profile():
    """The bench profile: demo-point, the endless ``free`` task, a looping square path."""
    from console.profiles import load_profile

    return load_profile(PROFILE, overrides=[
        f"input.script.waypoints={SQUARE}", "input.script.loop=true", *OVERRIDES]
    ).with_task("free")


def _miss(m) -> list[float]:
    """A ``DeadlineMiss`` as JSON: [late, woke, tick, between] (µs), and when it ended (s,
    wall clock: misses the host causes come at the same times in both arms)."""
    return [m.late_us, m.woke_us, m.tick_us, m.between_us,
            m.t_ns / 1e9 - time.monotonic() + time.time()]


def headless(seconds: float) -> dict:
    """Missed deadlines of the engine alone (this process), over ``seconds`` after warm-up.

    The loop runs in a thread of its own, as the console's engine does, so the scheduling
    it claims is not inherited by the dashboard's processes started afterwards."""
    out: dict = {}
    loop = threading.Thread(target=_headless_loop, args=(seconds, out))
    loop.start()
    loop.join()
    return out


def _headless_loop(seconds: float, out: dict) -> None:
    from console.engine.realtime import loop_core
    from console.engine.session import Session

    session = Session(profile(), realtime=True)
    session.open()
    note = session.claim_loop_thread()
    core = loop_core(os.sched_getaffinity(0))
    mark: dict[str, tuple[int, int, float]] = {}
    misses: list = []
    idle0: dict[str, int] = {}
    t0 = time.monotonic()

    def until() -> bool:
        now = time.monotonic()
        if "a" not in mark:
            if now - t0 >= WARMUP_S:
                mark["a"] = (session.ticks, session.deadline_misses, now)
                idle0.update(core_counters(core))
        elif session.deadline_misses > mark["a"][1] + len(misses):  # at most one a period
            misses.append(session.misses[-1])
        return now - t0 >= WARMUP_S + seconds

    cpu0 = time.thread_time()
    try:
        session.run_realtime(until)
        idle = _since(idle0, core_counters(core))  # before close() gives them back
    finally:
        session.close()
    ticks0, miss0, ta = mark["a"]
    wall = time.monotonic() - ta
    out.update(scheduling=note, ticks=session.ticks - ticks0,
               misses=session.deadline_misses - miss0, wall_s=wall,
               list=[_miss(m) for m in misses], idle=idle,
               tick_p99_us=session.tick_percentiles()[1],
               engine_cpu=(time.thread_time() - cpu0) / (time.monotonic() - t0))


def core_counters(core: int) -> dict[str, int]:
    """The engine's core: idle-state name -> times entered (Linux cpuidle), and ``steal``:
    time the host ran something else while this vCPU wanted to run (ms, from /proc/stat in
    10 ms steps)."""
    base = Path(f"/sys/devices/system/cpu/cpu{core}/cpuidle")
    out = {_read(d / "name").strip(): int(_read(d / "usage") or 0)
           for d in sorted(base.glob("state*"))}
    for line in _read("/proc/stat").splitlines():
        if line.startswith(f"cpu{core} "):
            out["steal"] = int(line.split()[8]) * 1000 // os.sysconf("SC_CLK_TCK")
    return out


def _since(a: dict[str, int], b: dict[str, int]) -> dict[str, int]:
    return {k: b[k] - a.get(k, 0) for k in b}


def _proc_cpu_s(pid: int) -> float:
    """utime + stime of ``pid`` (s), from /proc."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def ui_child(out: str, seconds: float, estop: bool) -> None:
    """Run the dashboard on this process's terminal; write the figures to ``out``."""
    from console.app import create_app
    from console.engine.realtime import loop_core

    core = loop_core(os.sched_getaffinity(0))  # the engine's (TELEOP_RT_CORE, as the parent set)
    app = create_app(profile(), engine="process", record=None)
    stats: dict = {}

    def measure() -> None:  # started before the app: the console moves it off the engine's core
        t0 = time.monotonic()
        while app.last is None or app.handle is None:
            if time.monotonic() - t0 > 60:
                stats["error"] = "no snapshot within 60 s"
                app.call_from_thread(app.exit)
                return
            time.sleep(0.05)
        time.sleep(WARMUP_S)
        pid = app.handle.process.pid
        a, ta, ui0, eng0, polls0 = (app.last, time.monotonic(), time.process_time(),
                                    _proc_cpu_s(pid), app.polls)
        seen = {m.t_ns: m for m in a.recent_misses}  # before the window
        idle0 = core_counters(core)
        misses = {}
        while True:  # the ring (64) outlasts 50 ms of misses, at most one a period
            done = time.monotonic() - ta >= seconds
            snap = app.last
            misses.update((m.t_ns, m) for m in snap.recent_misses if m.t_ns not in seen)
            if done:
                break
            time.sleep(0.05)
        b, tb, ui1, eng1, polls1 = (snap, time.monotonic(), time.process_time(),
                                    _proc_cpu_s(pid), app.polls)
        idle = _since(idle0, core_counters(core))
        wall = tb - ta
        stats.update(scheduling=next((e.removeprefix("engine: ") for e in b.events
                                      if e.startswith("engine: ")), ""),
                     ticks=b.ticks - a.ticks, misses=b.deadline_misses - a.deadline_misses,
                     list=[_miss(m) for _, m in sorted(misses.items())], idle=idle,
                     wall_s=wall, tick_p99_us=b.tick_p99_us, ui_cpu=(ui1 - ui0) / wall,
                     engine_cpu=(eng1 - eng0) / wall, refresh_hz=(polls1 - polls0) / wall)
        if estop:
            stats["estop"] = estops(app)
        app.call_from_thread(app.action_quit)

    threading.Thread(target=measure, daemon=True).start()
    app.run()
    Path(out).write_text(json.dumps(stats))


def estops(app, presses: int = 50) -> list[tuple[float, float]]:
    """E-stop through the process transport: (key -> latch in a snapshot, -> on screen) s.

    The key is posted as the terminal's would be; the latch is seen in the engine's newest
    snapshot (so the figure bounds the governor latch from above: it includes the trip back
    over the queue); on screen = the mode panel's view holds ESTOP. Recover re-arms.
    """
    from console.app.widgets import ModePanel
    from console.types import Status

    panel = app.dashboard.query_one(ModePanel)
    out = []
    for _ in range(presses):
        t0 = time.perf_counter()
        app.call_from_thread(app.simulate_key, "space")
        while Status.ESTOP not in app.handle.latest().safety.latched:
            time.sleep(0.0005)
        t1 = time.perf_counter()
        while "ESTOP" not in panel.view.latched:
            time.sleep(0.0005)
        out.append((t1 - t0, time.perf_counter() - t0))
        app.call_from_thread(app.send, "recover")
        while Status.ESTOP in app.handle.latest().safety.latched or "ESTOP" in panel.view.latched:
            time.sleep(0.002)
        time.sleep(0.05)
    return out


def _pty_spawn(argv: list[str]) -> tuple[subprocess.Popen, int]:
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", ROWS, COLS, 0, 0))
    env = {**os.environ, "TERM": "xterm-256color", "COLUMNS": str(COLS), "LINES": str(ROWS)}
    proc = subprocess.Popen(argv, stdin=slave, stdout=slave, stderr=slave, env=env,
                            cwd=ROOT, start_new_session=True, close_fds=True)
    os.close(slave)
    return proc, master


def _drain(master: int, proc: subprocess.Popen, until=None, timeout: float = 1e9):
    """Read the pty (discarding) until ``until(buffer)`` or the child exits; (buffer, t)."""
    buf = b""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        ready, _, _ = select.select([master], [], [], 0.05)
        if ready:
            try:
                chunk = os.read(master, 65536)
            except OSError:
                break
            if not chunk:
                break
            buf = (buf + chunk)[-200_000:]
            if until is not None and until(buf):
                return buf, time.monotonic()
        elif proc.poll() is not None:
            break
    return buf, None


def dashboard(seconds: float, estop: bool = False) -> dict:
    """The dashboard on a real pty (child process) with the engine in its own process.

    Once the child is spawned (it and the engine it starts keep this thread's cores), this
    thread, the pty's reader, keeps off the engine's core (``loop_core``: the child console
    reads the same ``TELEOP_RT_CORE``)."""
    from console.engine.realtime import loop_core

    cores = os.sched_getaffinity(0)
    engine_core = loop_core(cores)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "ui.json"
        proc, master = _pty_spawn([PY, __file__, "--ui-child", str(out), str(seconds),
                                   str(int(estop)), *(f"--set={o}" for o in OVERRIDES)])
        try:
            if len(cores) >= 2:
                os.sched_setaffinity(0, cores - {engine_core})
            _drain(master, proc, timeout=seconds + WARMUP_S + 120)
            proc.wait(30)
        finally:
            os.sched_setaffinity(0, cores)
            if proc.poll() is None:
                proc.kill()
            os.close(master)
        if not out.exists():
            raise SystemExit(f"dashboard child wrote no figures (exit {proc.returncode})")
        stats = json.loads(out.read_text())
    if "error" in stats:
        raise SystemExit(f"dashboard child: {stats['error']}")
    return stats


def first_paint(runs: int = 3) -> list[tuple[float, float]]:
    """(first dashboard frame, first snapshot on screen) after spawning ``teleop console``."""
    teleop = str(Path(PY).with_name("teleop"))
    out = []
    for _ in range(runs):
        t0 = time.monotonic()
        proc, master = _pty_spawn([teleop, "console", "--profile", str(PROFILE),
                                   "--no-record"])
        try:
            buf, t_frame = _drain(master, proc, lambda b: b"E-STOP" in b and b"scoreboard" in b,
                                  timeout=30)
            buf2, t_snap = _drain(master, proc, lambda b: b"demo-point" in b, timeout=30)
            os.write(master, b"q")
            _drain(master, proc, timeout=10)
            proc.wait(10)
        finally:
            if proc.poll() is None:
                proc.kill()
            os.close(master)
        if t_frame is None or t_snap is None:
            raise SystemExit("teleop console never painted the dashboard")
        out.append((t_frame - t0, t_snap - t0))
    return out


class Neighbours:
    """Other processes' real-time work on the engine's core, watched from a child process
    (a thread here would take the GIL from the headless loop).

    Twice a second the child adds up the CPU time used since its last look by every
    real-time task (``SCHED_FIFO`` / ``SCHED_RR``; kernel threads and this bench's process
    tree excluded) kept to the engine's core: such a task at the loop's priority holds the
    core for as long as it runs. ``cpu_s()`` is the running total (s) as of the child's
    newest line (so a block's share is approximate); a task's time before its first
    sighting is not counted. The child keeps to the other cores."""

    def __init__(self, core: int) -> None:
        self._proc = subprocess.Popen([PY, __file__, "--neighbours", str(os.getpid()),
                                       str(core)], stdout=subprocess.PIPE)
        os.set_blocking(self._proc.stdout.fileno(), False)
        self._last = 0.0

    def cpu_s(self) -> float:
        """The total so far (s), as of the child's newest line."""
        lines = (self._proc.stdout.read() or b"").split()
        if lines:
            self._last = float(lines[-1])
        return self._last

    def stop(self) -> None:
        self._proc.kill()
        self._proc.wait()


def watch_neighbours(bench: int, core: int) -> None:
    """The ``Neighbours`` child: print the running total (s) on the engine's ``core`` twice
    a second, forever."""
    cores = os.sched_getaffinity(0)
    if len(cores) >= 2:
        os.sched_setaffinity(0, cores - {core})
    tick = os.sysconf("SC_CLK_TCK")
    prev: dict[str, int] = {}
    total, t_prev = 0.0, time.monotonic()
    while True:
        time.sleep(0.5)
        now, t = _foreign_rt(str(bench), core), time.monotonic()
        used = sum(max(0, c - prev[k]) for k, c in now.items() if k in prev) / tick
        total += min(used, t - t_prev)  # they share one core
        prev, t_prev = now, t
        print(f"{total:.3f}", flush=True)


def _foreign_rt(bench: str, core: int) -> dict[str, int]:
    """tid -> utime + stime (clock ticks) of each real-time task of another process tree
    than ``bench``'s (kernel threads excluded) kept to ``core`` (as real-time loops keep to
    ``loop_core``'s core; one free to use the others mostly runs elsewhere, off the loop's
    way)."""
    mine, todo = set(), [bench]
    while todo:
        pid = todo.pop()
        mine.add(pid)
        for tid in _listdir(f"/proc/{pid}/task"):
            todo.extend(_read(f"/proc/{pid}/task/{tid}/children").split())
    out = {}
    for pid in _listdir("/proc"):
        if not pid.isdigit() or pid in mine:
            continue
        for tid in _listdir(f"/proc/{pid}/task"):
            f = _read(f"/proc/{pid}/task/{tid}/stat").rsplit(")", 1)[-1].split()
            if len(f) > 38 and f[38] in ("1", "2") and f[1] not in ("0", "2"):  # policy, ppid
                try:
                    if os.sched_getaffinity(int(tid)) == {core}:
                        out[tid] = int(f[11]) + int(f[12])
                except OSError:
                    pass
    return out


def _listdir(path: str) -> list[str]:
    try:
        return os.listdir(path)
    except OSError:
        return []


def _read(path: str | Path) -> str:
    try:
        return Path(path).read_text()
    except OSError:
        return ""


def interleaved(seconds: float) -> tuple[list[dict], list[dict], list[str]]:
    """Both arms in ``BLOCKS`` blocks of ``seconds / BLOCKS`` each, ABBA order; the
    headless blocks, the dashboard blocks (the last with the e-stop presses), the order.
    Each block notes the load average at its start and its ``Neighbours`` CPU time."""
    from console.engine.realtime import RT_CORE_ENV, loop_core

    block_s = seconds / BLOCKS
    hs, ds, order = [], [], []
    # chosen once here; the dashboard arm's console (a child process) is told it as a user
    # would tell it, so both arms' engines take the same core
    core = loop_core(os.sched_getaffinity(0))
    os.environ[RT_CORE_ENV] = str(core)
    neighbours = Neighbours(core)
    try:
        for i in range(BLOCKS):
            for arm in ("H", "D") if i % 2 == 0 else ("D", "H"):
                load, rt0 = os.getloadavg()[0], neighbours.cpu_s()
                if arm == "H":
                    block = headless(block_s)
                    hs.append(block)
                else:
                    block = dashboard(block_s, estop=i == BLOCKS - 1)
                    ds.append(block)
                block.update(load=load, rt_s=neighbours.cpu_s() - rt0)
                order.append(arm)
    finally:
        neighbours.stop()
    return hs, ds, order


def _total(blocks: list[dict]) -> dict:
    """An arm's blocks summed: ticks, misses, their split by cause, the worst lateness."""
    misses = [m for b in blocks for m in b["list"]]
    numbered = [(n, m) for n, b in enumerate(blocks, 1) for m in b["list"]]
    parts = [0, 0, 0]  # where the most of a missed period's time went: wake-up, tick, between
    for m in misses:
        parts[max(range(3), key=lambda k: m[1 + k])] += 1
    return dict(ticks=sum(b["ticks"] for b in blocks), misses=sum(b["misses"] for b in blocks),
                listed=len(misses), parts=parts, list=numbered,
                stalls=sum(1 for m in misses if m[0] >= STALL_US),
                worst_ms=max((m[0] for m in misses), default=0.0) / 1e3,
                idle={k: sum(b["idle"].get(k, 0) for b in blocks) for k in blocks[0]["idle"]},
                tick_p99_us=max(b["tick_p99_us"] for b in blocks),
                engine_cpu=sum(b["engine_cpu"] for b in blocks) / len(blocks))


def main() -> None:
    args = [a for a in sys.argv[1:] if not a.startswith("--set=")]
    OVERRIDES.extend(a.removeprefix("--set=") for a in sys.argv[1:] if a.startswith("--set="))
    if args and args[0] == "--ui-child":
        ui_child(args[1], float(args[2]), args[3] == "1")
        return
    if args and args[0] == "--neighbours":
        watch_neighbours(int(args[1]), int(args[2]))
        return
    seconds = float(args[0]) if args else 60.0
    load0 = os.getloadavg()
    hs, ds, order = interleaved(seconds)
    paints = first_paint()
    load1 = os.getloadavg()
    h, d = _total(hs), _total(ds)
    hp = 100.0 * h["misses"] / max(1, h["ticks"])
    dp = 100.0 * d["misses"] / max(1, d["ticks"])
    ratio = dp / hp if hp > 0 else float("inf") if dp > 0 else 1.0
    print(f"ui_deadlines: {seconds:.0f} s at 500 Hz per arm in {BLOCKS} interleaved blocks of "
          f"{seconds / BLOCKS:.0f} s (each after {WARMUP_S:.0f} s warm-up), load average "
          f"{load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f} -> {load1[0]:.2f} {load1[1]:.2f} "
          f"{load1[2]:.2f} on {os.cpu_count()} cores")
    ui_cpu = sum(b["ui_cpu"] for b in ds) / len(ds)
    refresh = sum(b["refresh_hz"] for b in ds) / len(ds)
    for name, t, pct, extra in (
            ("headless ", h, hp, ""),
            ("dashboard", d, dp, f"   UI cpu {100 * ui_cpu:.0f} % at {refresh:.0f} Hz refresh")):
        print(f"  {name}: {t['misses']:6d} / {t['ticks']:6d} missed = {pct:5.2f} %   "
              f"tick p99 {t['tick_p99_us']:.0f} µs   engine cpu {100 * t['engine_cpu']:.0f} %"
              f"{extra}")
        print(f"             misses by where the period went: late wake-up {t['parts'][0]}, "
              f"long tick {t['parts'][1]}, long between {t['parts'][2]}; stalls ≥ "
              f"{STALL_US / 1e3:.0f} ms {t['stalls']}; worst {t['worst_ms']:.1f} ms late"
              + (f"  ({t['listed']} of {t['misses']} listed)" if t["listed"] != t["misses"]
                 else ""))
        idle = dict(t["idle"])
        steal = idle.pop("steal", None)
        print("             engine's core: idle states entered " + (", ".join(
            f"{k} {n}×" for k, n in idle.items()) or "(no cpuidle states)")
            + ("" if steal is None else f"; steal {steal} ms"))
        print("             misses (block, time: late ms = wake-up/tick/between ms): " + (
            "  ".join(f"{name[0].upper()}{n} {_clock(m[4])}: {m[0] / 1e3:.1f} = "
                      f"{m[1] / 1e3:.1f}/{m[2] / 1e3:.1f}/{m[3] / 1e3:.1f}"
                      for n, m in t["list"]) or "none"))
    blocks = "  ".join(f"{a}{n}:{b['misses']}@{b['load']:.1f}" + (
        f"+rt{b['rt_s']:.1f}s" if b["rt_s"] >= 0.05 else "") for a, n, b in _in_order(
        order, hs, ds))
    print(f"  blocks in run order (arm block: misses @ load average [+ CPU s of other "
          f"processes' real-time tasks on the engine's core]): {blocks}")
    clean = [[b for b in arm if b["rt_s"] < 0.05] for arm in (hs, ds)]
    if len(clean[0]) < BLOCKS or len(clean[1]) < BLOCKS:
        ch, cd = (_total(c) if c else None for c in clean)
        print("  blocks without such a neighbour only: " + ", ".join(
            f"{name} {t['misses']} / {t['ticks']} ({len(c)} blocks)" if t else f"{name} none"
            for name, t, c in (("headless", ch, clean[0]), ("dashboard", cd, clean[1]))))
    if OVERRIDES:
        print(f"  profile overrides: {' '.join(OVERRIDES)}")
    print(f"  loop scheduling: headless {hs[-1]['scheduling'] or 'unchanged'}; dashboard's "
          f"engine {ds[-1].get('scheduling') or '(no longer in the recent events)'}")
    import numpy as np

    lo, hi = _ratio_interval(hs, ds)
    print(f"  dashboard / headless = {ratio:.2f}x   (targets: ≤ 1 % and ≤ 1.5x)  "
          f"{'OK' if dp <= 1.0 and ratio <= 1.5 else 'MISSED'};  90 % interval over the "
          f"block pairs {lo:.2f}-{hi:.2f}x")

    est = np.array(ds[-1]["estop"]) * 1e3
    print(f"  e-stop over the process transport ({len(est)} presses): key -> latch in a "
          f"snapshot p50 {np.median(est[:, 0]):.1f} ms, p99 {np.percentile(est[:, 0], 99):.1f} ms"
          f"; key -> on screen p50 {np.median(est[:, 1]):.1f} ms, p99 "
          f"{np.percentile(est[:, 1], 99):.1f} ms   (target latch ≤ 50 ms p99)")
    firsts = sorted(p[0] for p in paints)
    snaps = sorted(p[1] for p in paints)
    print(f"  first paint after `teleop console`: median {firsts[len(firsts) // 2]:.2f} s "
          f"(runs: {', '.join(f'{x:.2f}' for x in firsts)}); first engine snapshot on screen "
          f"median {snaps[len(snaps) // 2]:.2f} s   (target ≤ 2 s)  "
          f"{'OK' if firsts[len(firsts) // 2] <= 2.0 else 'MISSED'}")


def _ratio_interval(hs: list[dict], ds: list[dict], draws: int = 4000) -> tuple[float, float]:
    """5th and 95th percentiles of the dashboard / headless miss-rate ratio over the block
    pairs (the i-th block of each arm ran next to each other) drawn with replacement: how
    far a run of this length can resolve the ratio (misses are few and come in bursts)."""
    import numpy as np

    m = np.array([[h["misses"], d["misses"]] for h, d in zip(hs, ds, strict=True)], float)
    t = np.array([[h["ticks"], d["ticks"]] for h, d in zip(hs, ds, strict=True)], float)
    pick = np.random.default_rng(0).integers(0, len(m), (draws, len(m)))
    rates = m[pick].sum(1) / t[pick].sum(1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(rates[:, 0] > 0, rates[:, 1] / rates[:, 0],
                         np.where(rates[:, 1] > 0, np.inf, 1.0))
    lo, hi = np.percentile(ratio, [5, 95], method="inverted_cdf")
    return float(lo), float(hi)


def _clock(t: float) -> str:
    """Wall-clock time of day with tenths: 10:04:16.4."""
    return time.strftime("%H:%M:%S", time.localtime(t)) + f".{int(t % 1 * 10)}"


def _in_order(order: list[str], hs: list[dict], ds: list[dict]):
    """(arm, its block number from 1, the block) in the order the blocks ran."""
    seen = {"H": 0, "D": 0}
    for arm in order:
        seen[arm] += 1
        yield arm, seen[arm], (hs if arm == "H" else ds)[seen[arm] - 1]


if __name__ == "__main__":
    main()
