"""The recorder (console process): hands a session's messages to the writer process
without ever blocking the caller (DESIGN.md §13; measured in ``bench/recording.py``).

- ``Recorder.log`` only packs the payload into fresh builtin values (arrays -> raw bytes,
  no float formatting) and appends that record to a batch. The engine's per-tick channels
  (commands, joints, EEF, tf, wrench, vibration) go through ``Recorder.log_tick``, which
  does as little as it can in the tick (≈3 µs in the loop, where the physics step
  leaves the caches cold): one check of the seven arrays' dtypes, one ``bytes.join`` of
  their data appended to the batch's one ``bytearray`` (not a string per tick kept to the
  hand-over: ≈2 % of the tick), five scalars appended as they are to one flat list; what
  seldom changes (the arrays' shapes, the contact names, the status code) only when it
  changes. At the hand-over the scalars' types are checked once for the batch (NumPy
  scalars are packed as ``log`` packs them), the batch is marshalled in one call and
  goes with the arrays' bytes into a bounded queue (``max_queue`` messages in flight;
  overflow is counted in ``dropped``, never silent, and the queue drains again once the
  writer catches up) and from there, in one ``writev``, into a non-blocking pipe
  (``console.framing``) to the writer process (``python -m console.recording.writer``),
  written from the log calls themselves when the pipe has room (≈0.1 ms per
  2048-message batch). The log calls look at the wall clock only every ``CHECK_NS`` of
  log time. No thread: the writer's status lines are read at hand-overs, so nothing
  competes with the tick for the GIL.
- The file is created here (``O_CREAT | O_EXCL | O_NOFOLLOW``, mode 0600) and its fd is
  handed to the writer process, which never opens a path.
- An I/O error (disk full, file-size limit) stops the writer: ``Recorder.error`` says what
  happened, later ``log`` calls are counted as dropped, and the file stays readable up to
  the last finished chunk (it has no footer: the reader reports it incomplete).
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import select
import stat
import subprocess
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from console.errors import RecordingError
from console.framing import FrameWriter, child_env
from console.recording.pack import (
    _F8S,
    _code_name,
    _contact_names,
    _marshal_safe,
    _pack,
    _pack_sample,
    _packed_ticks,
    _tick_messages,
    session_metadata,
)
from console.recording.schema import (
    _CODE,
    _CONTACTS,
    _EXTRAS,
    _INPUT,
    _SHAPES,
    _TICK_FIELDS,
    _TOPIC_IDS,
    CHANNELS,
    INPUT_TOPICS,
)
from console.types import Command, RobotState, Sample

_monotonic = time.monotonic
BATCH_S = 0.05
"""A batch goes to the writer at least this often (s): each hand-over costs the tick
≈50 µs at 500 Hz here, and this delay adds to the ≤ ``chunk_seconds`` a ``kill -9``
loses."""
BATCH_MESSAGES = 2048
"""... or as soon as it holds this many messages (a hand-over costs the tick ≈30 µs plus
≈0.15 µs per message here: in simulated-time runs, larger batches cost less per tick)."""
CHECK_NS = 10_000_000
"""The log calls look at the wall clock (for ``BATCH_S``) once per this much log time (ns)
and whenever ``_admit`` runs (at least every ``BATCH_MESSAGES``, and at every call
while the queue is full)."""
STATUS_S = 0.2
"""The writer's status (bytes and messages written, an error) is read this often (s)."""


def attachments_problem(found: Any) -> str:
    """Why ``found`` is not attachments (name -> (media type, bytes)); "" when it is."""
    if not isinstance(found, Mapping):
        return f"attachments must map names to (media type, bytes), not {found!r:.60}"
    for name, item in found.items():
        if not (isinstance(name, str) and isinstance(item, tuple) and len(item) == 2
                and isinstance(item[0], str) and isinstance(item[1], (bytes, bytearray))):
            return f"attachment {name!r:.60} must be (media_type: str, data: bytes)"
    return ""


