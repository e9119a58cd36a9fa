"""``leap-ws`` against a real WebSocket server on 127.0.0.1 speaking the Leap v6 JSON protocol."""

from __future__ import annotations

import asyncio
import json
import multiprocessing
import sys
import time

import numpy as np
import pytest
from teleop_leap.hand import NOMINAL, PALM_DOWN, forward, hand_shape
from teleop_leap.mapper import IncrementalMapper
from teleop_leap.protocol import VERSION_MESSAGE, frame_json, hand_json, parse_frame
from teleop_leap.sources import LeapWsSource

from console import Mode, ModeEvent, PluginContext, check_sample

LEFT_WRIST = np.array([-0.12, 0.25, 0.02])


class FakeLeapService:
    """A v6 tracking service on an ephemeral port, in its own process (as the real service
    runs: its frames never hold this process's GIL); ``set`` changes the scene live."""

    def __init__(self) -> None:
        ctx = multiprocessing.get_context("spawn")
        self._control, child = ctx.Pipe()
        self._clients = ctx.Queue()
        self._proc = ctx.Process(target=_serve_leap, args=(child, self._clients), daemon=True)
        self._proc.start()
        assert self._control.poll(10.0), "the fake Leap service did not start"
        self.port = self._control.recv()
        self.clients: list[str] = []

    def set(self, **scene: object) -> None:
        """Change the scene (``left`` gesture index or None, ``right`` palm or None, ``bad``,
        ``silent``) from the next frame on."""
        self._control.send(scene)

    def client_messages(self) -> list[str]:
        """What the clients sent after the version message (their ``{"background": …}``)."""
        while not self._clients.empty():
            self.clients.append(self._clients.get_nowait())
        return self.clients

    def close(self) -> None:
        self._control.send(None)
        self._proc.join(5.0)
        if self._proc.is_alive():
            self._proc.kill()


def _serve_leap(control, clients) -> None:  # runs in the service's process
    from websockets.asyncio.server import serve

    scene = {"left": 0, "right": np.array([0.010, 0.220, -0.030]), "bad": False,
             "silent": False}
    shape = hand_shape(0.19, "left")
    sent = 0
    stop = False

    def frame() -> str:
        hands = []
        if scene["left"] is not None:
            joints = forward(shape, NOMINAL[scene["left"]], PALM_DOWN, LEFT_WRIST)
            hands.append(hand_json(1, "left", LEFT_WRIST + [0.06, 0, 0], PALM_DOWN, joints))
        if scene["right"] is not None:
            hands.append(hand_json(2, "right", scene["right"], PALM_DOWN, None))
        text = frame_json(sent, 1000 * sent, hands)
        if scene["bad"]:
            obj = json.loads(text)
            if obj["hands"]:
                obj["hands"][-1]["palmPosition"] = [1.0, "x", 2.0]
            text = json.dumps(obj)
        return text

    async def handler(ws) -> None:
        nonlocal sent
        await ws.send(VERSION_MESSAGE)
        clients.put(await ws.recv())  # the client's {"background": true}
        while not stop:
            if not scene["silent"]:
                await ws.send(frame())
                sent += 1
            await asyncio.sleep(0.009)  # ≈ 110 Hz

    async def run() -> None:
        nonlocal stop
        async with serve(handler, "127.0.0.1", 0) as server:
            control.send(server.sockets[0].getsockname()[1])
            while not stop:
                while control.poll():
                    change = control.recv()
                    if change is None:
                        stop = True
                        break
                    scene.update(change)
                await asyncio.sleep(0.002)

    asyncio.run(run())


@pytest.fixture(autouse=True)
def short_gil_switch():
    """The source's receiver thread shares this process's GIL, so a ``read()`` may wait
    for it up to one switch interval: 5 ms by default, the very bound the reads are held
    to. At 0.5 ms that wait stays far below it, and a read that waited on the socket (a
    frame every ≈ 9 ms) still would not. (The service itself runs in its own process:
    with it in a thread here, reads of 5.1 and 5.35 ms were measured on a busy host.)"""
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


@pytest.mark.timing
def test_live_stream_gives_si_samples_and_debounced_gestures_without_blocking(service):
    src = _source(service.port)
    try:
        service.set(left=1)  # task start, held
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
        assert json.loads(service.client_messages()[0]) == {"background": True}
        h = src.health(time.monotonic_ns())
        assert h.connected and h.rate_hz > 50 and h.error == ""
    finally:
        src.close()
        src.close()


def test_live_samples_pass_the_bounds_and_a_palm_5_m_away_does_not(service):
    src = _source(service.port)
    try:
        service.set(left=1)
        samples, _ = _pump(src, 0.6)
        service.set(right=np.array([0.010, 5.0, -0.030]))  # a tracking glitch, far away
        far, _ = _pump(src, 0.4)
    finally:
        src.close()
    assert len(samples) > 20
    previous = None
    for s in samples:
        assert check_sample(s, LeapWsSource.bounds, previous) == "", s
        previous = s
    problems = {check_sample(s, LeapWsSource.bounds, None) for s in far[5:]}
    assert problems == {"right_palm[1] = 5 outside [-1.2, 1.2]"}, problems


@pytest.mark.timing
def test_hand_loss_and_service_silence_go_stale_then_stop_and_reanchor(service):
    src = _source(service.port, stop_on_loss_s=0.3)
    mapper = IncrementalMapper()
    try:
        service.set(left=0)
        samples, _ = _pump(src, 0.4)
        assert samples and all(not x.events for x in samples)
        service.set(right=None)  # right hand leaves the view
        lost, _ = _pump(src, 0.6)
        stamps = {x.t_ns for x in lost[3:]}
        assert len(stamps) == 1  # the motion stamp stops advancing: the engine sees STALE
        assert sum(ModeEvent.STOP in x.events for x in lost) == 1
        service.set(right=np.array([0.05, 0.25, 0.02]))  # back, somewhere else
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
        service.set(silent=True)
        quiet, worst = _pump(src, 0.6)
        assert worst < 0.005
        assert len(quiet) > 3 and all(float(x.values["right_present"]) == 0.0 for x in quiet[-3:])
        assert sum(ModeEvent.STOP in x.events for x in quiet) == 1
    finally:
        src.close()


def test_malformed_frames_are_counted_not_raised(service):
    src = _source(service.port)
    try:
        service.set(bad=True)
        _pump(src, 0.1)  # a good frame may still be in flight when the scene turns bad
        samples, _ = _pump(src, 0.4)
        h = src.health(time.monotonic_ns())
        assert h.drops > 10 and "palmPosition" in h.error and "not a number" in h.error
        assert all(float(x.values["right_present"]) == 0.0 for x in samples)
    finally:
        src.close()


@pytest.mark.timing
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
