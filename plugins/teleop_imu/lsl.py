"""``imu-lsl``: three live IMUs over Lab Streaming Layer (pylsl), plus a button marker stream.

Data: one stream with all three sensors (option ``stream``, matched by name or source_id)
or one per sensor (``streams = "pelvis=A, upper_arm=B, forearm=C"``). Which channel is
what comes from the stream's ``<desc><channels>`` metadata (``layout = "metadata"``, the
default: XDF MoCap types ``OrientationA``–``D``, ``AngularVelocityX``–``Z`` with unit
rad/s or deg/s, segment in ``<object>``) or is declared (``teleop``: per sensor
``qw qx qy qz gx gy gz`` rad/s; ``xyzw``; ``yost``; ``map`` with ``channel_map``) — see
``teleop_imu.layouts``. A stream without metadata under ``metadata``, or whose metadata
contradicts the declared layout, is refused: health names what was found. Marker stream
(option ``marker_stream``): string markers, one per
button press: ``START``, ``STOP``, ``CLUTCH``, ``COARSE``, ``FINE``, ``GRIPPER_OPEN``,
``GRIPPER_CLOSE`` (mode events) and ``calib_stand`` / ``calib_stoop`` / ``calib_end``
(a live stand–stoop prelude for the ``cwr`` mapper).

Clocks: stamps are mapped to this machine's ``local_clock()`` with liblsl's time
correction; a newest sample more than the profile's ``safety.input_timeout_s`` away from
``local_clock()`` (an outlet stamping with the sensor's own clock) is a health error naming
the offset. A healthy stream's health ``note`` gives the newest sample's age and the time
correction with its uncertainty.

Samples are of kind ``"imu"`` with ``quat`` (3, 4), ``gyro`` (3, 3) and ``calib`` (1,).
Edge checks: a non-finite value or a quaternion with ``| |q| − 1 | > 1e-3`` makes the
sample invalid (the governor answers INVALID_INPUT); the measured rate below
``min_rate_hz`` is reported in the health. No new data for ``loss_timeout_s``: the
source reports disconnected and stops producing (STALE_INPUT), drops the inlet and
resolves again; on reacquire the engine re-anchors the mapper (never a jump).
Networking runs in background threads (one per stream); ``open``/``read`` never block.

LSL stays on this machine unless the user says otherwise: before liblsl first reads its
configuration, ``open`` writes an ``lsl_api.cfg`` (stream queries go to the link-local
multicast group 224.0.0.183 with TTL 0, which the kernel delivers to this machine's outlets
only; IPv6 off) to a private temporary folder (0700) and points ``LSLAPICFG`` at it —
unless ``LSLAPICFG`` is already set, which then wins (set it to your own file to read IMUs
from another host).
"""

from __future__ import annotations

import atexit
import collections
import math
import os
import shutil
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from console import (
    DeviceError,
    InputSource,
    ModeEvent,
    Option,
    Sample,
    SampleBounds,
    SourceHealth,
    require,
)
from teleop_imu import layouts

CHANNELS = 21
MARKERS = {e.value: e for e in (ModeEvent.START, ModeEvent.STOP, ModeEvent.CLUTCH,
                                 ModeEvent.COARSE, ModeEvent.FINE, ModeEvent.GRIPPER_OPEN,
                                 ModeEvent.GRIPPER_CLOSE)}
CALIB_MARKERS = {"calib_stand": 1.0, "calib_stoop": 2.0, "calib_end": 0.0}
MAX_GYRO_RAD_S = 35.0
"""A gyro reading beyond this (rad/s) is not a measurement: 35 rad/s ≈ 2000 °/s, the
widest full-scale range of the MEMS gyros in wearable IMUs (±2000 °/s)."""
IMU_BOUNDS = SampleBounds(
    ranges={"gyro": (-MAX_GYRO_RAD_S, MAX_GYRO_RAD_S), "calib": (0.0, 2.0),
            "truth": (-5.0, 5.0)},
    unit_quaternions=("quat",),
    shapes={"quat": (3, 4), "gyro": (3, 3), "calib": (1,), "truth": (3,)})
"""The physical range of ``imu`` samples (``InputSource.bounds``); ``truth`` (m, in ``G``)
is the simulated motion-capture channel."""


