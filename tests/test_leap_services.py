"""``leap-ws`` against WebSocket peers on 127.0.0.1 that behave like each real service.

Each peer runs in its own process (started by spawn, as the real service runs) and serves
per path: ``v6`` (the version message, then device events and frames), ``v1`` (what the
Leap service serves on ``/``: ``{"version": 1}`` and v1 frames, whose hands carry no
``type``) or ``close`` (Ultraleap's WebSocket bridge: any path but ``/v6.json`` is closed
with 1000). The frames are built with the documented v6 layout (``hand_json`` /
``frame_json``), then edited the way a real service differs (fields missing, confidence).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import math
import multiprocessing
import sys
import time
from urllib.parse import urlsplit

import numpy as np
import pytest
from teleop_leap.cli import configure
from teleop_leap.features import bending_angles
from teleop_leap.hand import NOMINAL, PALM_DOWN, forward, hand_shape
from teleop_leap.mapper import IncrementalMapper
from teleop_leap.pipeline import ENROLL_HINT, NO_FINGER_DATA, REJECTED_HINT_S
from teleop_leap.protocol import (
    DEFAULT_URL,
    DeviceState,
    FrameError,
    ServiceVersion,
    frame_json,
    hand_json,
    parse_frame,
    parse_message,
)
from teleop_leap.sources import LeapSimSource, LeapWsSource
from teleop_leap.training import load_model

from console import Mode, PluginContext, RobotState
from console.app.views import GestureView, StatusView, render_gesture, render_status
from console.recording import Recorder, open_reader
from console.types import Snapshot

LEFT_WRIST = np.array([-0.12, 0.25, 0.02])
RIGHT_PALM = np.array([0.010, 0.220, -0.030])
SHAPE = hand_shape(0.19, "left")
V6_HELLO = json.dumps({"version": 6, "serviceVersion": "5.17.1"})


def left_joints(flex: np.ndarray) -> np.ndarray:
    return forward(SHAPE, flex, PALM_DOWN, LEFT_WRIST)


def frame(left_flex: np.ndarray | None = NOMINAL[1], right: np.ndarray | None = RIGHT_PALM,
          right_fingers: bool = True, edit=None) -> str:
    """A documented v6 frame: a left hand with ``left_flex`` and a right palm at ``right``
    (with finger joints when ``right_fingers``); ``edit(obj)`` changes the decoded frame."""
    hands = []
    if left_flex is not None:
        hands.append(hand_json(1, "left", LEFT_WRIST + [0.06, 0, 0], PALM_DOWN,
                               left_joints(left_flex)))
    if right is not None:
        joints = forward(hand_shape(0.19, "right"), NOMINAL[0], PALM_DOWN, right) \
            if right_fingers else None
        hands.append(hand_json(2, "right", right, PALM_DOWN, joints))
    text = frame_json(1, 1000, hands)
    if edit is None:
        return text
    obj = json.loads(text)
    edit(obj)
    return json.dumps(obj)


def v1_frame() -> str:
    """A protocol v1 frame: hands without ``type``, pointables without bones or type."""
    obj = json.loads(frame())
    for h in obj["hands"]:
        del h["type"]
    obj["pointables"] = [{"id": p["id"], "handId": p["handId"], "tipPosition": p["tipPosition"],
                          "direction": [0.0, 0.0, -1.0], "length": 50.0}
                         for p in obj["pointables"]]
    return json.dumps(obj)


def device_event(attached: bool, streaming: bool) -> str:
    return json.dumps({"event": {"type": "deviceEvent", "state": {
        "attached": attached, "streaming": streaming, "id": "LP12345678", "type": "Peripheral"}}})


class Service:
    """A tracking service on an ephemeral port of 127.0.0.1, in its own process.

    Args:
        paths: path -> ``"v6"``, ``"v1"`` or ``"close"``; ``"*"`` for any other path.
    """

    def __init__(self, paths: dict[str, str], hello: str = V6_HELLO) -> None:
        ctx = multiprocessing.get_context("spawn")
        self._control, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve, args=(child, paths, hello, frame(),
                                                      v1_frame()), daemon=True)
        self._proc.start()
        assert self._control.poll(10.0), "the service did not start"
        self.port = self._control.recv()

    def url(self, path: str) -> str:
        return f"ws://127.0.0.1:{self.port}{path}"

    def frames(self, *texts: str) -> None:
        """Send these frames in turn from now on (at ≈ 110 Hz, repeating the last one)."""
        self._control.send(("frames", list(texts)))

    def event(self, text: str) -> None:
        """Send this message once to the clients, and to every client that connects."""
        self._control.send(("event", text))

    def close(self) -> None:
        self._control.send(None)
        self._proc.join(5.0)
        if self._proc.is_alive():
            self._proc.kill()


def _serve(control, paths, hello, first, v1) -> None:  # runs in the service's process
    from websockets.asyncio.server import serve
    from websockets.exceptions import ConnectionClosed

    frames, events = [first], []
    stop = False

    async def handler(ws) -> None:
        with contextlib.suppress(ConnectionClosed):  # the client left
            await talk(ws)

    async def talk(ws) -> None:
        kind = paths.get(ws.request.path, paths.get("*", "close"))
        if kind == "close":
            await ws.close(1000)
            return
        await ws.send(json.dumps({"version": 1}) if kind == "v1" else hello)
        sent_events, k = 0, 0
        while not stop:
            if kind == "v1":
                await ws.send(v1)
            else:
                while sent_events < len(events):
                    await ws.send(events[sent_events])
                    sent_events += 1
                await ws.send(frames[min(k, len(frames) - 1)])
                k += 1
            await asyncio.sleep(0.009)

    async def run() -> None:
        nonlocal stop, frames
        async with serve(handler, "127.0.0.1", 0) as server:
            control.send(server.sockets[0].getsockname()[1])
            while not stop:
                while control.poll():
                    change = control.recv()
                    if change is None:
                        stop = True
                        break
                    what, value = change
                    if what == "frames":
                        frames = value
                    else:
                        events.append(value)
                await asyncio.sleep(0.002)

    asyncio.run(run())


@pytest.fixture(autouse=True)
def short_gil_switch():
    """The receiver thread shares this process's GIL (see tests/test_leap_ws.py)."""
    old = sys.getswitchinterval()
    sys.setswitchinterval(0.0005)
    yield
    sys.setswitchinterval(old)


