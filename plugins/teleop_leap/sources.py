"""Input sources of the Leap gesture scheme: ``leap-sim`` and ``leap-ws`` (kind ``hands``).

Both deliver the samples documented in ``teleop_leap.pipeline`` (right palm pose in the
Leap frame ``L`` in metres, left-hand bending angles, debounced gesture events, a
``GestureReading``). Gesture models: option ``model`` = ``""`` for the shipped default
(``teleop_leap/data/default_gestures.npz``) or a path (relative paths are also tried
under the operator's user dir, where ``teleop gestures enroll`` writes).
"""

from __future__ import annotations

import asyncio
import errno
import ipaddress
import json
import tempfile
import threading
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import numpy as np

from console import (
    DeviceError,
    InputSource,
    Mode,
    Option,
    RobotState,
    Sample,
    SourceHealth,
    TaskView,
    require,
)
from teleop_leap.gestures import GestureClassifier
from teleop_leap.operator import OperatorParams, Perception, Seen, SimOperator
from teleop_leap.pipeline import ENROLL_HINT, HANDS_BOUNDS, REJECTED_HINT_S, HandPipeline
from teleop_leap.protocol import (
    DEFAULT_URL,
    PROTOCOL_VERSION,
    DeviceState,
    FrameError,
    HandFrame,
    ServiceVersion,
    parse_message,
)
from teleop_leap.training import load_model

_COMMON = (
    Option("model", "str", "", "gesture model .npz ('' = the shipped default)"),
    Option("debounce_frames", "int", 15, "consecutive frames before a gesture acts",
           min=1, max=500),
    Option("stop_on_loss_s", "float", 0.1, "right hand lost this long -> STOP (re-engage "
           "needed) (s)", min=0.0, max=60.0),
    Option("positioning", "bool", True, "the right hand drives motion (false: gestures only, "
           "as in the hybrid scheme; the samples then carry no motion)"),
)


def url_problem(url: str, allow_remote: bool) -> str:
    """Why ``leap-ws`` refuses ``url`` ('' when it does not): a ws:// or wss:// URL whose
    host is this machine (``localhost``, 127.0.0.0/8, ::1), unless ``allow_remote``. Host
    names are not resolved: any name but ``localhost`` counts as another host."""
    try:
        parts = urlsplit(url)
        host = parts.hostname or ""
    except ValueError as exc:
        return f"{url!r} is not a URL: {exc}"
    if parts.scheme not in ("ws", "wss"):
        return f"{url!r}: must start with ws:// or wss://"
    if not host:
        return f"{url!r} names no host"
    if allow_remote:
        return ""
    try:
        local = host == "localhost" or ipaddress.ip_address(host).is_loopback
    except ValueError:
        local = False
    if local:
        return ""
    return (f"{url!r}: host {host!r} is not this machine (loopback); hand tracking from "
            "another host needs allow_remote = true")


MIN_CONFIDENCE = 0.5
"""Default ``min_confidence``: Ultraleap gives no number (see docs/decisions.md)."""


def version_problem(url: str, got: ServiceVersion) -> str:
    """The one line saying that the service at ``url`` speaks another protocol version."""
    said = f"v{got.version}" if got.version is not None else "an unknown version"
    line = f"{url}: the service speaks protocol {said}, leap-ws reads v{PROTOCOL_VERSION}"
    if got.version == 1 and urlsplit(url).path in ("", "/"):
        line += " (the Leap service serves v1 on '/': use the path /v6.json)"
    return line


def connect_problem(url: str, exc: Exception) -> str:
    """The line for a connection that could not be made: refused (no service listening)
    says where and what to check; anything else names the error."""
    if isinstance(exc, ConnectionRefusedError) or (isinstance(exc, OSError) and (
            exc.errno == errno.ECONNREFUSED or f"[Errno {errno.ECONNREFUSED}]" in str(exc))):
        where = urlsplit(url)
        return (f"connection refused on {where.hostname}:{where.port or 80} — is the "
                "tracking service running (with web apps allowed)?")
    return f"{url}: {type(exc).__name__}: {exc}"


