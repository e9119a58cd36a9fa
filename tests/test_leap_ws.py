"""``leap-ws`` against a real WebSocket server on 127.0.0.1 speaking the Leap v6 JSON protocol."""

from __future__ import annotations

import asyncio
import json
import sys
import threading
import time

import numpy as np
import pytest
from teleop_leap.hand import NOMINAL, PALM_DOWN, forward, hand_shape
from teleop_leap.mapper import IncrementalMapper
from teleop_leap.protocol import VERSION_MESSAGE, frame_json, hand_json, parse_frame
from teleop_leap.sources import LeapWsSource

from console import Mode, ModeEvent, PluginContext

LEFT_WRIST = np.array([-0.12, 0.25, 0.02])


class FakeLeapService:
    """A v6 tracking service on an ephemeral port; the test changes ``scene`` live."""

    def __init__(self) -> None:
        self.scene = {"left": 0, "right": np.array([0.010, 0.220, -0.030]), "bad": False,
                      "silent": False}
        self.sent = 0
        self.port = 0
        self.clients: list[str] = []
        self._ready = threading.Event()
        self._stop = threading.Event()
        self._shape = hand_shape(0.19, "left")
        self._thread = threading.Thread(target=self._main, daemon=True)
        self._thread.start()
        assert self._ready.wait(5.0)

    def _frame(self) -> str:
        sc = self.scene
        hands = []
        if sc["left"] is not None:
            joints = forward(self._shape, NOMINAL[sc["left"]], PALM_DOWN, LEFT_WRIST)
            hands.append(hand_json(1, "left", LEFT_WRIST + [0.06, 0, 0], PALM_DOWN, joints))
        if sc["right"] is not None:
            hands.append(hand_json(2, "right", sc["right"], PALM_DOWN, None))
        text = frame_json(self.sent, 1000 * self.sent, hands)
        if sc["bad"]:
            obj = json.loads(text)
            if obj["hands"]:
                obj["hands"][-1]["palmPosition"] = [1.0, "x", 2.0]
            text = json.dumps(obj)
        return text

    async def _handler(self, ws) -> None:
        await ws.send(VERSION_MESSAGE)
        self.clients.append(await ws.recv())  # the client's {"background": true}
        while not self._stop.is_set():
            if not self.scene["silent"]:
                await ws.send(self._frame())
                self.sent += 1
            await asyncio.sleep(0.009)  # ≈ 110 Hz

    def _main(self) -> None:
        from websockets.asyncio.server import serve

        async def run() -> None:
            async with serve(self._handler, "127.0.0.1", 0) as server:
                self.port = server.sockets[0].getsockname()[1]
                self._ready.set()
                while not self._stop.is_set():
                    await asyncio.sleep(0.02)

        asyncio.run(run())

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5.0)


@pytest.fixture(autouse=True)
def short_gil_switch():
    """The peer service runs in a thread of this process, so a ``read()`` may wait for the
    GIL up to one switch interval: 5 ms by default, the very bound the reads are held to
    (a read measured 5.1 ms once, on a loaded host). At 0.5 ms that wait stays far below
    it, and a read that waited on the socket (a frame every ≈ 9 ms) still would not."""
    old = sys.getswitchinterval()
    sys.setswitchinterval(0.0005)
    yield
    sys.setswitchinterval(old)


@pytest.fixture
def service():
    s = FakeLeapService()
    yield s
    s.close()


def _source(port: int, **opts) -> LeapWsSource:
    src = LeapWsSource({"url": f"ws://127.0.0.1:{port}", "debounce_frames": 5,
                        "reconnect_s": 0.1, **opts}, PluginContext(role="hand"))
    src.open()
    return src


def _pump(src, seconds, on_sample=None) -> tuple[list, float]:
    """Read like the engine at 500 Hz for ``seconds``; return samples and the slowest read."""
    out, worst = [], 0.0
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        t0 = time.perf_counter()
        s = src.read(time.monotonic_ns())
        worst = max(worst, time.perf_counter() - t0)
        if s is not None:
            out.append(s)
            if on_sample:
                on_sample(s)
        time.sleep(0.002)
    return out, worst


