"""Live streaming: a real ``teleop run --realtime --foxglove`` served by foxglove-sdk's
WebSocket server, a real client (the ``websockets`` library, Foxglove's subprotocol) on
loopback, the connection dropped mid-stream; the address rules; the status line."""

from __future__ import annotations

import asyncio
import json
import os
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

from console.recording.live import exposure_warning, is_loopback, parse_address

pytest.importorskip("foxglove")
websockets = pytest.importorskip("websockets")

ROOT = Path(__file__).resolve().parents[1]
SUBPROTOCOL = "foxglove.sdk.v1"
"""What foxglove-sdk 0.30's server speaks (it refuses the older foxglove.websocket.v1)."""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_addresses_default_to_this_machine_and_other_hosts_are_warned() -> None:
    assert parse_address(None) == parse_address("") == ("127.0.0.1", 8765)
    assert parse_address("9000") == ("127.0.0.1", 9000)
    assert parse_address("0.0.0.0:9001") == ("0.0.0.0", 9001)
    assert parse_address("[::1]:9002") == ("::1", 9002)
    assert parse_address("localhost") == ("localhost", 8765)
    with pytest.raises(ValueError, match="port 'x' is not a number"):
        parse_address("host:x")
    with pytest.raises(ValueError, match="0..65535"):
        parse_address("host:70000")
    assert is_loopback("127.0.0.2") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.5")
    assert exposure_warning("127.0.0.1", 8765) == ""
    assert "every machine that can reach this one" in exposure_warning("0.0.0.0", 8765)


def _teleop(*args: str) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(ROOT / "plugins"),
                                                        os.environ.get("PYTHONPATH", "")])}
    return subprocess.Popen([sys.executable, "-m", "console.cli", *args], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_a_bad_address_is_one_line_and_a_wide_one_a_warning() -> None:
    bad = _teleop("run", "--profile", "demo-point", "--foxglove", "host:x", "--duration", "0.1")
    out, err = bad.communicate(timeout=60)
    assert bad.returncode == 2 and err.strip().splitlines()[-1].endswith(
        "--foxglove 'host:x': the port 'x' is not a number"), err
    port = _free_port()
    wide = _teleop("run", "--profile", "demo-point", "--foxglove", f"0.0.0.0:{port}",
                   "--duration", "0.2", "--json")
    out, err = wide.communicate(timeout=60)
    assert wide.returncode in (0, 3), err  # (3: a latched fault on a loaded machine)
    assert f"teleop: warning: --foxglove 0.0.0.0:{port} serves the session live" in err
    assert json.loads(out)["foxglove"].startswith(f"ws://0.0.0.0:{port}")


async def _client(port: int, seconds: float) -> tuple[set[str], dict[str, list[int]]]:
    """Connect, take the advertisement, subscribe to everything, count messages for
    ``seconds``, then drop the connection (no close handshake)."""
    deadline = time.monotonic() + 30
    while True:
        try:
            ws = await websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL],
                                          open_timeout=5)
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.1)
    assert ws.subprotocol == SUBPROTOCOL
    topics: dict[int, str] = {}
    subs: dict[int, str] = {}
    times: dict[str, list[int]] = {}
    end = None
    while end is None or time.monotonic() < end:
        msg = await asyncio.wait_for(ws.recv(), 10)
        if isinstance(msg, str):
            op = json.loads(msg)
            if op["op"] == "advertise":
                topics.update({c["id"]: c["topic"] for c in op["channels"]})
                new = [{"id": len(subs) + i, "channelId": cid}
                       for i, cid in enumerate(c["id"] for c in op["channels"])]
                subs.update({s["id"]: topics[s["channelId"]] for s in new})
                await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                end = time.monotonic() + seconds
        elif msg[0] == 1:  # message data: op, subscription id, log time (ns), payload
            sub, t_ns = struct.unpack_from("<IQ", msg, 1)
            times.setdefault(subs[sub], []).append(t_ns)
    ws.transport.abort()  # dropped mid-stream, as a crashed viewer would
    return set(topics.values()), times


@pytest.mark.timing
def test_a_client_gets_the_run_live_and_dropping_it_does_not_stop_the_run() -> None:
    port = _free_port()
    run = _teleop("run", "--profile", "demo-point", "--task", "free", "--realtime",
                  "--duration", "6", "--foxglove", f"127.0.0.1:{port}", "--json")
    try:
        advertised, times = asyncio.run(_client(port, 2.0))
        assert run.poll() is None, "the run ended with the client"
        out, err = run.communicate(timeout=60)
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
    assert {"/tf", "/scene", "/scene/force", "/robot/eef", "/log"} <= advertised
    assert "/scene" in times  # the latest scene, sent to the new subscriber
    span = {t: (v[-1] - v[0]) / 1e9 for t, v in times.items() if len(v) > 1}
    rate = {t: (len(times[t]) - 1) / s for t, s in span.items() if s > 0}
    assert 300 < rate["/robot/eef"] < 600, rate  # the 500 Hz tick, ticks missed under load
    assert 30 < rate["/tf"] < 60, rate  # 50 Hz
    report = json.loads(out)
    assert run.returncode in (0, 3), err  # (3: a fault latched on a loaded machine)
    assert report["wall_time_s"] > 5.5 and report["ticks"] > 2000, report  # it went on
    assert report["foxglove"] == f"ws://127.0.0.1:{port}  0 clients"


def test_the_status_panel_names_the_server_and_its_clients() -> None:
    from console.app import views
    from console.types import Snapshot

    view = views.StatusView.from_snapshot(Snapshot(live="ws://127.0.0.1:8765  2 clients"))
    assert "foxglove ws://127.0.0.1:8765  2 clients" in views.render_status(view, 60).plain
    assert "foxglove" not in views.render_status(views.StatusView(), 60).plain


def test_the_consoles_engine_streams_and_its_snapshot_counts_the_client() -> None:
    """``teleop console --foxglove``'s engine (its own process, streaming only here)."""
    from console.engine import start_engine
    from console.profiles import load_profile

    port = _free_port()
    handle = start_engine(load_profile(str(ROOT / "profiles" / "demo-point.toml")),
                          transport="process", seed=1, foxglove=("127.0.0.1", port))
    try:
        deadline = time.monotonic() + 30
        while handle.latest() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert handle.latest() is not None, handle.error()
        assert handle.latest().live.startswith(f"ws://127.0.0.1:{port}")

        async def watch() -> tuple[set[str], dict[str, list[int]], str]:
            task = asyncio.ensure_future(_client(port, 1.5))
            seen = ""
            while not task.done():  # the status line while the client is subscribed
                await asyncio.sleep(0.1)
                snap = handle.latest()
                seen = snap.live if snap and "1 client" in snap.live else seen
            return (*task.result(), seen)

        advertised, times, seen = asyncio.run(watch())
        assert {"/tf", "/scene"} <= advertised and len(times["/robot/eef"]) > 200
        assert seen == f"ws://127.0.0.1:{port}  1 client"
    finally:
        handle.close()
    assert handle.error() == ""