def closed_problem(url: str, exc: Exception) -> str:
    """The line for a connection the service closed before its version message."""
    rcvd = getattr(exc, "rcvd", None)
    code = f"code {rcvd.code}" if rcvd is not None else "no close code"
    line = f"{url}: the service closed the connection ({code}) before its version message"
    if urlsplit(url).path != "/v6.json":
        line += "; Ultraleap's WebSocket bridge serves only the path /v6.json"
    return line


def _model_bytes(clf: GestureClassifier) -> bytes:
    with tempfile.TemporaryDirectory() as d:
        return clf.save(Path(d) / "model.npz", **clf.meta).read_bytes()


class _HandsSource(InputSource):
    """Shared: the gesture model, the pipeline, health bookkeeping."""

    kind = "hands"
    bounds = HANDS_BOUNDS
    hint_after_s: float | None = None
    """Every gesture rejected this long (s) names enrollment (``HandPipeline``)."""

    def _load(self) -> None:
        self.classifier = load_model(self.opts["model"], self.context.user_dir)
        self.pipeline = HandPipeline(self.classifier, int(self.opts["debounce_frames"]),
                                     self.context.role, float(self.opts["stop_on_loss_s"]),
                                     positioning=bool(self.opts["positioning"]),
                                     hint_after_s=self.hint_after_s)
        self._count = 0
        self._first_ns: int | None = None
        self._last_ns: int | None = None
        self._drops = 0

    def _note(self, now_ns: int) -> None:
        self._count += 1
        self._first_ns = now_ns if self._first_ns is None else self._first_ns
        self._last_ns = now_ns

    def _rate(self) -> float:
        if self._count > 1 and self._last_ns is not None and self._first_ns is not None:
            return (self._count - 1) / max(1e-9, (self._last_ns - self._first_ns) * 1e-9)
        return 0.0

    def attachments(self) -> dict[str, tuple[str, bytes]]:
        """The gesture model, attached to recordings."""
        if not hasattr(self, "classifier"):
            return {}
        return {f"gesture_model_{self.context.role}.npz":
                ("application/x-npz", _model_bytes(self.classifier))}