def test_protocol_round_trip_in_si_units():
    joints = forward(hand_shape(0.2, "left"), NOMINAL[4], PALM_DOWN, LEFT_WRIST)
    text = frame_json(7, 7000, [hand_json(1, "left", LEFT_WRIST, PALM_DOWN, joints)])
    frame = parse_frame(json.loads(text))
    assert frame.right is None and frame.frame_id == 7
    np.testing.assert_allclose(frame.left.joints, joints, atol=1e-12)
    np.testing.assert_allclose(frame.left.rotation, PALM_DOWN, atol=1e-12)
    obj = json.loads(text)
    obj["hands"][0]["palmNormal"] = [0.0, -2.0, 0.0]
    with pytest.raises(ValueError, match="palmNormal is not a unit vector"):
        parse_frame(obj)


def test_live_stream_gives_si_samples_and_debounced_gestures_without_blocking(service):
    src = _source(service.port)
    try:
        service.scene["left"] = 1  # task start, held
        samples, worst = _pump(src, 1.0)
        assert len(samples) > 40, len(samples)
        assert worst < 0.005, worst  # read() never waits on the socket
        s = samples[-1]
        assert s.kind == "hands" and float(s.values["right_present"]) == 1.0
        np.testing.assert_allclose(s.values["right_palm"], [0.010, 0.220, -0.030], atol=1e-9)
        events = [e for x in samples for e in x.events]
        assert events == [ModeEvent.START]  # once, after the debounce
        first = next(i for i, x in enumerate(samples) if x.events)
        assert first >= 4 and samples[first].gesture.debounce == 5
        assert samples[-1].gesture.name == "task start"
        assert json.loads(service.clients[0]) == {"background": True}
        h = src.health(time.monotonic_ns())
        assert h.connected and h.rate_hz > 50 and h.error == ""
    finally:
        src.close()
        src.close()


def test_hand_loss_and_service_silence_go_stale_then_stop_and_reanchor(service):
    src = _source(service.port, stop_on_loss_s=0.3)
    mapper = IncrementalMapper()
    try:
        service.scene["left"] = 0
        samples, _ = _pump(src, 0.4)
        assert samples and all(not x.events for x in samples)
        service.scene["right"] = None  # right hand leaves the view
        lost, _ = _pump(src, 0.6)
        stamps = {x.t_ns for x in lost[3:]}
        assert len(stamps) == 1  # the motion stamp stops advancing: the engine sees STALE
        assert sum(ModeEvent.STOP in x.events for x in lost) == 1
        service.scene["right"] = np.array([0.05, 0.25, 0.02])  # back, somewhere else
        back, _ = _pump(src, 0.3)
        assert back[-1].t_ns > max(stamps)
        from console import RobotState

        T = np.eye(4)
        T[:3, 3] = [0.4, 0.0, 0.25]
        st = RobotState(0, np.zeros(6), np.zeros(6), T, np.zeros(6), None, np.zeros(3),
                        np.zeros(3), 0.085)
        cmd = mapper.map({"hand": back[-1]}, Mode.COARSE, st, 0.002)
        assert cmd.reanchor and np.all(cmd.twist == 0)  # never a jump on reacquire
        # the service goes silent: frames without hands, so it ages and stops as well
        service.scene["silent"] = True
        quiet, worst = _pump(src, 0.6)
        assert worst < 0.005
        assert len(quiet) > 3 and all(float(x.values["right_present"]) == 0.0 for x in quiet[-3:])
        assert sum(ModeEvent.STOP in x.events for x in quiet) == 1
    finally:
        src.close()


def test_malformed_frames_are_counted_not_raised(service):
    src = _source(service.port)
    try:
        service.scene["bad"] = True
        _pump(src, 0.1)  # a good frame may still be in flight when the scene turns bad
        samples, _ = _pump(src, 0.4)
        h = src.health(time.monotonic_ns())
        assert h.drops > 10 and "palmPosition" in h.error and "not a number" in h.error
        assert all(float(x.values["right_present"]) == 0.0 for x in samples)
    finally:
        src.close()


def test_no_service_open_does_not_block_and_health_says_why():
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # nobody listens here once closed
    t0 = time.perf_counter()
    src = _source(port)
    try:
        assert time.perf_counter() - t0 < 0.1
        _pump(src, 0.3)
        h = src.health(time.monotonic_ns())
        assert not h.connected and f"127.0.0.1:{port}" in h.error
    finally:
        src.close()
    with pytest.raises(Exception, match="ws://"):
        LeapWsSource({"url": "http://127.0.0.1:6437"}).open()