def _source(url: str, **opts) -> LeapWsSource:
    src = LeapWsSource({"url": url, "debounce_frames": 5, "reconnect_s": 0.1, **opts},
                       PluginContext(role="hand"))
    src.open()
    return src


def _until(src, done, timeout: float = 5.0, clock=time.monotonic_ns) -> list:
    """Read like the engine at 500 Hz (engine time from ``clock``) until ``done(samples)``
    holds, at most ``timeout`` s; return the samples read."""
    out: list = []
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end and not done(out):
        s = src.read(clock())
        if s is not None:
            out.append(s)
        time.sleep(0.002)
    return out


def _pump(src, seconds: float) -> list:
    """Read like the engine at 500 Hz for ``seconds``."""
    return _until(src, lambda _: False, seconds)


def _present(samples: list, palm: np.ndarray = RIGHT_PALM) -> bool:
    """The newest sample carries the right palm at ``palm``."""
    return bool(samples) and "right_palm" in samples[-1].values and bool(
        np.allclose(samples[-1].values["right_palm"], palm, atol=1e-9))


def _error(src, text: str):
    """A ``done`` for ``_until``: the source's health error contains ``text``."""
    return lambda _: text in src.health(time.monotonic_ns()).error


def _status_line(src, now_ns: int | None = None) -> str:
    """The status panel's row of the source, as the operator reads it."""
    snap = Snapshot(sources=(src.health(time.monotonic_ns() if now_ns is None else now_ns),))
    return render_status(StatusView.from_snapshot(snap), width=400).plain.splitlines()[1]


def _state() -> RobotState:
    T = np.eye(4)
    T[:3, 3] = [0.4, 0.0, 0.25]
    return RobotState(0, np.zeros(6), np.zeros(6), T, np.zeros(6), None, np.zeros(3),
                      np.zeros(3), 0.085)


def test_the_default_url_reads_a_bridge_that_serves_only_v6_json():
    assert urlsplit(DEFAULT_URL).path == "/v6.json" and urlsplit(DEFAULT_URL).port == 6437
    assert LeapWsSource({}).opts["url"] == DEFAULT_URL
    service = Service({"/v6.json": "v6"})  # any other path: closed with 1000
    try:
        src = _source(DEFAULT_URL.replace(":6437", f":{service.port}"))
        try:
            samples = _until(src, lambda got: len(got) > 20 and _present(got))
            h = src.health(time.monotonic_ns())
        finally:
            src.close()
        assert len(samples) > 20 and float(samples[-1].values["right_present"]) == 1.0
        np.testing.assert_allclose(samples[-1].values["right_palm"], RIGHT_PALM, atol=1e-9)
        assert h.connected and h.error == "" and src.bad_frames == 0
        assert h.note == "service v6 5.17.1"
        # the old default, without a path: the bridge closes it, and the line says why
        url = f"ws://127.0.0.1:{service.port}"
        src = _source(url)
        try:
            samples = _until(src, _error(src, "closed"))
            samples += _pump(src, 0.3)
            h = src.health(time.monotonic_ns())
            row = _status_line(src)
        finally:
            src.close()
    finally:
        service.close()
    assert all(float(s.values["right_present"]) == 0.0 for s in samples)
    assert not h.connected and src.bad_frames == 0
    assert h.error == (f"{url}: the service closed the connection (code 1000) before its "
                       "version message; Ultraleap's WebSocket bridge serves only the path "
                       "/v6.json"), h.error
    assert "DISCONNECTED: " + h.error in row