LOCAL_CONFIG = """\
; written by teleop-console (imu-lsl): Lab Streaming Layer stays on this machine
[ports]
IPv6 = disable
[multicast]
ResolveScope = link
AddressesOverride = {224.0.0.183}
TTLOverride = 0
"""
"""The liblsl configuration ``imu-lsl`` uses unless ``LSLAPICFG`` names another."""
_written: Path | None = None


def keep_lsl_local() -> Path | None:
    """Point ``LSLAPICFG`` at ``LOCAL_CONFIG`` in a private temp folder, unless the user set
    ``LSLAPICFG``; return the file written (None: the user's own is used). Call before
    liblsl first resolves or opens a stream in this process: it reads its configuration
    once. The folder is removed when the process exits.

    Raises:
        DeviceError: the file cannot be written (LSL is not opened to the network instead).
    """
    global _written
    current = os.environ.get("LSLAPICFG")
    if current and (_written is None or Path(current) != _written):
        return None
    if _written is None or not _written.is_file():
        try:
            folder = Path(tempfile.mkdtemp(prefix="teleop-lsl-"))  # 0700
            path = folder / "lsl_api.cfg"
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o600)
            with os.fdopen(fd, "w") as f:
                f.write(LOCAL_CONFIG)
        except OSError as exc:
            raise DeviceError(f"imu-lsl: cannot write the machine-only LSL configuration in "
                              f"{tempfile.gettempdir()}: {exc.strerror}; set LSLAPICFG to an "
                              "lsl_api.cfg of your own") from exc
        atexit.register(shutil.rmtree, folder, ignore_errors=True)
        _written = path
    os.environ["LSLAPICFG"] = str(_written)
    return _written


def pack_channels(quat: np.ndarray, gyro: np.ndarray) -> list[float]:
    """(quat (3, 4), gyro (3, 3)) -> the 21-channel ``teleop`` row (for outlets and tests)."""
    return np.hstack([np.asarray(quat, float), np.asarray(gyro, float)]).reshape(-1).tolist()


def parse_streams(text: str) -> dict[str, str]:
    """``"pelvis=A, upper_arm=B, forearm=C"`` -> segment -> stream name or source_id.

    Raises:
        ValueError: a segment unknown, missing or twice, or a name with a quote.
    """
    out: dict[str, str] = {}
    for part in text.replace(";", ",").split(","):
        if not part.strip():
            continue
        seg, eq, key = part.partition("=")
        seg, key = seg.strip().lower().replace("-", "_"), key.strip()
        if not eq or seg not in layouts.SEGMENTS or not key:
            raise ValueError(f"{part.strip()!r} is not SEGMENT=STREAM with SEGMENT one of "
                             f"{', '.join(layouts.SEGMENTS)}")
        if seg in out:
            raise ValueError(f"segment {seg} named twice")
        if "'" in key:
            raise ValueError(f"stream {key!r}: quotes are not allowed")
        out[seg] = key
    missing = [s for s in layouts.SEGMENTS if s not in out]
    if missing:
        raise ValueError(f"no stream for {', '.join(missing)}")
    return out


def time_correction(inlet, timeout: float) -> tuple[float, float]:
    """(offset, uncertainty) in s: add ``offset`` to the outlet's stamps to get this
    machine's ``local_clock()``; ``uncertainty`` is liblsl's half round trip (nan when
    this liblsl cannot say)."""
    import ctypes

    from pylsl.lib import lib

    fn = getattr(lib, "lsl_time_correction_ex", None)
    if fn is None:  # pragma: no cover - liblsl < 1.13
        return float(inlet.time_correction(timeout=timeout)), math.nan
    remote, unc, ec = ctypes.c_double(), ctypes.c_double(), ctypes.c_int()
    fn.restype = ctypes.c_double
    off = fn(inlet.obj, ctypes.byref(remote), ctypes.byref(unc), ctypes.c_double(timeout),
             ctypes.byref(ec))
    if ec.value:
        raise TimeoutError(f"time correction failed (liblsl error {ec.value})")
    return float(off), float(unc.value)


def edge_check(quat: np.ndarray, gyro: np.ndarray) -> str:
    """'' when the reading is usable, else the reason (finite, unit-norm quaternions)."""
    if not (np.all(np.isfinite(quat)) and np.all(np.isfinite(gyro))):
        return "non-finite IMU channel"
    n = np.linalg.norm(quat, axis=1)
    bad = np.abs(n - 1.0) > 1e-3
    if bad.any():
        i = int(np.argmax(bad))
        name = ("pelvis", "upper-arm", "forearm")[i]
        return f"{name} quaternion not unit norm (|q| = {n[i]:.4f})"
    return ""


