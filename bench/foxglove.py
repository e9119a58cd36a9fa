"""Cost of the Foxglove channels in the tick (DESIGN.md §13, §15), same run, same recorder.

One engine session (default ``demo-leap``) ticks in simulated time; blocks of ``BLOCK``
ticks alternate between

- ``off``: no recording;
- ``plain``: recording with the backend's and the mapper's ``frames()`` answering nothing
  (``/tf`` with the tool and the objects only, as before the Foxglove scenes);
- ``fox``: recording as the engine does it (every link and operator frame on ``/tf`` at
  50 Hz; ``/scene/force``, ``/robot/force`` and ``/log`` are derived by the writer
  process and cost the tick nothing but their share of the hand-over),

and reports the median wall time and tick-thread CPU time per tick of each, the paired
ratios (each block against its neighbours), the writer process's CPU per recorded tick
over the whole run, messages per tick, and the load average.

``--live``: the same session paced at 500 Hz while streaming (``--foxglove`` on loopback;
the client in a process of its own): the tick's mean and median with no client, with a
client reading everything, and with a client that stopped reading (the SDK's per-client
backlog drops for it; the loop must not notice); target ≤ 2 % beside streaming alone.

Run: ``.venv/bin/python bench/foxglove.py [PROFILE] [TICKS]`` or ``... --live [PROFILE]``.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

BLOCK = 250
CONDITIONS = ("off", "plain", "off", "fox")


def _proc_cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _paired(blocks: list[tuple[str, float]], cond: str, base: str) -> float:
    """Median over ``cond`` blocks of their value over the mean of the ``base`` blocks
    nearest before and after."""
    out = []
    for i, (c, v) in enumerate(blocks):
        if c != cond:
            continue
        near = [x for j, (b, x) in enumerate(blocks) if b == base and abs(j - i) <= 2]
        if near:
            out.append(v / statistics.mean(near))
    return statistics.median(out) - 1.0 if out else float("nan")


def main(profile_name: str = "demo-leap", ticks: int = 20_000) -> dict:
    from console.engine import Session
    from console.profiles import load_profile
    from console.recording import open_reader

    load0 = os.getloadavg()
    session = Session(load_profile(profile_name), seed=0)
    session.open()
    session.start_trial()
    path = Path(tempfile.mkdtemp(prefix="bench-fox-")) / "bench.mcap"
    session.record_path = path
    session._open_recording()
    rec = session.recorder
    backend, mapper = session.backend, session.mapper
    writer_cpu0 = _proc_cpu_s(rec._proc.pid)
    wall: dict[str, list[float]] = {c: [] for c in CONDITIONS}
    cpu: dict[str, list[float]] = {c: [] for c in CONDITIONS}
    blocks_w: list[tuple[str, float]] = []
    blocks_c: list[tuple[str, float]] = []
    period = session.period_ns
    k = i = rec_ticks = 0
    session.recorder = None
    for _ in range(BLOCK):
        session.tick(k * period)
        k += 1
    while k < ticks + BLOCK:
        cond = CONDITIONS[i % len(CONDITIONS)]
        i += 1
        session.recorder = None if cond == "off" else rec
        if cond == "plain":  # instance attributes shadow the methods: nothing to report
            backend.frames = lambda state: {}  # type: ignore[method-assign]
            mapper.frames = lambda: {}  # type: ignore[method-assign]
        else:
            vars(backend).pop("frames", None)
            vars(mapper).pop("frames", None)
        w0, m0 = time.perf_counter(), time.thread_time()
        for _ in range(BLOCK):
            session.tick(k * period)
            k += 1
        w, m = (time.perf_counter() - w0) / BLOCK, (time.thread_time() - m0) / BLOCK
        wall[cond].append(w)
        cpu[cond].append(m)
        blocks_w.append((cond, w))
        blocks_c.append((cond, m))
        rec_ticks += BLOCK if cond != "off" else 0
    vars(backend).pop("frames", None)
    vars(mapper).pop("frames", None)
    rec.flush()
    time.sleep(0.3)
    writer_cpu = _proc_cpu_s(rec._proc.pid) - writer_cpu0
    rec.close()
    session.recorder = None
    session.close()
    r = open_reader(path)
    n_msgs = sum(r.counts.values())
    counts = dict(r.counts)
    shutil.rmtree(path.parent)
    med = {c: statistics.median(v) * 1e6 for c, v in wall.items()}
    med_cpu = {c: statistics.median(v) * 1e6 for c, v in cpu.items()}
    return {
        "profile": profile_name, "block": BLOCK, "recorded_ticks": rec_ticks,
        **{f"tick_wall_us_{c}": med[c] for c in ("off", "plain", "fox")},
        **{f"tick_cpu_us_{c}": med_cpu[c] for c in ("off", "plain", "fox")},
        "fox_vs_plain_wall": _paired(blocks_w, "fox", "off") - _paired(blocks_w, "plain", "off"),
        "fox_vs_plain_cpu": _paired(blocks_c, "fox", "off") - _paired(blocks_c, "plain", "off"),
        "plain_vs_off_cpu": _paired(blocks_c, "plain", "off"),
        "fox_vs_off_cpu": _paired(blocks_c, "fox", "off"),
        "fox_minus_plain_cpu_us": med_cpu["fox"] - med_cpu["plain"],
        "messages_per_recorded_tick": n_msgs / max(rec_ticks, 1),
        "tf_messages": counts.get("/tf", 0), "writer_cpu_us_per_recorded_tick":
            writer_cpu / max(rec_ticks, 1) * 1e6,
        "load_before": load0, "load_after": os.getloadavg(),
    }


def _client(url: str, read: bool, ready: Any, stop: Any) -> None:
    """A Foxglove client on loopback subscribed to every channel: reading all it gets, or
    (``read`` False) never reading again after the advertisement."""
    import asyncio
    import json

    import websockets

    async def go() -> None:
        async with websockets.connect(url, subprotocols=["foxglove.sdk.v1"],
                                      max_size=None) as ws:
            while True:
                msg = await ws.recv()
                if isinstance(msg, str) and json.loads(msg)["op"] == "advertise":
                    ids = [c["id"] for c in json.loads(msg)["channels"]]
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                        {"id": i, "channelId": c} for i, c in enumerate(ids)]}))
                    break
            ready.set()
            while not stop.is_set():
                if read:
                    with contextlib.suppress(asyncio.TimeoutError):
                        await asyncio.wait_for(ws.recv(), 0.2)
                else:
                    await asyncio.sleep(0.05)

    with contextlib.suppress(Exception):  # a stalled client may be disconnected
        asyncio.run(go())


def live(profile_name: str = "demo-leap", blocks: int = 12) -> dict:
    """Tick cost while streaming live: no client, a client reading, a client that stopped
    reading (``blocks`` blocks of ``BLOCK`` ticks each, paced at 500 Hz, in turn)."""
    from console.engine import Session
    from console.profiles import load_profile

    load0 = os.getloadavg()
    session = Session(load_profile(profile_name), seed=0, realtime=True)
    session.foxglove = ("127.0.0.1", 0)
    session.open()
    session.start_trial()
    url = session.recorder.live["url"]
    out: dict = {"profile": profile_name, "url": url}
    for cond in ("alone", "reading", "stalled"):
        ctx = multiprocessing.get_context("spawn")  # its own process: no GIL shared
        stop, ready = ctx.Event(), ctx.Event()
        t = None
        if cond != "alone":
            t = ctx.Process(target=_client, args=(url, cond == "reading", ready, stop),
                            daemon=True)
            t.start()
            ready.wait(10)
            time.sleep(0.5)
        m0 = session.deadline_misses
        parts = []
        for _ in range(blocks):  # the ring of tick times holds a block
            first = session.ticks
            session.run_realtime(until=lambda first=first: session.ticks - first >= BLOCK)
            ring = session.tick_ns
            parts.append(ring[first % len(ring):session.ticks % len(ring)] / 1e3)
        ticks = np.concatenate(parts)
        out[f"tick_p50_us_{cond}"] = float(statistics.median(ticks)) if len(ticks) else 0.0
        out[f"tick_mean_us_{cond}"] = float(ticks.mean()) if len(ticks) else 0.0
        out[f"misses_{cond}"] = session.deadline_misses - m0
        out[f"clients_{cond}"] = session.recorder.live.get("clients")
        stop.set()
        if t is not None:
            t.join(5)
            if t.is_alive():
                t.kill()
                t.join()
    for cond in ("reading", "stalled"):
        out[f"overhead_{cond}_vs_alone"] = (out[f"tick_mean_us_{cond}"]
                                            / out["tick_mean_us_alone"] - 1.0)
    out["dropped"] = session.recorder.dropped
    session.close()
    out["load_before"], out["load_after"] = load0, os.getloadavg()
    return out


if __name__ == "__main__":
    args = sys.argv[1:]
    if args and args[0] == "--live":
        res = live(*(args[1:2] or ["demo-leap"]))
    else:
        res = main(args[0] if args else "demo-leap", int(args[1]) if len(args) > 1 else 20_000)
    for key, value in res.items():
        print(f"{key:>34}: {value:.4g}" if isinstance(value, float) else f"{key:>34}: {value}")