def test_v1_on_root_is_told_apart_and_never_counted_as_bad_frames():
    service = Service({"/": "v1", "/v6.json": "v6"})  # the Leap service: v1 on /, v6 on /v6.json
    try:
        url = service.url("/")
        src = _source(url)
        try:
            samples = _until(src, _error(src, "v1"))
            samples += _pump(src, 0.3)
            h = src.health(time.monotonic_ns())
        finally:
            src.close()
        assert h.error == (f"{url}: the service speaks protocol v1, leap-ws reads v6 (the Leap "
                           "service serves v1 on '/': use the path /v6.json)"), h.error
        assert not h.connected and src.bad_frames == 0 and h.note == "service v1"
        assert all(float(s.values["right_present"]) == 0.0 for s in samples)
        src = _source(service.url("/v6.json"))
        try:
            samples = _until(src, _present)
            h = src.health(time.monotonic_ns())
        finally:
            src.close()
        assert h.connected and h.error == "" and float(samples[-1].values["right_present"]) == 1
    finally:
        service.close()


def test_another_version_is_one_line_naming_both():
    service = Service({"*": "v6"}, hello=json.dumps({"version": 7, "serviceVersion": "9.0.0"}))
    try:
        url = service.url("/v6.json")
        src = _source(url)
        try:
            samples = _until(src, _error(src, "v7"))
            samples += _pump(src, 0.3)
            h = src.health(time.monotonic_ns())
        finally:
            src.close()
    finally:
        service.close()
    assert h.error == f"{url}: the service speaks protocol v7, leap-ws reads v6"
    assert "\n" not in h.error and not h.connected and src.bad_frames == 0
    assert all(float(s.values["right_present"]) == 0.0 for s in samples)


def test_device_events_show_in_the_status_and_are_not_bad_frames():
    service = Service({"/v6.json": "v6"})
    try:
        service.event(device_event(attached=True, streaming=False))
        src = _source(service.url("/v6.json"))
        try:
            _until(src, _error(src, "not streaming"))
            h = src.health(time.monotonic_ns())
            assert h.error == "device Peripheral LP12345678 attached, not streaming", h.error
            service.event(device_event(attached=True, streaming=True))
            samples = _until(src, lambda got: _present(got) and ", streaming" in src.health(
                time.monotonic_ns()).note)
            h = src.health(time.monotonic_ns())
            row = _status_line(src)
            assert h.error == "" and src.bad_frames == 0 and h.connected
            assert h.note == ("service v6 5.17.1; device Peripheral LP12345678 attached, "
                                "streaming")
            assert row.endswith(" · " + h.note), row  # (ok, or STALE on a loaded host)
            assert float(samples[-1].values["right_present"]) == 1.0
            service.event(json.dumps({"event": {"type": "deviceConnect", "state": False}}))
            _until(src, _error(src, "no device"))
            h = src.health(time.monotonic_ns())
            assert h.error == "the tracking service reports no device attached"
            assert src.bad_frames == 0
        finally:
            src.close()
    finally:
        service.close()


def test_a_bad_frame_error_clears_once_good_frames_arrive():
    def garble(obj):
        obj["hands"][-1]["palmPosition"] = [1.0, "x", 2.0]

    service = Service({"/v6.json": "v6"})
    try:
        src = _source(service.url("/v6.json"))
        try:
            service.frames(frame(edit=garble))
            _until(src, lambda _: src.bad_frames > 5)
            h = src.health(time.monotonic_ns())
            assert "palmPosition" in h.error and h.drops > 5 and src.bad_frames > 5
            service.frames(frame())
            samples = _until(src, lambda got: _present(got) and src.health(
                time.monotonic_ns()).error == "")
            h2 = src.health(time.monotonic_ns())
        finally:
            src.close()
    finally:
        service.close()
    assert h2.error == "" and float(samples[-1].values["right_present"]) == 1.0


