"""Controller fault → ROBOT_FAULT latch latency (issue 19: p99 ≤ 20 ms over ≥ 50 trials).

Starts ``teleop ur-sim`` on 127.0.0.61 and an engine session of ``profiles/ur5e-sim.toml``
ticking at 2 ms in this process. Per trial a fault is raised through the dashboard's
``sim ...`` commands (from a thread, so the loop ticks on); the latency is from the moment
the simulator raised it (``sim raised <kind>``: its ``time.monotonic_ns``, one clock for
both processes) to the end of the first tick whose governor has ROBOT_FAULT latched. The
fault is then cleared as an operator would (pendant), the backend restarts its program and
the latch is recovered. ``stall`` is detected after the backend's ``stale_s`` (given with
``--stale``; the simulator profile's 0.5 s allows for this shared machine).

Run: ``.venv/bin/python bench/ur_faults.py [trials] [--stale S] [--only KIND,...]``.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
HOST = "127.0.0.61"
FAULTS = {
    "protective_stop": ("sim protective_stop", ["unlock protective stop"]),
    "estop": ("sim estop", ["sim release", "power on", "brake release"]),
    "drop_link": ("sim drop_link", []),
    "stall": ("sim stall 1.0", []),
}


def _die_with_parent() -> None:
    """In the child: SIGTERM when the parent dies (Linux ``PR_SET_PDEATHSIG``), so a
    simulator never outlives the process that started it."""
    import ctypes

    ctypes.CDLL(None).prctl(1, signal.SIGTERM)


def dashboard(*commands: str) -> list[str]:
    with socket.create_connection((HOST, 29999), timeout=5) as s:
        f = s.makefile("rwb")
        f.readline()
        out = []
        for c in commands:
            f.write(c.encode() + b"\n")
            f.flush()
            out.append(f.readline().decode().strip())
        return out


def session(stale_s: float):
    from console.engine.session import Session
    from console.profiles import load_profile

    text = (ROOT / "profiles" / "ur5e-sim.toml").read_text()
    text = text.replace('host = "127.0.0.1"', f'host = "{HOST}"').replace(
        "stale_s = 0.5", f"stale_s = {stale_s}")
    path = Path(tempfile.mkdtemp()) / "ur.toml"
    path.write_text(text)
    s = Session(load_profile(str(path)), realtime=True)
    s.open()
    s.start_trial()
    return s


def tick_until(s, cond, timeout_s: float = 10.0) -> int:
    """Tick every 2 ms until ``cond()``; the monotonic ns at the end of that tick."""
    t_end = time.monotonic() + timeout_s
    next_t = time.monotonic()
    while True:
        s.tick(time.monotonic_ns())
        now = time.monotonic_ns()
        if cond():
            return now
        if time.monotonic() > t_end:
            raise TimeoutError("condition not reached")
        next_t += 0.002
        time.sleep(max(0.0, next_t - time.monotonic()))


def main() -> int:
    from console import Status

    args = [a for a in sys.argv[1:]]
    stale = 0.5
    if "--stale" in args:
        i = args.index("--stale")
        stale = float(args[i + 1])
        del args[i:i + 2]
    only = list(FAULTS)
    if "--only" in args:
        i = args.index("--only")
        only = args[i + 1].split(",")
        del args[i:i + 2]
    trials = int(args[0]) if args else 50
    load = open("/proc/loadavg").read().strip()
    sim = subprocess.Popen([sys.executable, "-m", "console.cli", "ur-sim", "--host", HOST,
                            "--duration", "3600"], cwd=ROOT, stdout=subprocess.PIPE, text=True,
                           preexec_fn=_die_with_parent)
    try:
        assert sim.stdout is not None and sim.stdout.readline().startswith("ur-sim:")
        box = [session(stale)]
        latched = lambda: Status.ROBOT_FAULT in box[0].governor.latched  # noqa: E731
        clean = lambda: box[0].state is not None and not box[0].state.robot_fault  # noqa: E731
        try:
            tick_until(box[0], lambda: box[0].ticks > 50)
            for kind in only:
                raise_cmd, clear = FAULTS[kind]
                lat = []
                spurious = 0
                while len(lat) < trials and spurious < trials:
                    s = box[0]
                    tick_until(s, clean)
                    s.governor.recover()
                    tick_until(s, lambda: box[0].ticks % 25 == 0)
                    if latched():  # a fault nobody raised (the loaded machine): not a trial
                        spurious += 1
                        print(f"  spurious: {s.governor.reasons}", flush=True)
                        continue
                    threading.Thread(target=dashboard, args=(raise_cmd,)).start()
                    t_latch = tick_until(s, latched)
                    raised = int(dashboard(f"sim raised {kind}")[0])
                    lat.append((t_latch - raised) * 1e-6)
                    if clear:
                        dashboard(*clear)
                    if kind == "drop_link":  # a fresh connection (see docs/decisions.md)
                        s.stop_trial()
                        s.close()
                        time.sleep(0.5)
                        box[0] = session(stale)
                a = np.array(lat)
                print(f"{kind:16s} n={a.size:3d}  p50 {np.percentile(a, 50):6.2f} ms  p99 "
                      f"{np.percentile(a, 99):6.2f} ms  max {a.max():6.2f} ms"
                      + (f"  ({spurious} spurious latches skipped)" if spurious else ""),
                      flush=True)
        finally:
            box[0].stop_trial()
            box[0].close()
    finally:
        sim.terminate()
        sim.wait(timeout=20)
    print(f"load before: {load}; after: {open('/proc/loadavg').read().strip()} "
          f"({os.cpu_count()} cores); stale_s {stale}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