class Recorder:
    """Writes one session to an MCAP file without ever blocking the caller.

    Args:
        path: the ``.mcap`` file to create: a new file (mode 0600, never through a
            symbolic link) in an existing folder, or in the user data dir
            (``console.profiles.recordings_dir``), where missing folders are made (0700);
            None: no file (streaming only, ``foxglove``).
        metadata: the ``teleop.session`` record: ``profile`` (TOML text; its sha256 is
            added), ``profile_name``, ``seed``, ``versions`` (name -> version), ``task``,
            ``operator``, ``attachment_sha256`` (name -> the sha256 of each attachment:
            the gesture model's and the calibration's ids), ... (non-strings are stored as
            JSON).
        attachments: name -> (media type, bytes), e.g. the gesture model and calibration.
        chunk_seconds: a chunk is closed at least this often (s); bounds kill -9 loss.
        max_queue: messages in flight before ``log`` starts dropping (counted).
        backpressure: when the queue is full, wait for room instead of dropping. True:
            always (simulated-time runs); False: never (the caller has deadlines); None
            (default): only while the log clock runs at least twice as fast as the wall
            clock since the first message, i.e. in a simulated-time run, where waiting
            misses no deadline and dropping would lose replay inputs.
        loop_core: the CPU core a real-time loop takes; the writer process keeps off it
            (None: off the last core).
        foxglove: (host, port) to serve the messages live on through foxglove-sdk's
            WebSocket server in the writer process (``console.recording.live``); None: no
            streaming. ``live`` says where it listens and how many clients subscribe.
        overwrite: replace an existing regular file (never a symbolic link).

    Raises:
        RecordingError: the file exists (and not ``overwrite``), is a symbolic link or not
            a regular file, its folder is missing, or the writer process cannot start.
    """

    def __init__(self, path: str | os.PathLike | None, *, metadata: Mapping[str, Any],
                 attachments: Mapping[str, tuple[str, bytes]] | None = None,
                 chunk_seconds: float = 0.5, max_queue: int = 20000,
                 backpressure: bool | None = None, overwrite: bool = False,
                 loop_core: int | None = None,
                 foxglove: tuple[str, int] | None = None) -> None:
        # what the log calls touch every time comes first: adjacent in the instance's values.
        # At most 29 attributes: beyond, CPython 3.11 keeps them in a dict, and every
        # attribute access in the log calls goes through it (a test holds the count).
        self._room = -1           # messages the calls may add before _admit runs again
        self._ticks: list = []    # the batch's log_tick scalars, _TICK_FIELDS per tick ...
        self._arrays = bytearray()  # ... and their arrays: float64 bytes, tick after tick
        self._batch: list = []    # the batch's other records, each placed among the ticks
        self._check_t = 0         # look at the wall clock at the first call at this log time
        self._tick_bytes = -1     # bytes of one log_tick's arrays at the shapes last sent
        self._contacts: Any = frozenset()  # the last tick's contact set (None: look again)
        self._names: list[str] = []  # the contact names last sent
        self._code: Any = None    # the status code last sent
        self._granted = -1        # _room as _set_room last set it
        self._nbuf = 0            # messages in the batch by then (_sync adds the rest)
        self._due = time.monotonic() + BATCH_S  # hand the batch over by then (wall clock)
        if not (chunk_seconds > 0 and np.isfinite(chunk_seconds)):
            raise RecordingError(f"chunk_seconds must be > 0, got {chunk_seconds!r}")
        if max_queue < 1:
            raise RecordingError(f"max_queue must be >= 1, got {max_queue!r}")
        problem = attachments_problem(attachments or {})
        if problem:
            raise RecordingError(problem)
        self.path = Path(os.devnull if path is None else path)  # None: streaming only
        atts = {name: (media, bytes(data))
                for name, (media, data) in (attachments or {}).items()}
        setup = {
            "path": str(self.path), "chunk_seconds": float(chunk_seconds),
            "session": session_metadata(metadata), "attachments": atts,
            "channels": {t: [_TOPIC_IDS[t], CHANNELS[t][0]] for t in CHANNELS},
            "loop_core": loop_core, "foxglove": list(foxglove) if foxglove else None,
        }
        fd = setup["fd"] = (os.open(os.devnull, os.O_WRONLY | os.O_CLOEXEC) if path is None
                            else create_file(self.path, overwrite))
        try:
            self._proc = subprocess.Popen(
                # -P: the working folder stays off sys.path (a console/ there is not ours)
                [sys.executable, "-P", "-m", "console.recording.writer"],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=child_env(), bufsize=0,
                start_new_session=False, close_fds=True, pass_fds=(fd,))
        except OSError as e:
            raise RecordingError(f"cannot start the recording writer: {e}") from e
        finally:
            os.close(fd)  # the writer process has its copy
        self._max_queue = int(max_queue)
        self._backpressure = backpressure
        self._clock0: tuple[int, int] | None = None  # (first log time, wall ns then)
        self._status_due = self._due  # read the writer's status then
        self._queued = 0          # messages handed to the queue
        self._sent = 0            # messages written to the pipe
        self._lost = 0            # dropped by the calls: no room, or after a failure
        self._status: dict = {"bytes": 0, "written": 0, "error": ""}
        self._status_buf: bytes | None = b""  # a status line not yet complete; None: ended
        self.error = ""
        """"" or a clear message (e.g. disk full); after it the file is incomplete. An
        attribute, not a property (the engine reads it every tick): the writer's status is
        read at hand-overs (every ≈``STATUS_S``)."""
        self._closing = False
        self._closed = False
        assert self._proc.stdin is not None
        # frames not yet in the pipe; 1 MiB of slack in it
        self._out = FrameWriter(self._proc.stdin.fileno(), pipe_bytes=1 << 20)
        assert self._proc.stdout is not None
        os.set_blocking(self._proc.stdout.fileno(), False)
        self._status_poll = select.poll()
        self._status_poll.register(self._proc.stdout.fileno(), select.POLLIN)
        self._control(("S", setup))
        # Wait until the file has its header and metadata: set-up problems surface here,
        # and nothing logged from now on waits for the writer's start-up (≈0.3 s).
        if not self._read_status(30.0, first=True):
            self._abort()
            raise RecordingError(f"the recording writer for {self.path} did not start in 30 s")
        if self.error:
            err = self.error
            self._abort()
            raise RecordingError(err)

    def _abort(self) -> None:
        self._closing = self._closed = True
        with contextlib.suppress(OSError):
            self._proc.kill()
        self._proc.wait()

    def _control(self, item: tuple) -> None:
        """Send a set-up / end frame, waiting for room in the pipe."""
        self._out.put(item)
        self._drain(block=True)

    def _drain(self, block: bool = False) -> None:
        """Write queued bytes into the writer's pipe: what fits now, or all (``block``).

        The pipe is non-blocking, so the caller never waits for the writer process; no
        sender thread means no GIL hand-offs in the tick.
        """
        out = self._out
        while out.pending and not self.error:
            try:  # one system call for what is queued (a batch: header, records, arrays)
                self._sent += out.write()
            except BlockingIOError:
                if not block:
                    return
                out_fd = self._proc.stdout
                status = [] if self._status_buf is None or out_fd is None else [out_fd.fileno()]
                if out.wait_writable(0.5, status):  # the writer's status: read it, or it
                    self._read_status()             # could wait for us to
                continue
            except OSError as e:  # the writer process is gone (broken pipe)
                self._read_status(5.0)  # its last words (an I/O error), up to its end
                code = self._proc.poll()
                self._set_error(self._status.get("error") or
                                f"the recording writer stopped ({e}; exit code {code})")
                return
            self._set_room()

    def _sync(self) -> None:
        """Count in ``_nbuf`` what the log calls took from ``_room`` since ``_set_room``."""
        self._nbuf += self._granted - self._room
        self._granted = self._room

    def _set_room(self) -> None:
        """``_room``: messages the log calls may add before the queue or the batch is full,
        or -1 while every call must take ``_admit`` (before the first message, after an
        error, once closing)."""
        self._sync()
        self._room = self._granted = (
            -1 if self.error or self._closing or self._clock0 is None
            else min(self._max_queue - (self._queued + self._nbuf - self._sent),
                     BATCH_MESSAGES - self._nbuf))

    # -- caller side ---------------------------------------------------------------------

    def log(self, topic: str, t_ns: int, payload: Any) -> None:
        """Queue one message (never blocks unless ``backpressure``; never raises on I/O).

        Args:
            topic: one of ``CHANNELS``.
            t_ns: log time (engine clock, ns).
            payload: see ``CHANNELS``; a ``Sample`` for ``/input/*``.

        Raises:
            RecordingError: unknown topic or a call after ``close`` (programming errors).
        """
        if topic not in _TOPIC_IDS:
            raise RecordingError(
                f"unknown recording topic {topic!r}; topics: {', '.join(CHANNELS)}")
        t_ns = t_ns if type(t_ns) is int else int(t_ns)
        if self._room < 1 and not self._admit(t_ns, 1, f"log({topic!r})"):
            return
        self._batch.append((len(self._ticks), topic, t_ns, _pack_sample(payload)
                            if type(payload) is Sample else _pack(payload)))
        self._room -= 1
        if t_ns >= self._check_t:
            self._check_time(t_ns)

    def log_tick(self, t_ns: int, raw: Command, governed: Command, code: Any,
                 state: RobotState, vibration: Any = None, tf: bool = False,
                 links: Any = None, operator: Any = None) -> None:
        """Queue the engine's per-tick channels as one record (one call, not five to seven).

        The writer process splits it into exactly the messages (same payloads, same
        order) that these ``log`` calls would write:

        - ``/command/raw``: ``raw`` (twist, gripper, reanchor);
        - ``/command/governed``: ``{"twist", "gripper"}`` of ``governed`` and ``code``;
        - ``/robot/joint_states``: ``{"position": q, "velocity": qd, "gripper"}``;
        - ``/robot/eef``: ``{"pose": state.eef}``;
        - ``/tf`` (when ``tf``): ``{"frames": {"tool": state.eef, **state.objects},
          "links": links, "operator": operator}`` (the last two when given);
        - ``/robot/wrench``: ``{"force", "torque", "contacts": ["a-b", ...] sorted}``;
        - ``/scene/force`` and ``/robot/force`` (when ``tf``): ``{"force", "eef", "code"}``,
          ``{"force"}``;
        - ``/feedback/vibration`` (when ``vibration`` is given): ``{"vibration_hz"}``.

        The seven arrays travel as one string of their bytes (C order) when they are
        float64 and ``vibration`` is a tuple (or None); anything else takes the ``log``
        calls above. Their shapes go to the writer when the arrays' total size changes
        (from the first tick on): a change that keeps the total (a (4, 4) pose handed over
        as (16,)) is recorded with the shapes last sent, the values exactly. The scalars
        and the vibration's values are checked and packed like ``log``'s once per batch;
        the contact names and the status code are recorded when they change. Overflow
        drops (and counts) the record whole.

        Args:
            t_ns: the tick's log time (engine clock, ns).
            raw, governed: the mapper's command and the governor's output.
            code: the governor's status code (a ``Status``, or its name).
            state: the backend's state after the step.
            vibration: the feedback sinks' (3,) frequencies (Hz) as a tuple, or None
                without sinks.
            tf: also record ``/tf``, ``/scene/force`` and ``/robot/force`` this tick.
            links: with ``tf``, the backend's link frames (``RobotBackend.frames``).
            operator: with ``tf``, the mapper's operator frames (``Mapper.frames``).
        """
        twist, out, q, qd, eef, force, torque = arrays = (
            raw.twist, governed.twist, state.q, state.qd, state.eef, state.force, state.torque)
        try:
            f8 = (twist.dtype, out.dtype, q.dtype, qd.dtype, eef.dtype, force.dtype,
                  torque.dtype) == _F8S
        except AttributeError:  # not arrays
            f8 = False
        if not f8 or (vibration is not None and type(vibration) is not tuple):
            self._log_tick_by_message(t_ns, raw, governed, code, state, vibration, tf, links,
                                      operator)
            return
        # room for the most a tick logs (9): n itself is needed only on the slow path
        if self._room < 9 and not self._admit(t_ns, _tick_messages(vibration, tf),
                                               "log_tick()"):
            return
        try:
            data = b"".join(arrays)  # type: ignore[arg-type]  # arrays are buffers
        except TypeError:  # not C-contiguous
            data = b"".join([a.tobytes() for a in arrays])  # C order
        if len(data) != self._tick_bytes:
            self._new_shapes(arrays, len(data))
        self._arrays += data
        contacts = state.contacts
        if contacts is not self._contacts and (contacts or self._names):
            self._new_contacts(contacts)  # (an empty set is a new object each time)
        if code is not self._code:
            self._code = code
            self._batch.append((len(self._ticks), _CODE, _code_name(code)))
        # the scalars as they are: _hand_over checks their types, once for the batch
        self._ticks.extend((t_ns, raw.gripper, raw.reanchor, governed.gripper, state.gripper,
                            vibration))
        if tf:
            self._batch.append((len(self._ticks) - _TICK_FIELDS, _EXTRAS,
                                _pack(state.objects), _pack(links) if links else None,
                                _pack(operator) if operator else None))
            self._room -= 3
        self._room -= 5 if vibration is None else 6
        if t_ns >= self._check_t:  # (also: t_ns is a number)
            self._check_time(t_ns)

    def _new_shapes(self, arrays: tuple, nbytes: int) -> None:
        """Tell the writer the arrays' shapes (from this tick on; sent when they change)."""
        self._tick_bytes = nbytes
        self._batch.append((len(self._ticks), _SHAPES, tuple(a.shape for a in arrays)))

    def _new_contacts(self, contacts: Any) -> None:
        """Tell the writer the contact names when they change. The set seldom changes, and
        a backend that caches its sets hands over the same object: a frozenset is kept
        and compared by identity next time, a mutable set is looked at every tick."""
        if contacts != self._contacts:
            names = _contact_names(contacts)
            if names != self._names:
                self._names = names
                self._batch.append((len(self._ticks), _CONTACTS, names))
        self._contacts = contacts if type(contacts) is frozenset else None

    def _log_tick_by_message(self, t_ns: int, raw: Command, governed: Command, code: Any,
                             state: RobotState, vibration: Any, tf: bool, links: Any = None,
                             operator: Any = None) -> None:
        """``log_tick`` as single ``log`` calls (for arrays that are not float64)."""
        self.log("/command/raw", t_ns, {"twist": raw.twist, "gripper": raw.gripper,
                                        "reanchor": raw.reanchor})
        self.log("/command/governed", t_ns, {"twist": governed.twist,
                                             "gripper": governed.gripper, "code": _code_name(code)})
        self.log("/robot/joint_states", t_ns, {"position": state.q, "velocity": state.qd,
                                               "gripper": state.gripper})
        self.log("/robot/eef", t_ns, {"pose": state.eef})
        if tf:
            payload: dict = {"frames": {"tool": state.eef, **state.objects}}
            if links:
                payload["links"] = links
            if operator:
                payload["operator"] = operator
            self.log("/tf", t_ns, payload)
        self.log("/robot/wrench", t_ns, {"force": state.force, "torque": state.torque,
                                         "contacts": _contact_names(state.contacts)})
        if tf:
            self.log("/scene/force", t_ns, {"force": state.force, "eef": state.eef,
                                            "code": _code_name(code)})
            self.log("/robot/force", t_ns, {"force": state.force})
        if vibration is not None:
            self.log("/feedback/vibration", t_ns, {"vibration_hz": vibration})

    def _admit(self, t_ns: int, n: int, what: str) -> bool:
        """Room for ``n`` more messages? Counts them as dropped when not. Hands a full
        batch over first; the wall clock is read at this call (log time may go back)."""
        self._sync()
        if self.error or self._closing:
            if self._closing:
                raise RecordingError(f"{what} after the recording was closed")
            self._lost += n
            return False
        if self._clock0 is None:
            self._clock0 = (t_ns, time.monotonic_ns())
        self._check_t = t_ns  # this call looks at the wall clock (log time may go back)
        if self._nbuf + n > BATCH_MESSAGES or (self._nbuf and _monotonic() >= self._due):
            self._hand_over()
        in_flight = self._queued + self._nbuf - self._sent
        if in_flight and in_flight + n > self._max_queue and self._out.pending:
            self._drain()  # the writer may have caught up: then no more is lost
            in_flight = self._queued + self._nbuf - self._sent
        if in_flight and in_flight + n > self._max_queue:
            if not self._may_wait(t_ns):
                self._lost += n
                return False
            self._wait_for_room(n)
            if self.error:
                self._lost += n
                return False
        self._set_room()
        return True

    def _check_time(self, t_ns: int) -> None:
        """At most every ``CHECK_NS`` of log time: hand the batch over once it is
        ``BATCH_S`` old on the wall clock."""
        self._check_t = t_ns + CHECK_NS
        if _monotonic() >= self._due:
            self._hand_over()

    def _may_wait(self, t_ns: int) -> bool:
        if self._backpressure is not None:
            return self._backpressure
        assert self._clock0 is not None
        log_dt = t_ns - self._clock0[0]
        wall_dt = time.monotonic_ns() - self._clock0[1]
        return log_dt > 2 * max(wall_dt, 1) and log_dt > 100_000_000

    def _wait_for_room(self, n: int) -> None:
        self._hand_over()
        while not self.error and self._sent < self._queued and (
                self._queued - self._sent + n > self._max_queue):
            time.sleep(0.001)
            self._drain()
            self._read_status()

    def log_sample(self, sample: Sample, t_ns: int | None = None) -> None:
        """Record an input sample on ``INPUT_TOPICS[sample.kind]``, its gesture reading
        (when it has one) on ``/gesture`` at ``t_ns``, and its ``"truth"`` value (a
        simulated operator's true hand position, m) on ``/operator/truth`` at
        ``sample.t_ns``: one record, which the writer splits into these messages.

        Args:
            sample: what the engine received from a source.
            t_ns: the engine tick time at which it was received (default ``sample.t_ns``);
                ``ReplaySource`` hands the sample back at this time.
        """
        t_ns = sample.t_ns if t_ns is None else t_ns
        t_ns = t_ns if type(t_ns) is int else int(t_ns)
        n = 1 + (sample.gesture is not None) + ("truth" in sample.values)
        if self._room < n and not self._admit(t_ns, n, "log_sample()"):
            return
        self._batch.append((len(self._ticks), _INPUT,
                            INPUT_TOPICS.get(sample.kind, "/input/other"), t_ns,
                            _pack_sample(sample)))
        self._room -= n
        if t_ns >= self._check_t:
            self._check_time(t_ns)

    def flush(self) -> None:
        """Hand the current batch to the writer now (no wait for the disk)."""
        self._hand_over()

    def _hand_over(self) -> None:
        """Marshal the batch (records, tick scalars) and queue it with the tick arrays'
        bytes; write what the pipe takes; read the writer's status now and then."""
        self._sync()
        if self._nbuf:
            ticks = self._ticks
            if not _marshal_safe(ticks):
                ticks = _packed_ticks(ticks)
            # one marshal call (an object met again, a name, a shape, is a reference); the
            # arrays' bytes go as the frame's data, not joined
            n = self._nbuf
            self._out.put((self._batch, ticks), self._arrays, n)
            self._batch = []
            self._ticks = []
            self._arrays = bytearray()
            self._nbuf = 0
            self._queued += n
        if self._out.pending:
            self._drain()
        now = _monotonic()
        if now >= self._status_due:  # a system call: not at every batch
            self._status_due = now + STATUS_S
            if self._status_poll.poll(0):
                self._read_status()
        self._due = now + BATCH_S
        self._set_room()

    def sync(self, timeout_s: float = 60.0) -> str:
        """Wait until every message handed over so far is in a finished chunk on disk, or
        the writer failed; returns ``error`` ("" when all is written).

        For the end of a simulated-time trial, where waiting misses no deadline: the
        writer works behind the log calls, so a full disk may otherwise be known only at
        ``close``, after the trial's result.
        """
        if self._closing or self.error:
            return self.error
        self._hand_over()
        target = self._queued
        self._control(("F",))
        deadline = time.monotonic() + timeout_s
        while not self.error and int(self._status.get("written", 0)) < target:
            left = deadline - time.monotonic()
            if left <= 0:
                self._set_error(f"the recording writer did not write {self.path} within "
                                f"{timeout_s:g} s")
                break
            self._read_status(left, first=True)
        return self.error

    def close(self, complete: bool = True, reason: str = "") -> None:
        """Finish the file: ``teleop.end`` record (``complete``), summary, footer; wait.

        Args:
            complete: False when the session ended abnormally (the reader reports it).
            reason: why it is incomplete (recorded).
        """
        if self._closed or self._closing:
            return
        self._hand_over()
        self._closing = True
        self._set_room()
        why = reason or ("" if complete else "closed as incomplete by the console")
        self._drain(block=True)
        if not self.error:
            self._control(("E", bool(complete), why, self._lost))
        with contextlib.suppress(OSError):
            self._proc.stdin.close()  # type: ignore[union-attr]
        self._read_status(120.0)  # up to the writer's end
        try:
            self._proc.wait(timeout=5 if self._status_buf is None else 0)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
            self._set_error("the recording writer did not finish within 120 s; killed")
        if self._status.get("error") and not self.error:
            self._set_error(self._status["error"])
        if self._proc.returncode not in (0, None) and not self.error:
            self._set_error(f"the recording writer exited with code {self._proc.returncode}")
        self._closed = True

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        self.close(complete=exc_type is None,
                   reason="" if exc_type is None else f"session raised {exc_type}")

    @property
    def bytes_written(self) -> int:
        """Bytes on disk in finished chunks (updated at every chunk)."""
        self._read_status()
        return int(self._status.get("bytes", 0))

    @property
    def live(self) -> dict[str, Any]:
        """The live stream: ``{"url", "clients"}`` (clients as of the writer's last status,
        ≤ 0.5 s old, read at hand-overs), ``{"error"}`` when the server did not start, {}
        without one."""
        st = self._status
        if st.get("live_error"):
            return {"error": st["live_error"]}
        if st.get("live"):
            return {"url": st["live"], "clients": int(st.get("clients", 0))}
        return {}

    @property
    def dropped(self) -> int:
        """Messages given to ``log`` that are not (and will not be) in the file.

        Overflow and calls after a failure, plus, once the writer failed or the recorder
        is closed, every queued message the writer did not put in a finished chunk.
        """
        self._read_status()
        lost = 0
        if self.error or self._closed:
            lost = max(0, self._queued - int(self._status.get("written", 0)))
        return self._lost + lost

    @property
    def messages_written(self) -> int:
        """Messages in finished chunks so far."""
        self._read_status()
        return int(self._status.get("written", 0))

    def _set_error(self, msg: str) -> None:
        if not self.error:
            self.error = msg
            self._set_room()

    def _read_status(self, wait_s: float = 0.0, *, first: bool = False) -> bool:
        """Take in the writer's status lines (JSON, one per finished chunk) from its pipe.

        In the caller's thread, so no second thread competes with the tick for the GIL.
        Without ``wait_s`` only what has arrived; else wait up to ``wait_s`` (s) for the
        first line (``first``) or for the writer's end. True when that came.
        """
        deadline = time.monotonic() + wait_s
        got = False
        out = self._proc.stdout.fileno()  # type: ignore[union-attr]
        while self._status_buf is not None:
            try:
                chunk = os.read(out, 65536)
            except BlockingIOError:
                left = deadline - time.monotonic()
                if left <= 0 or (first and got):
                    return got
                select.select([out], [], [], left)
                continue
            except OSError:
                chunk = b""
            if not chunk:
                self._status_buf = None
                self._set_error("" if self._closing else "the recording writer process ended")
                break
            *lines, self._status_buf = (self._status_buf + chunk).split(b"\n")
            for line in lines:
                try:
                    st = json.loads(line)
                except ValueError:
                    continue
                self._status = {**self._status, **st}
                if st.get("error"):
                    self._set_error(st["error"])
                got = True
        return True