def _strip_bones(obj):  # an early v6 service: no carpPosition, no btipPosition
    for p in obj["pointables"]:
        del p["carpPosition"], p["btipPosition"]


def _strip_types(obj):  # pointables without a finger type
    for p in obj["pointables"]:
        del p["type"]


@pytest.mark.parametrize("edit", [_strip_bones, _strip_types], ids=["no-carp-btip", "no-type"])
def test_a_usable_palm_drives_positioning_without_finger_data(tmp_path, edit):
    service = Service({"/v6.json": "v6"})
    moved = RIGHT_PALM + [0.02, 0.0, 0.0]
    try:
        service.frames(frame(edit=edit))
        src = _source(service.url("/v6.json"))
        try:
            first = _until(src, _present)
            service.frames(frame(right=moved, edit=edit))
            later = _until(src, lambda got: _present(got, moved))
            h = src.health(time.monotonic_ns())
        finally:
            src.close()
    finally:
        service.close()
    assert h.error == "" and src.bad_frames == 0
    s0, s1 = first[-1], later[-1]
    np.testing.assert_allclose(s0.values["right_palm"], RIGHT_PALM, atol=1e-9)
    np.testing.assert_allclose(s1.values["right_palm"], moved, atol=1e-9)
    assert float(s1.values["left_present"]) == 0.0 and "left_angles" not in s1.values
    g = s1.gesture
    assert g.label == 0 and g.name == NO_FINGER_DATA and math.isnan(g.log_likelihood)
    assert render_gesture(GestureView(g)).plain.startswith(NO_FINGER_DATA)
    # the mapper anchors on the first palm, then moves the arm +x (L and B share x here)
    mapper, st = IncrementalMapper(), _state()
    assert mapper.map({"hand": s0}, Mode.COARSE, st, 0.002).reanchor
    cmd = mapper.map({"hand": s1}, Mode.COARSE, st, 0.002)
    assert not cmd.reanchor and np.linalg.norm(cmd.twist[3:]) > 0.0
    # what is recorded: the palm, and the gesture reading naming the missing finger data
    rec = Recorder(tmp_path / "s.mcap", metadata={})
    rec.log_sample(s1, s1.t_ns)
    rec.close()
    (_, back), = open_reader(tmp_path / "s.mcap").samples("hand")
    np.testing.assert_allclose(back.values["right_palm"], moved, atol=1e-12)
    assert back.gesture.name == NO_FINGER_DATA and back.gesture.label == 0


def test_a_hand_below_min_confidence_is_not_used(tmp_path):
    def low(obj):
        obj["hands"][-1]["confidence"] = 0.16  # the right hand, as in a real recording

    service = Service({"/v6.json": "v6"})
    try:
        service.frames(frame(edit=low))
        src = _source(service.url("/v6.json"))
        try:
            samples = _until(src, lambda got: len(got) > 20 and "confidence" in src.health(
                time.monotonic_ns()).note)
            h = src.health(time.monotonic_ns())
            row = _status_line(src)
        finally:
            src.close()
        assert LeapWsSource({}).opts["min_confidence"] == 0.5
        assert len(samples) > 20
        assert all(float(s.values["right_present"]) == 0.0 for s in samples)
        assert "right_palm" not in samples[-1].values
        assert any(float(s.values["left_present"]) == 1.0 for s in samples)  # confident
        assert h.error == "" and src.bad_frames == 0
        note = "right hand confidence 0.16 < min_confidence 0.50: not used"
        assert h.note == f"service v6 5.17.1; {note}" and row.endswith(note)
        rec = Recorder(tmp_path / "s.mcap", metadata={})
        rec.log_sample(samples[-1], samples[-1].t_ns)
        rec.close()
        (_, back), = open_reader(tmp_path / "s.mcap").samples("hand")
        assert float(back.values["right_present"]) == 0.0 and "right_palm" not in back.values
        # a lower threshold takes the same hand
        src = _source(service.url("/v6.json"), min_confidence=0.1)
        try:
            samples = _until(src, _present)
            h = src.health(time.monotonic_ns())
        finally:
            src.close()
    finally:
        service.close()
    np.testing.assert_allclose(samples[-1].values["right_palm"], RIGHT_PALM, atol=1e-9)
    assert h.note == "service v6 5.17.1"