class LeapSimSource(_HandsSource):
    """A simulated operator with a left (commander) and a right (positioner) hand."""

    name = "leap-sim"
    description = "simulated Leap operator: left-hand gestures, right-hand positioning"
    options = (
        *_COMMON,
        Option("rate_hz", "float", 110.0, "tracking frame rate (Hz)", min=1.0, max=1000.0),
        Option("behaviour", "str", "task", "what the operator does",
               choices=("task", "idle")),
        Option("hand_length_m", "float", 0.0, "hand length (m); 0 = drawn from the seed "
               "(0.165–0.215)", min=0.0, max=0.3),
        Option("delay_s", "float", 0.15, "visual delay (s)", min=0.0, max=1.0),
        Option("gain", "float", 2.5, "operator's P gain on the aim error (1/s)", min=0.1,
               max=20.0),
        Option("noise", "float", 1.0, "multiplier of tremor, motor and tracking noise",
               min=0.0, max=10.0),
        Option("max_hand_speed", "float", 0.35, "palm speed cap (m/s)", min=0.01, max=3.0),
        Option("dropouts_per_min", "float", 0.0, "right-hand tracking losses per minute "
               "(Poisson; 0 = never)", min=0.0, max=600.0),
        Option("dropout_s", "float", 0.4, "duration of a tracking loss (s)", min=0.01,
               max=10.0),
        Option("depth_error_m", "float", 0.0015, "std of the operator's misjudgement of a "
               "thing's position along the viewing direction (B's x; m, once per trial; "
               "stereoacuity 20 arcsec at 1 m, 65 mm between the eyes)", min=0.0, max=0.05),
        Option("lateral_error_m", "float", 0.0001, "the same across the viewing direction "
               "(m; twice a 10 arcsec vernier acuity at 1 m)", min=0.0, max=0.05),
    )

    def open(self) -> None:
        if getattr(self, "_open", False):
            return
        self._load()
        rng = self.context.rng("leap-sim")
        length = float(self.opts["hand_length_m"]) or float(rng.uniform(0.165, 0.215))
        k = float(self.opts["noise"])
        base = OperatorParams()
        params = OperatorParams(
            hand_length_m=length, delay_s=float(self.opts["delay_s"]),
            gain=float(self.opts["gain"]) * float(rng.uniform(0.85, 1.15)),
            max_hand_speed=float(self.opts["max_hand_speed"]),
            tremor_m=base.tremor_m * k, motor_noise=base.motor_noise * k,
            tracking_noise_m=base.tracking_noise_m * k)
        self.operator = SimOperator(params, rng, self.opts["behaviour"])
        self._period_ns = int(round(1e9 / float(self.opts["rate_hz"])))
        self._next_ns: int | None = None
        self._prev_ns: int | None = None
        self._frame_id = 0
        self._pending: TaskView | None = None
        self._trial: int | None = None  # the trial number of the last view
        self._dropout_rng = self.context.rng("leap-sim/dropout")
        self.perception = Perception(self.context.rng("leap-sim/perception"),
                                     depth_sd_m=float(self.opts["depth_error_m"]),
                                     lateral_sd_m=float(self.opts["lateral_error_m"]))
        self._lost_until = -1
        self.dropouts = 0
        self._open = True

    def close(self) -> None:
        self._open = False

    def observe(self, state: RobotState, view: TaskView) -> None:
        if self._trial is not None and view.trial != self._trial:
            self.operator.new_trial()
            self.perception.new_trial()
        self._trial = view.trial
        self._pending = view

    def wants_view(self, now_ns: int) -> bool:
        """Only where ``read`` makes a frame: the operator sees at the frame rate."""
        return self._next_ns is None or now_ns >= self._next_ns

    def _seen(self, now_ns: int, view: TaskView) -> Seen:
        """What the person makes of ``view``: the EEF as it is, the scene's things where
        they judge them (``Perception``)."""
        scales = dict(view.scales)
        safety = getattr(view.safety, "name", str(view.safety))
        eef = np.asarray(view.eef, float).copy()
        objects, goals, targets = self.perception.scene(eef, bool(view.grasped), view.objects,
                                                        view.goals, view.targets)
        return Seen(
            now_ns, eef, float(view.gripper), Mode(view.mode),
            float(scales.get("s", 1.0)), np.asarray(view.force, float).copy(),
            bool(view.grasped), objects, goals, targets, str(view.phase), safety)

    def read(self, now_ns: int) -> Sample | None:
        if not getattr(self, "_open", False):
            self.open()
        if self._next_ns is None:
            self._next_ns = now_ns
            self.pipeline.reset_clock(now_ns)
        if now_ns < self._next_ns:
            # what the operator sees is sampled at the frame rate too (≈ 9 ms apart)
            return None
        if self._pending is not None:
            self.operator.see(now_ns, self._seen(now_ns, self._pending))
            self._pending = None
        self._next_ns += self._period_ns
        if self._next_ns <= now_ns:  # never burst to catch up
            self._next_ns = now_ns + self._period_ns
        dt = 1.0 / float(self.opts["rate_hz"]) if self._prev_ns is None else (
            now_ns - self._prev_ns) * 1e-9
        self._prev_ns = now_ns
        self._frame_id += 1
        frame, extra = self.operator.frame(now_ns, dt, self._frame_id)
        rate = float(self.opts["dropouts_per_min"])
        if rate > 0 and now_ns >= self._lost_until and \
                self._dropout_rng.uniform() < rate / 60.0 * dt:
            self._lost_until = now_ns + int(float(self.opts["dropout_s"]) * 1e9)
            self.dropouts += 1
        if now_ns < self._lost_until:  # the tracker lost the right hand
            frame = HandFrame(frame.frame_id, frame.timestamp_us, frame.left, None)
        self._note(now_ns)
        return self.pipeline.process(now_ns, frame, extra)

    def health(self, now_ns: int) -> SourceHealth:
        age = float("inf") if self._last_ns is None else (now_ns - self._last_ns) * 1e-9
        return SourceHealth(self.context.role, self._rate(), age, 0, True)