class _Feed:
    """One LSL data stream and what arrived on it (shared with its network thread)."""

    def __init__(self, key: str, segments: tuple[str, ...]) -> None:
        self.key, self.segments = key, segments
        self.layout: layouts.Layout | None = None
        self.values: dict[str, tuple[np.ndarray, np.ndarray]] | None = None
        self.lsl_t = 0.0           # newest stamp on this machine's LSL clock (s)
        self.seq = self.read_seq = 0
        self.arrivals: collections.deque = collections.deque(maxlen=2000)
        self.last_data_mono = 0.0
        self.connected = False
        self.error = ""
        self.clock_error = ""
        self.offset_s = math.nan       # local_clock() - corrected stamp of the newest sample
        self.correction_s = 0.0
        self.uncertainty_s = math.nan


class ImuLslSource(InputSource):
    """Live IMUs (and a hand-held button) over LSL."""

    name = "imu-lsl"
    display_name = "IMU suit (LSL)"
    description = ("live IMUs over LSL (layout from the stream's XDF metadata or declared), "
                   "button markers")
    kind = "imu"
    bounds = IMU_BOUNDS
    options = (
        Option("stream", "str", "teleop-imu",
               "LSL data stream carrying all three sensors: its name or source_id"),
        Option("streams", "str", "", "one stream per sensor instead: "
               "'pelvis=A, upper_arm=B, forearm=C' (each a name or source_id)"),
        Option("layout", "str", "metadata", "which channel is what: the stream's "
               "<desc><channels> metadata, a preset, or map (channel_map)",
               choices=layouts.LAYOUTS),
        Option("channel_map", "str", "", "layout = map: one SEGMENT.COMPONENT (pelvis.qw … "
               "forearm.gz) or '-' per channel, in channel order"),
        Option("gyro_unit", "str", "rad/s", "layout = map: the gyro channels' unit",
               choices=("rad/s", "deg/s")),
        Option("marker_stream", "str", "teleop-imu-button", "LSL marker stream name ('' = none)"),
        Option("rate_hz", "float", 100.0, "nominal sample rate (Hz)", min=1.0, max=2000.0),
        Option("min_rate_hz", "float", 50.0, "rate below this is reported (Hz)", min=0.0,
               max=2000.0),
        Option("loss_timeout_s", "float", 0.25, "no data this long = sensor lost (s)",
               min=0.01, max=10.0),
        Option("resolve_timeout_s", "float", 0.5, "one LSL resolve attempt (s)", min=0.05,
               max=10.0),
    )

    @classmethod
    def validate(cls, options) -> list[str]:
        """``layout = map`` needs a ``channel_map`` (and only it reads one); ``streams``
        names each segment once; no quotes in stream names."""
        out = []
        if options["layout"] == "map" and not options["channel_map"].strip():
            out.append("channel_map: layout = map needs a channel_map")
        if options["channel_map"].strip() and options["layout"] != "map":
            out.append(f"channel_map: read only with layout = map, not {options['layout']!r}")
        if options["streams"].strip():
            try:
                parse_streams(options["streams"])
            except ValueError as exc:
                out.append(f"streams: {exc}")
        elif "'" in options["stream"]:
            out.append("stream: quotes are not allowed in a stream name")
        return out

    def __init__(self, options=None, context=None) -> None:
        super().__init__(options, context)
        self._lock = threading.Lock()
        self._threads: list[threading.Thread] = []   # one per data stream
        self._thread: threading.Thread | None = None  # the first of them
        self._mthread: threading.Thread | None = None
        self._stop = threading.Event()
        if self.opts["streams"].strip():
            self._feeds = [_Feed(k, (seg,)) for seg, k in
                           parse_streams(self.opts["streams"]).items()]
        else:
            self._feeds = [_Feed(self.opts["stream"], layouts.SEGMENTS)]
        safety = dict(self.context.profile or {}).get("safety") or {}
        self._clock_tol_s = float(safety.get("input_timeout_s", 0.1))
        self._events: list[ModeEvent] = []
        self._calib = 0.0
        self._error = ""
        self._drops = 0
        self._last_t_ns: int | None = None

    # ------------------------------------------------------------------ lifecycle

    def open(self) -> None:
        if any(th.is_alive() for th in self._threads):
            return
        require("pylsl", "teleop-console[imu]")
        keep_lsl_local()
        self._stop = stop = threading.Event()   # one per opening: old threads keep theirs
        self._threads = [threading.Thread(target=self._run, args=(stop, f), daemon=True,
                                          name=f"imu-lsl {f.key}") for f in self._feeds]
        for th in self._threads:
            th.start()
        self._thread = self._threads[0]
        if self.opts["marker_stream"]:
            self._mthread = threading.Thread(target=self._run_markers, args=(stop,), daemon=True,
                                             name=f"imu-lsl {self.opts['marker_stream']}")
            self._mthread.start()

    def close(self) -> None:
        self._stop.set()
        for th in (*self._threads, self._mthread):
            if th is not None:
                th.join(timeout=1.0)   # a resolve in flight ends by itself (daemon)
        self._threads, self._thread, self._mthread = [], None, None
        for f in self._feeds:
            f.connected = False

    # ------------------------------------------------------------------ network thread

    def _resolve(self, pylsl, key: str, by_id: bool = True):
        pred = f"name='{key}' or source_id='{key}'" if by_id else f"name='{key}'"
        found = pylsl.resolve_bypred(pred, 1, self.opts["resolve_timeout_s"])
        return found[0] if found else None

    def _layout(self, feed: _Feed, inlet, info) -> layouts.Layout:
        """The feed's layout from its full header (``<desc>`` comes with the inlet)."""
        full = inlet.info(timeout=2.0)
        return layouts.resolve(self.opts["layout"], info.channel_count(), full.as_xml(),
                               feed.segments, self.opts["channel_map"], self.opts["gyro_unit"])

    def _run(self, stop: threading.Event, feed: _Feed) -> None:
        try:
            import pylsl
        except Exception as exc:  # pragma: no cover - pylsl is a dependency
            feed.error = f"pylsl unavailable: {exc}"
            return
        data = None
        corr_at = -1e9
        where = f"LSL stream {feed.key!r}"
        while not stop.is_set():
            try:
                if data is None:
                    info = self._resolve(pylsl, feed.key)
                    if info is None:
                        feed.error = f"{where} not found"
                        continue
                    data = pylsl.StreamInlet(info, max_buflen=2)
                    try:
                        feed.layout = self._layout(feed, data, info)
                    except layouts.LayoutError as exc:
                        feed.error = f"{where} refused: {exc}"
                        data.close_stream()
                        data = None
                        stop.wait(0.5)
                        continue
                    data.open_stream(timeout=2.0)
                    feed.last_data_mono = time.monotonic()
                    feed.error = ""
                    feed.correction_s, corr_at = 0.0, -1e9
                rows, stamps = data.pull_chunk(timeout=0.02)
                now = time.monotonic()
                if rows:
                    if now - corr_at > 5.0:   # clock offset to the outlet's host (s)
                        corr_at = now
                        try:
                            feed.correction_s, feed.uncertainty_s = time_correction(data, 0.05)
                        except Exception:   # no estimate yet (first one, under load)
                            corr_at = now - 4.5   # try again in 0.5 s
                    lsl_t = float(stamps[-1]) + feed.correction_s
                    offset = pylsl.local_clock() - lsl_t
                    layout = feed.layout
                    assert layout is not None  # set when the inlet was made
                    values = layout.split(rows[-1])
                    with self._lock:
                        feed.values = values
                        feed.lsl_t = lsl_t
                        feed.offset_s = offset
                        feed.seq += len(rows)
                        for _ in rows:
                            feed.arrivals.append(now)
                        feed.clock_error = "" if abs(offset) <= self._clock_tol_s else (
                            f"{where} stamps are {offset:+.3f} s off this machine's LSL clock "
                            f"after time correction (more than input_timeout_s "
                            f"{self._clock_tol_s:g} s): the outlet does not stamp with "
                            "LSL's local_clock()")
                    feed.last_data_mono = now
                    feed.connected = True
                elif now - feed.last_data_mono > self.opts["loss_timeout_s"]:
                    feed.connected = False
                    if now - feed.last_data_mono > max(1.0, 4 * self.opts["loss_timeout_s"]):
                        data.close_stream()
                        data = None            # lost: resolve again
                        feed.error = f"{where} lost; reacquiring"
            except Exception as exc:  # LostError, timeouts: drop and reacquire
                feed.error = f"LSL: {type(exc).__name__}: {exc}"
                feed.connected = False
                data = None
                stop.wait(0.2)
        if data is not None:
            try:
                data.close_stream()
            except Exception:
                pass

    def _run_markers(self, stop: threading.Event) -> None:
        import pylsl

        inlet = None
        while not stop.is_set():
            try:
                if inlet is None:
                    info = self._resolve(pylsl, self.opts["marker_stream"], by_id=False)
                    if info is None:
                        continue
                    inlet = pylsl.StreamInlet(info)
                    inlet.open_stream(timeout=2.0)
                labels, _ = inlet.pull_chunk(timeout=0.05)
                self._on_markers(labels)
            except Exception:
                inlet = None
                stop.wait(0.2)
        if inlet is not None:
            try:
                inlet.close_stream()
            except Exception:
                pass

    def _on_markers(self, labels) -> None:
        for row in labels or ():
            label = str(row[0] if isinstance(row, (list, tuple)) else row).strip()
            with self._lock:
                if label in MARKERS:
                    self._events.append(MARKERS[label])
                elif label in CALIB_MARKERS:
                    self._calib = CALIB_MARKERS[label]
                else:
                    self._error = f"unknown button marker {label!r}"

    # ------------------------------------------------------------------ engine side

    def stream_layouts(self) -> dict[str, str]:
        """Stream -> the layout it is read with (``Layout.describe``), once resolved."""
        return {f.key: f"{f.layout.name}: {f.layout.describe()}" for f in self._feeds
                if f.layout is not None}

    def read(self, now_ns: int) -> Sample | None:
        mono = time.monotonic()
        with self._lock:
            feeds = self._feeds
            if any(f.values is None for f in feeds) or all(f.seq == f.read_seq for f in feeds):
                return None
            if any(mono - f.last_data_mono > self.opts["loss_timeout_s"] for f in feeds):
                return None
            for f in feeds:
                self._drops += max(0, f.seq - f.read_seq - 1)
                f.read_seq = f.seq
            parts = {seg: v for f in feeds for seg, v in (f.values or {}).items()}
            lsl_t = min(f.lsl_t for f in feeds)
            events = tuple(self._events)
            self._events.clear()
            calib = self._calib
        try:
            import pylsl

            age = max(0.0, pylsl.local_clock() - lsl_t)
        except Exception:  # pragma: no cover
            age = 0.0
        quat = np.stack([parts[s][0] for s in layouts.SEGMENTS])
        gyro = np.stack([parts[s][1] for s in layouts.SEGMENTS])
        reason = edge_check(quat, gyro)
        t_ns = int(now_ns - age * 1e9)
        self._last_t_ns = t_ns
        values = {"quat": quat, "gyro": gyro, "calib": np.array([calib])}
        if reason:
            values = {"quat": np.nan_to_num(quat), "gyro": np.nan_to_num(gyro),
                      "calib": np.array([calib])}
        return Sample(t_ns, self.context.role or self.name, "imu", values, events,
                      valid=not reason, reason=reason)

    def health(self, now_ns: int) -> SourceHealth:
        now = time.monotonic()
        with self._lock:
            rates = [float(sum(1 for t in f.arrivals if now - t <= 1.0)) for f in self._feeds]
            counts = [len(f.arrivals) for f in self._feeds]
        rate = min(rates)
        connected = all(f.connected and now - f.last_data_mono <= self.opts["loss_timeout_s"]
                        for f in self._feeds)
        error = next((e for f in self._feeds for e in (f.error, f.clock_error) if e),
                     self._error)
        if connected and not error and self.opts["min_rate_hz"] > 0 \
                and rate < self.opts["min_rate_hz"] and min(counts) > self.opts["rate_hz"]:
            error = f"rate {rate:.0f} Hz below {self.opts['min_rate_hz']:g} Hz"
        age = math.inf if self._last_t_ns is None else max(0.0, (now_ns - self._last_t_ns) * 1e-9)
        note = ""
        if connected and not error:
            worst = max(self._feeds, key=lambda f: abs(f.offset_s))
            unc = (f"±{worst.uncertainty_s * 1e3:.2f} ms" if math.isfinite(worst.uncertainty_s)
                   else "uncertainty unknown")
            note = (f"clock: newest sample {worst.offset_s * 1e3:.1f} ms old, time correction "
                    f"{worst.correction_s * 1e3:+.2f} ms {unc}")
        return SourceHealth(self.context.role or self.name, rate_hz=rate, age_s=age,
                            drops=self._drops, connected=connected, error=error, note=note)