def test_a_hand_the_model_rejects_for_10_s_names_enroll():
    odd = np.full((5, 3), 0.8)  # a real hand unlike the synthetic ones the model learnt
    clf = load_model("")
    assert clf.classify(bending_angles(left_joints(odd)))[0] == 0  # the model rejects it
    assert clf.classify(bending_angles(left_joints(NOMINAL[1])))[0] == 1
    service = Service({"/v6.json": "v6"})
    t0 = time.monotonic_ns()

    def fast() -> int:  # engine time at 20× the wall clock
        return t0 + 20 * (time.monotonic_ns() - t0)

    try:
        service.frames(frame(left_flex=odd))
        # (silence_s: a wall-clock gap of 0.1 s on a loaded host would read as a lost hand)
        src = _source(service.url("/v6.json"), silence_s=2.0)
        try:
            early = _until(src, lambda got: len(got) > 20, clock=fast)
            rest = _until(src, lambda got: bool(got) and got[-1].gesture is not None and
                          got[-1].gesture.name == ENROLL_HINT, clock=fast)
            h = src.health(fast())
            row = _status_line(src, fast())
            service.frames(frame(left_flex=NOMINAL[1]))  # a gesture the model knows
            after = _until(src, lambda got: bool(got) and got[-1].gesture is not None and
                           got[-1].gesture.label == 1, clock=fast)
            h2 = src.health(fast())
            # the model fits this hand now: a long rejected stretch (a rest) is no sign
            service.frames(frame(left_flex=odd))
            t_odd = fast()
            again = _until(src, lambda got: fast() - t_odd > (REJECTED_HINT_S + 2) * 1e9,
                           clock=fast)
        finally:
            src.close()
    finally:
        service.close()
    seen = [(s.t_ns, s.gesture) for s in early + rest if s.gesture is not None]
    t_first = seen[0][0]  # (engine time of the first frame with the left hand)
    assert all(g.label == 0 for _, g in seen)
    assert any(g.name == "" for _, g in seen)  # plain rejections first,
    assert all((t - t_first) * 1e-9 >= REJECTED_HINT_S  # the hint not before 10 s
               for t, g in seen if g.name == ENROLL_HINT)
    assert seen[-1][1].name == ENROLL_HINT
    assert "`teleop gestures enroll --profile PROFILE`" in ENROLL_HINT
    assert h.note == f"service v6 5.17.1; {ENROLL_HINT}" and h.error == ""
    assert row.endswith(" · " + h.note), row  # (STALE: 20× engine time, 110 Hz frames)
    panel = render_gesture(GestureView(rest[-1].gesture)).plain
    assert panel.startswith("rejected") and ENROLL_HINT in panel
    # the command the hint names exists, with that option
    parser = argparse.ArgumentParser()
    configure(parser)
    assert parser.parse_args(["enroll", "--profile", "PROFILE"]).gestures_command == "enroll"
    assert after[-1].gesture.label == 1 and after[-1].gesture.name == "task start"
    assert h2.note == "service v6 5.17.1"
    readings = [s.gesture for s in again if s.gesture is not None]
    assert readings[-1].label == 0 and all(g.name != ENROLL_HINT for g in readings)


def test_messages_parse_as_the_protocol_documents():
    obj = json.loads(frame(edit=_strip_bones))
    f = parse_frame(obj)
    np.testing.assert_allclose(f.right.palm, RIGHT_PALM, atol=1e-12)
    assert f.left.joints is None and f.left.fingers == "finger 0: missing 'carpPosition'"
    f = parse_frame(json.loads(frame(edit=_strip_types)))
    assert f.right.joints is None and f.right.fingers == "pointables without a finger 'type'"
    assert parse_frame(json.loads(frame())).left.fingers == ""
    assert parse_message(V6_HELLO) == ServiceVersion(6, "5.17.1")
    assert parse_message('{"version": 1}') == ServiceVersion(1, "")
    assert parse_message(device_event(True, False)) == DeviceState(True, False,
                                                                   "Peripheral LP12345678")
    assert parse_message('{"event": {"type": "deviceConnect", "state": true}}') == \
        DeviceState(True, True)
    with pytest.raises(FrameError, match="event: unknown type 'deviceExploded'"):
        parse_message('{"event": {"type": "deviceExploded", "state": 1}}')


def test_simulated_hands_never_name_enroll():
    """The shipped model was trained on simulated hands: a simulated operator idling (no
    gesture, every frame rejected) for 12 s gets no enrollment hint."""
    src = LeapSimSource({"behaviour": "idle"}, PluginContext(role="hand", seed=3))
    src.open()
    period = int(1e9 / 110)
    readings = [s.gesture for k in range(12 * 110)
                if (s := src.read(k * period)) is not None and s.gesture is not None]
    assert len(readings) > 1000 and all(g.label == 0 for g in readings)
    assert all(g.name != ENROLL_HINT for g in readings)