class LeapWsSource(_HandsSource):
    """The Leap tracking service's WebSocket (JSON protocol v6), read in the background.

    A daemon thread runs its own asyncio loop: it connects (retrying every
    ``reconnect_s``), asks for frames in the background, parses each message at the edge
    (mm -> m, unit vectors checked) and keeps only the newest frame. ``read`` never
    blocks: it takes the newest frame, if any arrived since the last call. While the
    stream is silent (service gone) ``read`` reports hand-less frames, so the sample ages
    (STALE_INPUT) and after ``stop_on_loss_s`` a STOP requires re-engaging.

    The service's first message must name protocol v6 (otherwise the connection closes
    with one line naming both versions, and is retried); device events set the device
    state shown in ``health``; ``bad_frames`` counts the messages that could not be used
    (``health().drops`` adds the frames a newer one replaced before ``read``). Hands whose
    ``confidence`` is below ``min_confidence`` are dropped from the frame.
    """

    name = "leap-ws"
    display_name = "Leap Motion (WebSocket)"
    description = "Leap / Ultraleap tracking service WebSocket, JSON protocol v6"
    hint_after_s = REJECTED_HINT_S
    options = (
        *_COMMON,
        Option("url", "str", DEFAULT_URL, "the tracking service's WebSocket URL (v6 is "
               "served on the path /v6.json)"),
        Option("min_confidence", "float", MIN_CONFIDENCE, "a hand whose tracking confidence "
               "is below this is not used (0..1)", min=0.0, max=1.0),
        Option("reconnect_s", "float", 1.0, "wait between connection attempts (s)",
               min=0.01, max=60.0),
        Option("silence_s", "float", 0.1, "no message for this long = no hands (s)",
               min=0.005, max=10.0),
        Option("allow_remote", "bool", False, "accept a url whose host is not this machine "
               "(frames then cross the network unauthenticated)"),
    )

    @classmethod
    def validate(cls, options: Mapping[str, Any]) -> list[str]:
        """The url must be ws:// or wss:// on this machine unless allow_remote."""
        problem = url_problem(str(options.get("url", "")), bool(options.get("allow_remote")))
        return [f"url: {problem}"] if problem else []

    def open(self) -> None:
        if getattr(self, "_thread", None) is not None:
            return
        problem = url_problem(str(self.opts["url"]), bool(self.opts["allow_remote"]))
        if problem:
            raise DeviceError(f"leap-ws.url {problem}")
        require("websockets", "teleop-console[leap]")
        self._load()
        self._lock = threading.Lock()
        self._newest: HandFrame | None = None
        self._received = 0
        self._taken = 0
        self.bad_frames = 0
        self._connected = False
        self._service: ServiceVersion | None = None
        self._device: DeviceState | None = None
        self._conn_error = ""  # connecting, the version check: cleared by a good handshake
        self._refused = False  # the service spoke another version
        self._hello = False
        self._frame_error = ""  # the last bad frame: cleared by a good frame
        self._confidence_note = ""
        self._stop = threading.Event()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._last_frame_mono = time.monotonic()
        self._thread: threading.Thread | None = threading.Thread(
            target=self._run, name=f"leap-ws {self.context.role}", daemon=True)
        self._thread.start()

    def close(self) -> None:
        thread = getattr(self, "_thread", None)
        if thread is None:
            return
        self._stop.set()
        loop = self._loop
        if loop is not None:
            try:
                loop.call_soon_threadsafe(lambda: None)
            except RuntimeError:
                pass
        thread.join(timeout=2.0)
        self._thread = None

    # ---------------------------------------------------------------- background
    def _run(self) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        try:
            loop.run_until_complete(self._client())
        finally:
            loop.close()

    async def _client(self) -> None:
        from websockets.asyncio.client import connect
        from websockets.exceptions import ConnectionClosed

        url = self.opts["url"]
        while not self._stop.is_set():
            self._device = None
            self._hello = False  # this connection's version message
            try:
                async with connect(url, open_timeout=2.0, max_size=2 ** 22,
                                   ping_interval=None) as ws:
                    self._connected = True
                    if not self._refused:
                        self._conn_error = ""
                    await ws.send(json.dumps({"background": True}))
                    await ws.send(json.dumps({"focused": True}))
                    while not self._stop.is_set():
                        try:
                            msg = await asyncio.wait_for(ws.recv(), timeout=0.1)
                        except TimeoutError:
                            continue
                        if not self._handle(msg):
                            break  # another protocol version: retry, it may be restarted
            except ConnectionClosed as exc:
                self._conn_error = (f"{url}: the service closed the connection ({exc})"
                                    if self._hello else closed_problem(url, exc))[:300]
                self._service = None
            except Exception as exc:  # refused, reset: say so and retry
                self._conn_error = connect_problem(url, exc)[:300]
                self._service = None
            self._connected = False
            t_end = time.monotonic() + float(self.opts["reconnect_s"])
            while not self._stop.is_set() and time.monotonic() < t_end:
                await asyncio.sleep(0.02)

    def _handle(self, msg: str | bytes) -> bool:
        """Take one message; False when the connection must close (another version)."""
        try:
            got = parse_message(msg)
        except FrameError as exc:
            with self._lock:
                self.bad_frames += 1
            self._frame_error = f"bad frame: {exc}"[:200]
            return True
        if isinstance(got, ServiceVersion):
            self._service, self._hello = got, True
            self._refused = got.version != PROTOCOL_VERSION
            self._conn_error = version_problem(self.opts["url"], got) if self._refused else ""
            return not self._refused
        if isinstance(got, DeviceState):
            self._device = got
            return True
        self._frame_error = ""
        if not self._refused:
            self._conn_error = ""
        with self._lock:
            self._newest = got
            self._received += 1
        return True

    # ---------------------------------------------------------------- engine side
    def read(self, now_ns: int) -> Sample | None:
        if getattr(self, "_thread", None) is None:
            self.open()
        with self._lock:
            frame, self._newest = self._newest, None
        now = time.monotonic()
        if frame is not None:
            self._taken += 1
            self._last_frame_mono = now
            self._note(now_ns)
            return self.pipeline.process(now_ns, self._confident(frame))
        if now - self._last_frame_mono > float(self.opts["silence_s"]):
            # the stream is silent: that is a frame without hands, at most every silence_s
            self._last_frame_mono = now - float(self.opts["silence_s"]) * 0.5
            return self.pipeline.process(now_ns, HandFrame(0, 0, None, None))
        return None

    def _confident(self, frame: HandFrame) -> HandFrame:
        """``frame`` without the hands below ``min_confidence`` (noted for ``health``)."""
        low = float(self.opts["min_confidence"])
        hands, notes = {}, []
        for side in ("left", "right"):
            hand = getattr(frame, side)
            if hand is not None and hand.confidence < low:
                notes.append(f"{side} hand confidence {hand.confidence:.2f} < min_confidence "
                             f"{low:.2f}: not used")
                hand = None
            hands[side] = hand
        self._confidence_note = "; ".join(notes)
        if not notes:
            return frame
        return HandFrame(frame.frame_id, frame.timestamp_us, hands["left"], hands["right"])

    def _device_problem(self) -> str:
        dev = self._device
        if dev is None or (dev.attached and dev.streaming):
            return ""
        if not dev.attached:
            return "the tracking service reports no device attached"
        return f"{dev.name()} attached, not streaming"

    def _status(self, now_ns: int) -> str:
        parts = []
        if self._service is not None:
            parts.append(f"service v{self._service.version} {self._service.service}".strip())
        elif self._connected:
            parts.append("no version message yet")
        dev = self._device
        if dev is not None and dev.attached and dev.streaming:
            parts.append(f"{dev.name()} attached, streaming")
        if self._confidence_note:
            parts.append(self._confidence_note)
        if self.pipeline.hint_due(now_ns):
            parts.append(ENROLL_HINT)
        return "; ".join(parts)

    def health(self, now_ns: int) -> SourceHealth:
        """Errors: the connection or version check, the device, the last bad frame (until
        a good one arrives); note: service version, device, confidence, enrollment."""
        if getattr(self, "_thread", None) is None:
            return SourceHealth(self.context.role, 0.0, float("inf"), 0, False, "not open")
        age = float("inf") if self._last_ns is None else (now_ns - self._last_ns) * 1e-9
        drops = max(0, self._received - self._taken) + self.bad_frames
        error = self._conn_error or self._device_problem() or self._frame_error
        return SourceHealth(self.context.role, self._rate(), age, drops,
                            self._connected and not self._refused, error,
                            self._status(now_ns))
