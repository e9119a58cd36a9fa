"""``imu-lsl``: three live IMUs over Lab Streaming Layer (pylsl), plus a button marker stream.

Data stream (option ``stream``, matched by name): 21 float channels at about 100 Hz,
per sensor in the order pelvis, upper arm, forearm: ``qw qx qy qz gx gy gz`` — the
orientation ``q_G_Si`` (unit quaternion, ``[w, x, y, z]``, G z up) and the gyro in the
sensor frame (rad/s). Marker stream (option ``marker_stream``): string markers, one per
button press: ``START``, ``STOP``, ``CLUTCH``, ``COARSE``, ``FINE``, ``GRIPPER_OPEN``,
``GRIPPER_CLOSE`` (mode events) and ``calib_stand`` / ``calib_stoop`` / ``calib_end``
(a live stand–stoop prelude for the ``cwr`` mapper).

Samples are of kind ``"imu"`` with ``quat`` (3, 4), ``gyro`` (3, 3) and ``calib`` (1,).
Edge checks: a non-finite value or a quaternion with ``| |q| − 1 | > 1e-3`` makes the
sample invalid (the governor answers INVALID_INPUT); the measured rate below
``min_rate_hz`` is reported in the health. No new data for ``loss_timeout_s``: the
source reports disconnected and stops producing (STALE_INPUT), drops the inlet and
resolves again; on reacquire the engine re-anchors the mapper (never a jump).
Networking runs in a background thread; ``open``/``read`` never block.

LSL stays on this machine unless the user says otherwise: before liblsl first reads its
configuration, ``open`` writes an ``lsl_api.cfg`` (``ResolveScope = machine``: stream
queries go to 127.0.0.1 only, TTL 0; ``ListenAddress = 127.0.0.1``; IPv6 off) to a private
temporary folder (0700) and points ``LSLAPICFG`` at it — unless ``LSLAPICFG`` is already
set, which then wins (set it to your own file to read IMUs from another host).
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

from console import DeviceError, InputSource, ModeEvent, Option, Sample, SampleBounds, SourceHealth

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
ResolveScope = machine
ListenAddress = 127.0.0.1
[lab]
KnownPeers = {127.0.0.1}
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


def split_channels(row: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """21 channels -> (quat (3, 4), gyro (3, 3))."""
    m = np.asarray(row, dtype=float).reshape(3, 7)
    return m[:, :4].copy(), m[:, 4:].copy()


def pack_channels(quat: np.ndarray, gyro: np.ndarray) -> list[float]:
    """(quat (3, 4), gyro (3, 3)) -> the 21-channel row (for outlets and tests)."""
    return np.hstack([np.asarray(quat, float), np.asarray(gyro, float)]).reshape(-1).tolist()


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


class ImuLslSource(InputSource):
    """Live IMUs (and a hand-held button) over LSL."""

    name = "imu-lsl"
    display_name = "IMU suit (LSL)"
    description = "live IMUs over LSL: 3 x (quat wxyz + gyro xyz) = 21 channels, button markers"
    kind = "imu"
    bounds = IMU_BOUNDS
    options = (
        Option("stream", "str", "teleop-imu", "LSL data stream name (21 channels)"),
        Option("marker_stream", "str", "teleop-imu-button", "LSL marker stream name ('' = none)"),
        Option("rate_hz", "float", 100.0, "nominal sample rate (Hz)", min=1.0, max=2000.0),
        Option("min_rate_hz", "float", 50.0, "rate below this is reported (Hz)", min=0.0,
               max=2000.0),
        Option("loss_timeout_s", "float", 0.25, "no data this long = sensor lost (s)",
               min=0.01, max=10.0),
        Option("resolve_timeout_s", "float", 0.5, "one LSL resolve attempt (s)", min=0.05,
               max=10.0),
    )

    def __init__(self, options=None, context=None) -> None:
        super().__init__(options, context)
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._mthread: threading.Thread | None = None
        self._stop = threading.Event()
        self._row: np.ndarray | None = None
        self._row_lsl_t = 0.0
        self._row_seq = 0
        self._read_seq = 0
        self._arrivals: collections.deque = collections.deque(maxlen=2000)
        self._events: list[ModeEvent] = []
        self._calib = 0.0
        self._connected = False
        self._error = ""
        self._drops = 0
        self._last_t_ns: int | None = None
        self._last_data_mono = 0.0

    # ------------------------------------------------------------------ lifecycle

    def open(self) -> None:
        if self._thread is not None and self._thread.is_alive():
            return
        keep_lsl_local()
        self._stop = stop = threading.Event()   # one per opening: old threads keep theirs
        self._thread = threading.Thread(target=self._run, args=(stop,), daemon=True,
                                        name=f"imu-lsl {self.opts['stream']}")
        self._thread.start()
        if self.opts["marker_stream"]:
            self._mthread = threading.Thread(target=self._run_markers, args=(stop,), daemon=True,
                                             name=f"imu-lsl {self.opts['marker_stream']}")
            self._mthread.start()

    def close(self) -> None:
        self._stop.set()
        for th in (self._thread, getattr(self, "_mthread", None)):
            if th is not None:
                th.join(timeout=1.0)   # a resolve in flight ends by itself (daemon)
        self._thread = self._mthread = None
        self._connected = False

    # ------------------------------------------------------------------ network thread

    def _resolve(self, pylsl, name: str):
        found = pylsl.resolve_byprop("name", name, 1, self.opts["resolve_timeout_s"])
        return found[0] if found else None

    def _run(self, stop: threading.Event) -> None:
        try:
            import pylsl
        except Exception as exc:  # pragma: no cover - pylsl is a dependency
            self._error = f"pylsl unavailable: {exc}"
            return
        data = None
        corr, corr_at = 0.0, -1e9
        while not stop.is_set():
            try:
                if data is None:
                    info = self._resolve(pylsl, self.opts["stream"])
                    if info is None:
                        self._error = f"LSL stream {self.opts['stream']!r} not found"
                        continue
                    if info.channel_count() != CHANNELS:
                        self._error = (f"LSL stream {self.opts['stream']!r} has "
                                       f"{info.channel_count()} channels, expected {CHANNELS} "
                                       "(3 x quat wxyz + gyro xyz)")
                        stop.wait(0.5)
                        continue
                    data = pylsl.StreamInlet(info, max_buflen=2)
                    data.open_stream(timeout=2.0)
                    self._last_data_mono = time.monotonic()
                    self._error = ""
                    corr, corr_at = 0.0, -1e9
                rows, stamps = data.pull_chunk(timeout=0.02)
                now = time.monotonic()
                if rows:
                    if now - corr_at > 5.0:   # clock offset to the outlet's host (s)
                        corr_at = now
                        try:
                            corr = data.time_correction(timeout=0.05)
                        except Exception:
                            pass
                    with self._lock:
                        self._row = np.asarray(rows[-1], dtype=float)
                        self._row_lsl_t = float(stamps[-1]) + corr
                        self._row_seq += len(rows)
                        for _ in rows:
                            self._arrivals.append(now)
                    self._last_data_mono = now
                    self._connected = True
                elif now - self._last_data_mono > self.opts["loss_timeout_s"]:
                    self._connected = False
                    if now - self._last_data_mono > max(1.0, 4 * self.opts["loss_timeout_s"]):
                        data.close_stream()
                        data = None            # lost: resolve again
                        self._error = f"LSL stream {self.opts['stream']!r} lost; reacquiring"
            except Exception as exc:  # LostError, timeouts: drop and reacquire
                self._error = f"LSL: {type(exc).__name__}: {exc}"
                self._connected = False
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
                    info = self._resolve(pylsl, self.opts["marker_stream"])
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

    def read(self, now_ns: int) -> Sample | None:
        with self._lock:
            if self._row is None or self._row_seq == self._read_seq:
                return None
            lost = time.monotonic() - self._last_data_mono > self.opts["loss_timeout_s"]
            if lost:
                return None
            self._drops += max(0, self._row_seq - self._read_seq - 1)
            self._read_seq = self._row_seq
            row, lsl_t = self._row, self._row_lsl_t
            events = tuple(self._events)
            self._events.clear()
            calib = self._calib
        try:
            import pylsl

            age = max(0.0, pylsl.local_clock() - lsl_t)
        except Exception:  # pragma: no cover
            age = 0.0
        quat, gyro = split_channels(row)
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
            recent = [t for t in self._arrivals if now - t <= 1.0]
        rate = float(len(recent))
        error = self._error
        connected = self._connected and now - self._last_data_mono <= self.opts["loss_timeout_s"]
        if connected and self.opts["min_rate_hz"] > 0 and rate < self.opts["min_rate_hz"] \
                and len(self._arrivals) > self.opts["rate_hz"]:
            error = f"rate {rate:.0f} Hz below {self.opts['min_rate_hz']:g} Hz"
        age = math.inf if self._last_t_ns is None else max(0.0, (now_ns - self._last_t_ns) * 1e-9)
        return SourceHealth(self.context.role or self.name, rate_hz=rate, age_s=age,
                            drops=self._drops, connected=connected, error=error)