# ---------------------------------------------------------------------------------------
# Writer process


def create_file(path: Path, overwrite: bool = False) -> int:
    """Create the recording file: a write-only fd of a new regular file, mode 0600.

    ``O_CREAT | O_EXCL | O_NOFOLLOW`` (``O_TRUNC`` instead of ``O_EXCL`` with
    ``overwrite``): an existing file is replaced only when asked, a symbolic link never
    followed. A missing folder is created (0700) only inside ``recordings_dir()``.

    Raises:
        RecordingError: one line naming the file and why.
    """
    from console.profiles import recordings_dir

    def fail(why: str) -> RecordingError:
        return RecordingError(f"cannot create recording {path}: {why}")

    parent = path.parent
    if not parent.is_dir():
        home = Path(os.path.realpath(recordings_dir()))
        if not Path(os.path.realpath(parent)).is_relative_to(home):
            raise fail(f"folder {parent} does not exist (create it first)")
        _make_folders(parent, fail)
    flags = (os.O_WRONLY | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC
             | (os.O_TRUNC if overwrite else os.O_EXCL))
    try:
        fd = os.open(path, flags, 0o600)
    except OSError as e:
        if e.errno == errno.ELOOP or (e.errno == errno.EEXIST and path.is_symlink()):
            raise fail("it is a symbolic link (refused)") from None
        if e.errno == errno.EEXIST:
            raise fail("it exists (give --overwrite to replace it)") from None
        if e.errno == errno.ENXIO:  # a FIFO no one reads
            raise fail("not a regular file") from None
        raise fail(e.strerror or str(e)) from None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise fail("not a regular file")
        os.fchmod(fd, 0o600)  # whatever the umask, or the mode a replaced file had
        os.set_blocking(fd, True)
    except BaseException:
        os.close(fd)
        raise
    return fd


def _make_folders(folder: Path, fail: Any) -> None:
    """Create ``folder`` and its missing parents, each 0700 whatever the umask."""
    missing = []
    while not folder.exists():
        missing.append(folder)
        folder = folder.parent
    for d in reversed(missing):
        try:
            os.mkdir(d, 0o700)
            os.chmod(d, 0o700)
        except FileExistsError:
            pass
        except OSError as e:
            raise fail(f"cannot create folder {d}: {e.strerror}") from None
