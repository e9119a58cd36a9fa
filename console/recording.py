"""Session recording to MCAP (DESIGN.md §13): writer, schemas, metadata, tolerant reader.

One MCAP file per session, written with the ``mcap`` library: JSON messages with JSON
Schema (``message_encoding "json"``), Foxglove's ``foxglove.PoseInFrame`` (``/robot/eef``)
and ``foxglove.FrameTransforms`` (``/tf``) schemas so Foxglove shows poses and frames with
no set-up, a ``teleop.session`` metadata record and attachments (gesture model,
calibration).

How writing stays off the tick (measured in ``bench/recording.py``):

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
  writer catches up) and from there, in one ``writev``, into a non-blocking pipe to a
  **writer process** (this file run as a script), written from the log calls themselves
  when the pipe has room (≈0.1 ms per 2048-message batch). The log calls look at the
  wall clock only every ``CHECK_NS`` of log time. No thread: the writer's status lines
  are read at hand-overs, so nothing competes with the tick for the GIL.
- The writer process runs at nice 10 (it has a queue, the tick has deadlines) and off the
  core a real-time loop claims (``console.engine.loop_core``); it reads its
  pipe every ``POLL_S`` instead of waiting on it, so the tick's writes wake nobody (a
  wake-up is an interrupt to the other core, ≈40 µs of the tick in a VM).
- The writer process splits each batch back into the channels' messages, in the order
  they were logged (``TickStream``), and builds the JSON (orjson: ≈25 ns per float
  against ≈450 ns for the standard library) and the Foxglove messages; MCAP framing and
  zstd run there too, on the other core. The ``mcap`` writer's own per-message cost
  (≈4 µs) is most of what is left.
- The writer closes a chunk every ``chunk_seconds`` (0.5 s) as well as at 1 MiB, so a
  ``kill -9`` of both processes loses at most ≈0.5 s; if only the console process dies,
  the writer sees end-of-input, records ``teleop.end`` with ``complete = false`` and
  writes a proper footer.
- An I/O error (disk full, file-size limit) stops the writer: ``Recorder.error`` says what
  happened, later ``log`` calls are counted as dropped, and the file stays readable up to
  the last finished chunk (it has no footer: the reader reports it incomplete).

Reading (``open_reader``) never raises on damage: it walks the records itself, checks
every chunk's CRC, the ``teleop.*`` metadata checksums, attachment CRCs, the data-section
CRC and the summary CRC, resynchronises after damage, and lists what it found in
``Recording.damage``.

Non-finite floats are written as the strings ``"NaN"``, ``"Infinity"``, ``"-Infinity"``
(the protobuf JSON convention) so that replay sees exactly what the source produced.
"""

from __future__ import annotations

import contextlib
import enum
import hashlib
import json
import marshal
import math
import os
import pickle
import select
import signal
import struct
import subprocess
import sys
import time
import zlib
from collections import deque
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from io import BytesIO
from itertools import chain, islice
from pathlib import Path
from typing import Any

from orjson import dumps as _orjson_dumps

_WRITER_PROCESS = __name__ == "__main__"
if not _WRITER_PROCESS:  # the writer process needs neither (fast start-up)
    import numpy as np

    from console.errors import RecordingError
    from console.types import Command, GestureReading, ModeEvent, RobotState, Sample

FORMAT = "teleop-recording/1"
SESSION_RECORD = "teleop.session"
CHANNELS_RECORD = "teleop.channels"
END_RECORD = "teleop.end"
CRC_KEY = "_crc32"

# ---------------------------------------------------------------------------------------
# Schemas
# ---------------------------------------------------------------------------------------

_NUM = {"type": ["number", "string"],
        "description": "a float; non-finite values are the strings NaN, Infinity, -Infinity"}
_VEC3 = {"type": "array", "items": _NUM, "minItems": 3, "maxItems": 3}
_TIME = {"title": "time", "type": "object",
         "properties": {"sec": {"type": "integer", "minimum": 0},
                        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}}
_FOX_VECTOR3 = {"title": "foxglove.Vector3", "type": "object",
                "properties": {k: {"type": "number"} for k in "xyz"}}
_FOX_QUAT = {"title": "foxglove.Quaternion", "type": "object",
             "properties": {k: {"type": "number"} for k in "xyzw"}}
_FOX_POSE = {"title": "foxglove.Pose", "type": "object",
             "properties": {"position": _FOX_VECTOR3, "orientation": _FOX_QUAT}}
_FOX_POSE_IN_FRAME = {
    "title": "foxglove.PoseInFrame", "type": "object",
    "description": "A timestamped pose for an object or reference frame in 3D space",
    "properties": {"timestamp": _TIME, "frame_id": {"type": "string"}, "pose": _FOX_POSE}}
_FOX_FRAME_TRANSFORM = {
    "title": "foxglove.FrameTransform", "type": "object",
    "properties": {"timestamp": _TIME, "parent_frame_id": {"type": "string"},
                   "child_frame_id": {"type": "string"}, "translation": _FOX_VECTOR3,
                   "rotation": _FOX_QUAT}}
_FOX_FRAME_TRANSFORMS = {
    "title": "foxglove.FrameTransforms", "type": "object",
    "description": "An array of FrameTransform messages",
    "properties": {"transforms": {"type": "array", "items": _FOX_FRAME_TRANSFORM}}}


def _obj(title: str, doc: str, **props: Any) -> dict:
    return {"title": title, "type": "object", "description": doc, "properties": props}


_SAMPLE = _obj(
    "teleop.InputSample",
    "One console.Sample as the engine received it (log time = the engine tick that read "
    "it). values: name -> nested number lists; shapes / dtypes rebuild the arrays exactly.",
    t_ns={"type": "integer", "description": "acquisition time (engine clock, ns)"},
    source={"type": "string", "description": "role name in the profile"},
    kind={"type": "string"},
    values={"type": "object"},
    shapes={"type": "object"},
    dtypes={"type": "object"},
    events={"type": "array", "items": {"type": "string"}},
    valid={"type": "boolean"}, reason={"type": "string"},
    gesture={"type": ["object", "null"]},
    motion={"type": "boolean"},
)
_GESTURE = _obj("teleop.Gesture", "The left-hand classifier's reading (console.GestureReading)",
                label={"type": "integer"}, name={"type": "string"},
                log_likelihood=_NUM, p0=_NUM, debounce={"type": "integer"},
                debounce_frames={"type": "integer"})
_MODE = _obj("teleop.Mode", "A mode FSM transition", mode={"type": "string"},
             previous={"type": "string"}, event={"type": "string"})
_COMMAND = _obj("teleop.Command", "EEF command: twist [wx, wy, wz, vx, vy, vz] at the TCP in "
                "the base frame B (rad/s, m/s); gripper closure 0 open..1 closed or null",
                twist={"type": "array", "items": _NUM, "minItems": 6, "maxItems": 6},
                gripper={"type": ["number", "null"]}, reanchor={"type": "boolean"})
_SAFETY = _obj("teleop.Safety", "Governor status (console.SafetyStatus)",
               code={"type": "string"}, active={"type": "array"}, latched={"type": "array"},
               message={"type": "string"})
_JOINTS = _obj("teleop.JointState", "Joint positions (rad) and velocities (rad/s)",
               position={"type": "array", "items": _NUM},
               velocity={"type": "array", "items": _NUM},
               gripper={"type": "number", "description": "gripper opening (m)"})
_WRENCH = _obj("teleop.Wrench", "What the environment exerts on the tool, in B",
               force={**_VEC3, "description": "N"}, torque={**_VEC3, "description": "N·m"})
_VIBRATION = _obj("teleop.Vibration", "Vibrotactile frequency per axis x, y, z of B (Hz)",
                  vibration_hz=_VEC3)
_TRUTH = _obj("teleop.OperatorTruth", "The simulated operator's true hand pose (motion "
              "capture): position (m) and orientation [w, x, y, z] in frame_id",
              frame_id={"type": "string"}, position=_VEC3,
              orientation={"type": "array", "items": _NUM})
_TRIAL_EVENT = _obj("teleop.TrialEvent", "Trial lifecycle event", event={"type": "string"},
                    trial={"type": "integer"})
_TRIAL_RESULT = _obj("teleop.TrialResult", "One trial's score (console.TrialResult) with its "
                     "trial number and scale label", trial={"type": "integer"},
                     scale={"type": "string"}, result={"type": "object"})

CHANNELS: dict[str, tuple[str, dict]] = {
    "/input/imu": ("teleop.InputSample", _SAMPLE),
    "/input/hands": ("teleop.InputSample", _SAMPLE),
    "/input/keys": ("teleop.InputSample", _SAMPLE),
    "/input/eef": ("teleop.InputSample", _SAMPLE),
    "/input/other": ("teleop.InputSample", _SAMPLE),
    "/gesture": ("teleop.Gesture", _GESTURE),
    "/mode": ("teleop.Mode", _MODE),
    "/command/raw": ("teleop.Command", _COMMAND),
    "/command/governed": ("teleop.Command", _COMMAND),
    "/safety": ("teleop.Safety", _SAFETY),
    "/robot/joint_states": ("teleop.JointState", _JOINTS),
    "/robot/eef": ("foxglove.PoseInFrame", _FOX_POSE_IN_FRAME),
    "/tf": ("foxglove.FrameTransforms", _FOX_FRAME_TRANSFORMS),
    "/robot/wrench": ("teleop.Wrench", _WRENCH),
    "/feedback/vibration": ("teleop.Vibration", _VIBRATION),
    "/operator/truth": ("teleop.OperatorTruth", _TRUTH),
    "/trial/events": ("teleop.TrialEvent", _TRIAL_EVENT),
    "/trial/result": ("teleop.TrialResult", _TRIAL_RESULT),
}
"""topic -> (schema name, JSON Schema). Channel ids are 1.. in this order.

What ``Recorder.log`` expects per topic (plain dicts; values may be NumPy arrays/scalars,
enums, frozen dataclasses):

- ``/input/*``: a ``console.Sample`` (use ``log_sample``); the topic follows its kind.
- ``/robot/eef``: ``{"pose": (4, 4) T_B_TCP}`` or ``{"position": (3,), "orientation": (4,)
  [w, x, y, z]}``; optional ``frame_id`` (default ``"base"``).
- ``/tf``: ``{"frames": {child: pose}}`` (or the mapping itself) where a pose is a (4, 4)
  transform or ``[x, y, z, qw, qx, qy, qz]`` (``RobotState.objects``), parent ``"base"``
  unless ``"parent"`` is given.
- ``/command/*``: ``{"twist", "gripper", "reanchor"}`` or a ``console.Command``;
  ``/safety``: a ``SafetyStatus`` or its fields; ``/gesture``: a ``GestureReading``.
- ``/robot/joint_states``: ``{"position", "velocity", "gripper"}``; ``/robot/wrench``:
  ``{"force", "torque"}``; ``/feedback/vibration``: ``{"vibration_hz"}``;
  ``/operator/truth``: ``{"position", "orientation", "frame_id"}``;
  ``/trial/events``: ``{"event", "trial", ...}``; ``/trial/result``:
  ``{"trial", "scale", "result": TrialResult | dict, ...}``.
"""

INPUT_TOPICS: dict[str, str] = {
    "imu": "/input/imu", "hands": "/input/hands", "keys": "/input/keys",
    "eef": "/input/eef", "twist": "/input/eef",
}
"""Sample kind -> topic; other kinds go to ``/input/other``."""

_TOPIC_IDS = {topic: i + 1 for i, topic in enumerate(CHANNELS)}
_INPUT_SET = frozenset(t for t in CHANNELS if t.startswith("/input/"))

# ---------------------------------------------------------------------------------------
# Packing (caller side): builtin values only, no float formatting
# ---------------------------------------------------------------------------------------

_ND = None if _WRITER_PROCESS else np.ndarray
_F8 = None if _WRITER_PROCESS else np.dtype(np.float64)
_F8S = (_F8,) * 7
_PLAIN = (float, int, str, bool)


_DTYPES: dict[Any, str] = {}


def _dt(d: np.dtype) -> str:
    if d is _F8:  # most arrays: no hashing of the dtype
        return "<f8"
    s = _DTYPES.get(d)
    if s is None:
        s = _DTYPES[d] = d.str
    return s


def _pack(v: Any) -> Any:
    """Turn a payload value into marshal-able builtins; tuples are reserved as tags."""
    t = type(v)
    if t is dict:
        out = {}
        for k, x in v.items():
            if type(k) is not str:
                k = str(k)  # JSON keys are strings (and marshal takes builtins only)
            tx = type(x)
            if tx is _ND:
                out[k] = ("a", _dt(x.dtype), x.shape, x.tobytes())
            elif tx is float or tx is int or tx is str or tx is bool or x is None:
                out[k] = x
            else:
                out[k] = _pack(x)
        return out
    if t is float or t is int or t is str or t is bool or v is None:
        return v
    if t is _ND:
        return ("a", _dt(v.dtype), v.shape, v.tobytes())
    if t is list or t is tuple:
        return [x if type(x) is float else _pack(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, enum.Enum):
        return v.name
    if isinstance(v, (frozenset, set)):
        return sorted((_pack(x) for x in v), key=repr)
    if isinstance(v, Mapping):
        return {str(k): _pack(x) for k, x in v.items()}
    fields = getattr(t, "__dataclass_fields__", None)
    if fields is not None:
        return {k: _pack(getattr(v, k)) for k in fields}
    for base in _PLAIN:
        if isinstance(v, base):
            return base(v)
    if isinstance(v, np.ndarray):
        return _pack(np.asarray(v))
    return ("p", pickle.dumps(v))


_TICK_FIELDS = 6
"""A log_tick's scalars in a batch: t_ns, raw gripper, reanchor, governed gripper, gripper
opening, and the vibration (a tuple of floats, or None)."""
_SHAPES, _CONTACTS, _CODE, _EXTRAS, _INPUT = (
    "#shapes", "#contacts", "#code", "#extras", "#sample")
"""Tags of batch records: the tick arrays' shapes, the contact names and the status code
from this tick on (sent when they change), a tick's /tf objects, an input sample (with its
gesture and truth)."""
_GESTURE_FIELDS = ("label", "name", "log_likelihood", "p0", "debounce", "debounce_frames")
"""A ``GestureReading``'s fields, in the order ``_pack_sample`` keeps them."""
_SCALARS = frozenset({int, float, bool, str, type(None)})
_TICK_TYPES = _SCALARS | {tuple}


def _marshal_safe(ticks: list) -> bool:
    """Every tick scalar a builtin marshal writes as itself, and every vibration a tuple of
    them (NumPy scalars have the buffer protocol: marshal would write them as bytes)."""
    types = tuple(map(type, ticks))
    first = types[:_TICK_FIELDS]  # usually every tick's types are the first one's
    if types == first * (len(types) // _TICK_FIELDS):
        types = first
    if tuple not in types:
        return _SCALARS.issuperset(types)
    return (_TICK_TYPES.issuperset(types) and _SCALARS.issuperset(
        map(type, chain.from_iterable(filter(None, ticks[_TICK_FIELDS - 1::_TICK_FIELDS])))))


def _packed_ticks(ticks: list) -> list:
    """Tick scalars as ``log`` would pack them (NumPy scalars and the like)."""
    out = list(ticks)
    for i, x in enumerate(out):
        if i % _TICK_FIELDS == _TICK_FIELDS - 1:
            out[i] = None if x is None else _pack(x)  # a list: not read as a tag
        elif type(x) not in _SCALARS:
            out[i] = _pack(x) if i % _TICK_FIELDS else int(x)
    return out


def _tick_messages(vibration: Any, tf: bool) -> int:
    """Messages of one ``log_tick``: five, with vibration and /tf when given."""
    return 5 + (vibration is not None) + (1 if tf else 0)


def _code_name(code: Any) -> str:
    """A status code as recorded: its name."""
    return code if type(code) is str else code.name if isinstance(code, enum.Enum) else str(code)


def _contact_names(contacts: frozenset[tuple[str, str]]) -> list[str]:
    """``{("robot", "object")}`` -> ``["robot-object"]``, sorted."""
    return sorted(map("-".join, contacts)) if contacts else []


def _pack_sample(s: Sample) -> tuple:
    vals = {}
    for k, v in s.values.items():
        a = v if type(v) is _ND else np.asarray(v)
        d = a.dtype
        vals[k] = ("<f8" if d is _F8 else _dt(d), a.shape, a.tobytes())
    g, t, valid, motion = s.gesture, s.t_ns, s.valid, s.motion
    gt = None if g is None else (int(g.label), str(g.name), float(g.log_likelihood),
                                 float(g.p0), int(g.debounce), int(g.debounce_frames))
    return ("s", t if type(t) is int else int(t), s.source, s.kind, vals,
            tuple([e.name for e in s.events]) if s.events else (),
            valid if type(valid) is bool else bool(valid), s.reason, gt,
            motion if type(motion) is bool else bool(motion))


# ---------------------------------------------------------------------------------------
# Recorder (console process)
# ---------------------------------------------------------------------------------------

_FRAME = struct.Struct("<II")
"""A frame's header: bytes of its marshalled value, then bytes of its float64 data."""
_dumps = marshal.dumps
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


def _sha256(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def _with_crc(record: dict[str, str]) -> dict[str, str]:
    """Metadata values are strings; add a CRC-32 over the sorted items (MCAP has none)."""
    body = json.dumps(sorted(record.items()), ensure_ascii=False).encode()
    return {**record, CRC_KEY: f"{zlib.crc32(body):08x}"}


def _check_crc(record: Mapping[str, str]) -> bool:
    if CRC_KEY not in record:
        return False
    rest = {k: v for k, v in record.items() if k != CRC_KEY}
    return _with_crc(rest)[CRC_KEY] == record[CRC_KEY]


def session_metadata(metadata: Mapping[str, Any]) -> dict[str, str]:
    """The ``teleop.session`` record: strings only (non-strings as JSON), with checksums.

    Fills in ``format``, ``console_version`` and, when ``profile`` (the profile text) is
    given, ``profile_sha256``.
    """
    from console import __version__

    out: dict[str, str] = {"format": FORMAT, "console_version": __version__}
    for k, v in metadata.items():
        out[str(k)] = v if isinstance(v, str) else json.dumps(_tojson(_pack(v)), sort_keys=True)
    if "profile" in out and "profile_sha256" not in metadata:
        out["profile_sha256"] = _sha256(out["profile"])
    return _with_crc(out)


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
        path: the ``.mcap`` file to create (its folder is created).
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

    Raises:
        RecordingError: the file cannot be created or the writer process cannot start.
    """

    def __init__(self, path: str | os.PathLike, *, metadata: Mapping[str, Any],
                 attachments: Mapping[str, tuple[str, bytes]] | None = None,
                 chunk_seconds: float = 0.5, max_queue: int = 20000,
                 backpressure: bool | None = None) -> None:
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
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with open(self.path, "wb"):
                pass
        except OSError as e:
            raise RecordingError(f"cannot create recording {self.path}: {e.strerror}") from e
        atts = {name: (media, bytes(data))
                for name, (media, data) in (attachments or {}).items()}
        setup = {
            "path": str(self.path), "chunk_seconds": float(chunk_seconds),
            "session": session_metadata(metadata), "attachments": atts,
            "channels": {t: [_TOPIC_IDS[t], CHANNELS[t][0]] for t in CHANNELS},
        }
        env = dict(os.environ)
        root = str(Path(__file__).resolve().parent.parent)
        env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
        try:
            self._proc = subprocess.Popen(
                # -P: the script's folder (console/, with a types.py) stays off sys.path
                [sys.executable, "-P", str(Path(__file__).resolve()), "--writer"],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env, bufsize=0,
                start_new_session=False, close_fds=True)
        except OSError as e:
            raise RecordingError(f"cannot start the recording writer: {e}") from e
        self._max_queue = int(max_queue)
        self._backpressure = backpressure
        self._clock0: tuple[int, int] | None = None  # (first log time, wall ns then)
        self._status_due = self._due  # read the writer's status then
        self._queue: deque = deque()  # [bytes view, messages, offset] not yet in the pipe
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
        self._fd = self._proc.stdin.fileno()
        with contextlib.suppress(OSError, ImportError):
            import fcntl

            fcntl.fcntl(self._fd, 1031, 1 << 20)  # F_SETPIPE_SZ: 1 MiB of slack (Linux)
        os.set_blocking(self._fd, False)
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
        blob = marshal.dumps(item)
        self._queue.append([memoryview(_FRAME.pack(len(blob), 0) + blob), 0, 0])
        self._drain(block=True)

    def _drain(self, block: bool = False) -> None:
        """Write queued bytes into the writer's pipe: what fits now, or all (``block``).

        The pipe is non-blocking, so the caller never waits for the writer process; no
        sender thread means no GIL hand-offs in the tick.
        """
        q = self._queue
        while q and not self.error:
            try:  # one system call for what is queued (a batch: header, records, arrays)
                k = os.writev(self._fd, [view[off:] for view, _, off in islice(q, 16)])
            except BlockingIOError:
                if not block:
                    return
                status = [] if self._status_buf is None else [self._proc.stdout]
                r, _, _ = select.select(status, [self._fd], [], 0.5)
                if r:  # the writer's status: read it, or it could wait for us to
                    self._read_status()
                continue
            except OSError as e:  # the writer process is gone (broken pipe)
                self._read_status(5.0)  # its last words (an I/O error), up to its end
                code = self._proc.poll()
                self._set_error(self._status.get("error") or
                                f"the recording writer stopped ({e}; exit code {code})")
                return
            while k:
                item = q[0]
                view, n, off = item
                if k < len(view) - off:
                    item[2] = off + k
                    break
                k -= len(view) - off
                q.popleft()
                self._sent += n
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
                 state: RobotState, vibration: Any = None, tf: bool = False) -> None:
        """Queue the engine's per-tick channels as one record (one call, not five to seven).

        The writer process splits it into exactly the messages (same payloads, same
        order) that these ``log`` calls would write:

        - ``/command/raw``: ``raw`` (twist, gripper, reanchor);
        - ``/command/governed``: ``{"twist", "gripper"}`` of ``governed`` and ``code``;
        - ``/robot/joint_states``: ``{"position": q, "velocity": qd, "gripper"}``;
        - ``/robot/eef``: ``{"pose": state.eef}``;
        - ``/tf`` (when ``tf``): ``{"frames": {"tool": state.eef, **state.objects}}``;
        - ``/robot/wrench``: ``{"force", "torque", "contacts": ["a-b", ...] sorted}``;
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
            tf: also record ``/tf`` this tick.
        """
        twist, out, q, qd, eef, force, torque = arrays = (
            raw.twist, governed.twist, state.q, state.qd, state.eef, state.force, state.torque)
        try:
            f8 = (twist.dtype, out.dtype, q.dtype, qd.dtype, eef.dtype, force.dtype,
                  torque.dtype) == _F8S
        except AttributeError:  # not arrays
            f8 = False
        if not f8 or (vibration is not None and type(vibration) is not tuple):
            self._log_tick_by_message(t_ns, raw, governed, code, state, vibration, tf)
            return
        # room for the most a tick logs (7): n itself is needed only on the slow path
        if self._room < 7 and not self._admit(t_ns, _tick_messages(vibration, tf),
                                               "log_tick()"):
            return
        try:
            data = b"".join(arrays)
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
                                _pack(state.objects)))
            self._room -= 1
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
                             state: RobotState, vibration: Any, tf: bool) -> None:
        """``log_tick`` as single ``log`` calls (for arrays that are not float64)."""
        self.log("/command/raw", t_ns, {"twist": raw.twist, "gripper": raw.gripper,
                                        "reanchor": raw.reanchor})
        self.log("/command/governed", t_ns, {"twist": governed.twist,
                                             "gripper": governed.gripper, "code": _code_name(code)})
        self.log("/robot/joint_states", t_ns, {"position": state.q, "velocity": state.qd,
                                               "gripper": state.gripper})
        self.log("/robot/eef", t_ns, {"pose": state.eef})
        if tf:
            self.log("/tf", t_ns, {"frames": {"tool": state.eef, **state.objects}})
        self.log("/robot/wrench", t_ns, {"force": state.force, "torque": state.torque,
                                         "contacts": _contact_names(state.contacts)})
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
        if in_flight and in_flight + n > self._max_queue and self._queue:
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
            # marshal version 4: an object met again (a name, a shape) is a reference
            blob = _dumps((self._batch, ticks))
            floats = self._arrays
            n = self._nbuf
            self._batch = []
            self._ticks = []
            self._arrays = bytearray()
            self._nbuf = 0
            self._queued += n
            # header, records and the arrays' bytes: three items of one writev, not joined
            q = self._queue
            q.append([memoryview(_FRAME.pack(len(blob), len(floats))), 0, 0])
            if floats:  # (an empty item would stay at the queue's head)
                q.append([memoryview(blob), 0, 0])
                q.append([memoryview(floats), n, 0])
            else:
                q.append([memoryview(blob), n, 0])
        if self._queue:
            self._drain()
        now = _monotonic()
        if now >= self._status_due:  # a system call: not at every batch
            self._status_due = now + STATUS_S
            if self._status_poll.poll(0):
                self._read_status()
        self._due = now + BATCH_S
        self._set_room()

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
# ---------------------------------------------------------------------------------------

# The writer process imports neither NumPy nor the console package (start-up ≈0.1 s):
# arrays are rebuilt from their bytes with memoryview casts.
_FORMATS = {"<f8": "d", "<f4": "f", "<i8": "q", "<i4": "i", "<i2": "h", "|i1": "b",
            "<u8": "Q", "<u4": "I", "<u2": "H", "|u1": "B", "|b1": "?"}
_LITTLE = sys.byteorder == "little"


def _aslist(dtype: str, shape: Any, data: bytes) -> Any:
    """Nested lists (or a scalar for shape ()) of a packed array; non-finite as strings."""
    fmt = _FORMATS.get(dtype) if _LITTLE else None
    if fmt is None:
        import numpy

        a = numpy.frombuffer(data, dtype=numpy.dtype(dtype)).reshape(shape)
        if a.dtype.kind == "c":
            a = numpy.stack([a.real, a.imag], -1)
        return _nonfinite(a.tolist())
    shape = list(shape)
    if 0 in shape:
        return _empty(shape)
    flat = memoryview(data).cast(fmt)
    values = flat.tolist()
    out = values if len(shape) == 1 else (
        flat.cast("B").cast(fmt, shape).tolist() if shape else values[0])
    # a sum is finite only if every term is (an overflow just takes the exact check)
    if fmt in "fd" and not math.isfinite(sum(values)):
        out = _nonfinite(out)
    return out


def _empty(shape: list[int]) -> list:
    if not shape or shape[0] == 0:
        return []
    return [_empty(shape[1:]) for _ in range(shape[0])]


def _nonfinite(v: Any) -> Any:
    if type(v) is float:
        if v != v:
            return "NaN"
        if v in (math.inf, -math.inf):
            return "Infinity" if v > 0 else "-Infinity"
        return v
    if type(v) is list:
        return [_nonfinite(x) for x in v]
    if type(v) is dict:
        return {k: _nonfinite(x) for k, x in v.items()}
    return v


def _tojson(v: Any) -> Any:
    """Packed value -> JSON-ready value (non-finite floats as strings, keys as strings)."""
    t = type(v)
    if t is float:
        return v if math.isfinite(v) else _nonfinite(v)
    if t is str or t is int or t is bool or v is None:
        return v
    if t is dict:
        return {k if type(k) is str else str(k): _tojson(x) for k, x in v.items()}
    if t is tuple:
        tag = v[0]
        if tag == "a":
            return _aslist(v[1], v[2], v[3])
        if tag == "p":
            try:
                obj = pickle.loads(v[1])
                from console.recording import _pack as pack

                return _tojson(pack(obj))
            except Exception as e:  # noqa: BLE001 - record what could not be decoded
                return f"<undecodable: {type(e).__name__}: {e}>"
        if tag == "s":
            return _sample_json(v)
        return [_tojson(x) for x in v]
    if t is list:
        return [_tojson(x) for x in v]
    return v


def _tick_payloads(item: tuple) -> list[tuple[str, Any]]:
    """A ``Recorder.log_tick`` record -> (topic, packed payload) of each message, in the
    order and with the payloads of ``Recorder._log_tick_by_message``."""
    (_, _, data, shapes, raw_gripper, reanchor, governed_gripper, code, gripper, contacts,
     vibration, objects) = item
    packed = []
    end = 0
    for shape in shapes:
        start, end = end, end + 8 * math.prod(shape)
        packed.append(("a", "<f8", shape, data[start:end]))
    twist, governed, q, qd, eef, force, torque = packed
    out = [("/command/raw", {"twist": twist, "gripper": raw_gripper, "reanchor": reanchor}),
           ("/command/governed", {"twist": governed, "gripper": governed_gripper,
                                  "code": code}),
           ("/robot/joint_states", {"position": q, "velocity": qd, "gripper": gripper}),
           ("/robot/eef", {"pose": eef})]
    if objects is not None:
        out.append(("/tf", {"frames": {"tool": eef, **objects}}))
    out.append(("/robot/wrench", {"force": force, "torque": torque, "contacts": contacts}))
    if vibration is not None:
        out.append(("/feedback/vibration", {"vibration_hz": vibration}))
    return out


def _sample_json(v: tuple) -> dict:
    _, t_ns, source, kind, vals, events, valid, reason, g, motion = v
    values, shapes, dtypes = {}, {}, {}
    for k, (dt, shape, data) in vals.items():
        values[k] = _aslist(dt, shape, data)
        shapes[k] = list(shape)
        dtypes[k] = dt
    gesture = None if g is None else dict(zip(_GESTURE_FIELDS, _nonfinite(list(g)),
                                              strict=True))
    return {"t_ns": t_ns, "source": source, "kind": kind, "values": values, "shapes": shapes,
            "dtypes": dtypes, "events": list(events), "valid": valid, "reason": reason,
            "gesture": gesture, "motion": motion}


def _quat(r: list) -> list[float]:
    """Unit quaternion ``[w, x, y, z]`` of a 3×3 rotation (rows), Shepperd's method.

    ``w = ½√(1 + tr R)``, or the branch of the largest diagonal element; ``w ≥ 0``.
    """
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = r[0][:3], r[1][:3], r[2][:3]
    tr = r00 + r11 + r22
    if tr > 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        w, x, y, z = 0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s
    elif r00 >= r11 and r00 >= r22:
        s = 2.0 * math.sqrt(max(1.0 + r00 - r11 - r22, 1e-300))
        w, x, y, z = (r21 - r12) / s, 0.25 * s, (r10 + r01) / s, (r20 + r02) / s
    elif r11 >= r22:
        s = 2.0 * math.sqrt(max(1.0 + r11 - r22 - r00, 1e-300))
        w, x, y, z = (r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r21 + r12) / s
    else:
        s = 2.0 * math.sqrt(max(1.0 + r22 - r00 - r11, 1e-300))
        w, x, y, z = (r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s
    if w < 0:
        w, x, y, z = -w, -x, -y, -z
    n = math.sqrt(w * w + x * x + y * y + z * z)
    return [w / n, x / n, y / n, z / n] if n > 0 else [1.0, 0.0, 0.0, 0.0]


def _unpack(v: Any) -> Any:
    """Packed value -> plain Python values, arrays as nested float lists."""
    if type(v) is tuple and v and v[0] == "a":
        return _aslist(v[1], v[2], v[3])
    if type(v) is dict:
        return {k: _unpack(x) for k, x in v.items()}
    if type(v) is list:
        return [_unpack(x) for x in v]
    return v


def _pose_parts(p: Any) -> tuple[list, list]:
    """(position [x,y,z], quaternion [w,x,y,z]) from a 4×4 transform or a 7- / 3-vector."""
    if isinstance(p, list) and len(p) == 4 and all(isinstance(r, list) and len(r) == 4
                                                    for r in p):
        return [float(p[0][3]), float(p[1][3]), float(p[2][3])], _quat(p)
    if isinstance(p, list) and len(p) in (3, 7) and not any(isinstance(x, list) for x in p):
        return [float(x) for x in p[:3]], ([float(x) for x in p[3:]] if len(p) == 7
                                           else [1.0, 0.0, 0.0, 0.0])
    raise ValueError("a pose must be a 4x4 transform, [x,y,z,qw,qx,qy,qz] or [x,y,z]")


def _fox_vec(p: list) -> dict:
    return {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])}


def _fox_quat(q: list) -> dict:
    return {"x": float(q[1]), "y": float(q[2]), "z": float(q[3]), "w": float(q[0])}


def _stamp(t_ns: int) -> dict:
    t = max(int(t_ns), 0)
    return {"sec": t // 1_000_000_000, "nsec": t % 1_000_000_000}


def _pose_in_frame(t_ns: int, payload: Any) -> dict:
    if isinstance(payload.get("pose"), dict):  # already a foxglove.PoseInFrame
        return payload
    d = _unpack(payload)
    if "pose" in d:
        pos, quat = _pose_parts(d["pose"])
    else:
        pos = [float(x) for x in d["position"]]
        quat = [float(x) for x in d.get("orientation", [1.0, 0.0, 0.0, 0.0])]
    return {"timestamp": _stamp(t_ns), "frame_id": str(d.get("frame_id", "base")),
            "pose": {"position": _fox_vec(pos), "orientation": _fox_quat(quat)}}


def _frame_transforms(t_ns: int, payload: Any) -> dict:
    if isinstance(payload.get("transforms"), list):  # already a foxglove.FrameTransforms
        return payload
    d = _unpack(payload)
    parent = str(d.get("parent", "base"))
    frames = d.get("frames", {k: v for k, v in d.items() if k != "parent"})
    out = []
    for child, pose in frames.items():
        pos, quat = _pose_parts(pose)
        out.append({"timestamp": _stamp(t_ns), "parent_frame_id": parent,
                    "child_frame_id": str(child), "translation": _fox_vec(pos),
                    "rotation": _fox_quat(quat)})
    return {"transforms": out}


_ADAPTERS = {"/robot/eef": _pose_in_frame, "/tf": _frame_transforms}


_STDLIB_ENCODE = json.JSONEncoder(separators=(",", ":"), allow_nan=False,
                                  check_circular=False).encode


def encode_message(topic: str, t_ns: int, packed: Any) -> bytes:
    """The JSON bytes written for one packed message (used by the writer process).

    orjson encodes (≈20× faster at floats than the standard library, the same shortest
    round-trip digits); non-finite floats become strings first (orjson would write
    ``null``); what orjson refuses (integers beyond 64 bits, lone surrogates, very deep
    nesting) takes the standard library; a payload neither can encode is recorded as an
    ``_error`` message.
    """
    adapter = _ADAPTERS.get(topic)
    try:
        obj = _tojson(packed if adapter is None else adapter(t_ns, packed))
        try:
            return _orjson_dumps(obj)
        except TypeError:  # orjson.JSONEncodeError
            return _STDLIB_ENCODE(obj).encode()
    except Exception as e:  # noqa: BLE001 - a bad payload must not stop the recording
        return _orjson_dumps(
            {"_error": f"payload could not be encoded: {type(e).__name__}: {e}"[:300]})


def _finite_floats(values: tuple) -> bool:
    """Every value a finite float or None: then orjson may encode them as they are."""
    for x in values:
        if x is not None and (type(x) is not float or not math.isfinite(x)):
            return False
    return True


def tick_messages(item: tuple) -> list[tuple[str, bytes]]:
    """(topic, JSON bytes) of each message of a ``Recorder.log_tick`` record, in order.

    The usual record (1-D vectors, a 4×4 pose, finite floats, plain scalars) is encoded
    directly from one flat list of its floats; anything else goes through
    ``_tick_payloads`` and ``encode_message``, which define the content (a test holds the
    two to the same bytes).
    """
    (_, t_ns, data, shapes, raw_gripper, reanchor, governed_gripper, code, gripper,
     contacts, vibration, objects) = item
    f = memoryview(data).cast("d").tolist()
    if (shapes[4] == (4, 4) and len(shapes[0]) == len(shapes[1]) == len(shapes[2])
            == len(shapes[3]) == len(shapes[5]) == len(shapes[6]) == 1
            and type(reanchor) is bool and math.isfinite(sum(f))
            and _finite_floats((raw_gripper, governed_gripper, gripper, *(vibration or ())))):
        with contextlib.suppress(TypeError):  # orjson refused a string: the general path
            return _usual_tick_messages(t_ns, f, shapes, raw_gripper, reanchor,
                                        governed_gripper, code, gripper, contacts, vibration,
                                        objects)
    return [(topic, encode_message(topic, t_ns, packed))
            for topic, packed in _tick_payloads(item)]


def _usual_tick_messages(t_ns: int, f: list[float], shapes: tuple, raw_gripper: Any,
                         reanchor: bool, governed_gripper: Any, code: str, gripper: Any,
                         contacts: list[str], vibration: Any,
                         objects: Any) -> list[tuple[str, bytes]]:
    """``tick_messages`` of the usual record, encoded straight from its floats ``f``."""
    n0, n1, nq, nqd = shapes[0][0], shapes[1][0], shapes[2][0], shapes[3][0]
    a = n0 + n1
    b = a + nq
    c = b + nqd
    d = c + 16
    e = d + shapes[5][0]
    rows = [f[c:c + 4], f[c + 4:c + 8], f[c + 8:c + 12], f[c + 12:d]]
    stamp = _stamp(t_ns)
    enc = _orjson_dumps
    out = [
        ("/command/raw", enc({"twist": f[:n0], "gripper": raw_gripper,
                              "reanchor": reanchor})),
        ("/command/governed", enc({"twist": f[n0:a], "gripper": governed_gripper,
                                   "code": code})),
        ("/robot/joint_states", enc({"position": f[a:b], "velocity": f[b:c],
                                     "gripper": gripper})),
        ("/robot/eef", enc({"timestamp": stamp, "frame_id": "base", "pose": {
            "position": {"x": rows[0][3], "y": rows[1][3], "z": rows[2][3]},
            "orientation": _fox_quat(_quat(rows))}})),
    ]
    if objects is not None:
        out.append(("/tf", encode_message("/tf", t_ns, {"frames": {"tool": rows, **objects}})))
    out.append(("/robot/wrench", enc({"force": f[d:e], "torque": f[e:e + shapes[6][0]],
                                      "contacts": contacts})))
    if vibration is not None:
        out.append(("/feedback/vibration", enc({"vibration_hz": vibration})))
    return out


def _sample_messages(topic: str, t_ns: int, packed: tuple) -> Iterator[tuple[str, int, bytes]]:
    """A ``Recorder.log_sample`` record -> the input message, then the gesture reading's
    and the truth's, with the payloads ``log`` would write for them."""
    yield topic, t_ns, encode_message(topic, t_ns, packed)
    gesture = packed[8]
    if gesture is not None:
        yield "/gesture", t_ns, encode_message("/gesture", t_ns,
                                               dict(zip(_GESTURE_FIELDS, gesture, strict=True)))
    truth = packed[4].get("truth")
    if truth is not None:
        sample_ns = packed[1]
        yield "/operator/truth", sample_ns, encode_message(
            "/operator/truth", sample_ns, {"position": ("a", *truth)})


class TickStream:
    """The writer's side of a recorder's batches: the tick arrays' shapes and the contact
    names last sent, and the messages of each batch in the order they were logged."""

    def __init__(self) -> None:
        self.shapes: tuple = ()
        self.nbytes = 0  # of one tick's arrays
        self.names: list[str] = []
        self.code = ""

    def messages(self, records: list, ticks: list,
                 floats: bytes | memoryview) -> Iterator[tuple[str, int, bytes]]:
        """(topic, log time, JSON bytes) of one batch's messages. A record sits before
        the tick at its place (``len(ticks)`` when logged); a tick's /tf objects follow it."""
        ri, nr = 0, len(records)
        at = 0
        for j in range(0, len(ticks), _TICK_FIELDS):
            while ri < nr and records[ri][0] <= j and records[ri][1] != _EXTRAS:
                yield from self._record(records[ri])
                ri += 1
            objects = None
            if ri < nr and records[ri][0] == j and records[ri][1] == _EXTRAS:
                objects = records[ri][2]
                ri += 1
            t_ns, raw_gripper, reanchor, governed_gripper, gripper, vibration = (
                ticks[j:j + _TICK_FIELDS])
            if type(vibration) is tuple:
                vibration = list(vibration)  # (a tuple in a payload is a tag)
            data = bytes(floats[at:at + self.nbytes])
            at += self.nbytes
            t_ns = t_ns if type(t_ns) is int else int(t_ns)
            for topic, msg in tick_messages((
                    "T", t_ns, data, self.shapes, raw_gripper, reanchor, governed_gripper,
                    self.code, gripper, self.names, vibration, objects)):
                yield topic, t_ns, msg
        for r in records[ri:]:
            yield from self._record(r)

    def _record(self, r: tuple) -> Iterator[tuple[str, int, bytes]]:
        kind = r[1]
        if kind == _SHAPES:
            self.shapes = r[2]
            self.nbytes = 8 * sum(map(math.prod, self.shapes))
        elif kind == _CONTACTS:
            self.names = r[2]
        elif kind == _CODE:
            self.code = r[2]
        elif kind == _INPUT:  # Recorder.log_sample
            yield from _sample_messages(*r[2:])
        else:  # Recorder.log
            _, topic, t_ns, packed = r
            yield topic, t_ns, encode_message(topic, t_ns, packed)


POLL_S = 0.01
"""The writer process looks for new batches this often (s); it adds to ``BATCH_S``."""


class _FrameReader:
    """Length-prefixed frames from a pipe fd, with a timeout (for time-bounded chunks).

    It reads what has arrived every ``POLL_S`` instead of waiting in ``select``: with a
    reader waiting, each write of the console's tick would have to wake this process (an
    interrupt to the other core, ≈40 µs of the tick in a VM); with it asleep, none does.
    """

    def __init__(self, fd: int) -> None:
        os.set_blocking(fd, False)
        self.fd = fd
        self.buf = b""
        self.pos = 0
        self.eof = False

    def next(self, timeout: float) -> tuple[Any, memoryview] | None:
        """The next frame's (value, float64 data); None on timeout (s) or at the end of
        input."""
        deadline = time.monotonic() + timeout
        head = _FRAME.size
        while True:
            buf, pos = self.buf, self.pos
            if len(buf) - pos >= head:
                n, m = _FRAME.unpack_from(buf, pos)
                end = pos + head + n
                if len(buf) - end >= m:
                    self.pos = end + m
                    return marshal.loads(buf[pos + head:end]), memoryview(buf)[end:end + m]
            if self.eof:
                return None
            try:
                chunk = os.read(self.fd, 1 << 20)
            except BlockingIOError:
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                time.sleep(min(POLL_S, left))
                continue
            if not chunk:
                self.eof = True
            self.buf = buf[pos:] + chunk
            self.pos = 0


def _writer_main() -> int:  # pragma: no cover - runs in the writer process (tested e2e)
    """The writer process: frames on stdin -> MCAP file; JSON status lines on stdout."""
    from mcap.writer import CompressionType, Writer

    # The tick has deadlines, this process has a queue: at nice 10 it runs on the CPU time
    # the engine leaves, and waking it (a batch every 50 ms) no longer preempts the tick
    # on a busy machine (bench/recording.py measured ≈1.7 ms -> ≈0.35 ms per hand-over).
    with contextlib.suppress(OSError, AttributeError):
        os.nice(10)
    # ... and off the core a real-time loop claims (console.engine.loop_core, which names it
    # in TELEOP_RT_CORE before a real-time session starts this process; else the last):
    # allowed there, the kernel's fair server would run this process on the loop's core
    # for milliseconds at a time, ahead of the SCHED_FIFO tick
    with contextlib.suppress(OSError, AttributeError, ValueError):
        cores = sorted(os.sched_getaffinity(0))
        loop = int(os.environ.get("TELEOP_RT_CORE") or cores[-1])
        if len(cores) >= 2:
            os.sched_setaffinity(0, [c for c in cores if c != loop])
    for sig in ("SIGINT", "SIGHUP", "SIGXFSZ"):
        if hasattr(signal, sig):
            signal.signal(getattr(signal, sig), signal.SIG_IGN)
    out = sys.stdout.buffer
    frames = _FrameReader(sys.stdin.buffer.fileno())

    def status(**kw: Any) -> None:
        try:
            out.write((json.dumps(kw) + "\n").encode())
            out.flush()
        except OSError:
            pass

    setup = frames.next(60.0)
    setup = setup and setup[0]
    if not setup or setup[0] != "S":
        status(error="recording writer: no set-up received")
        return 2
    cfg = setup[1]
    path, chunk_s = cfg["path"], cfg["chunk_seconds"]
    written = pending = 0
    stream = None
    try:
        stream = open(path, "wb")  # noqa: SIM115 - closed below, also on error
        w = Writer(stream, chunk_size=1 << 20, compression=CompressionType.ZSTD,
                   enable_data_crcs=True)
        w.start(profile="", library=f"{FORMAT} mcap-python")
        w.add_metadata(SESSION_RECORD, cfg["session"])
        w.add_metadata(CHANNELS_RECORD, _with_crc(
            {t: json.dumps(v) for t, v in cfg["channels"].items()}))
        for name, (media, data) in cfg["attachments"].items():
            w.add_attachment(0, 0, name, media, data)
        schema_ids: dict[str, int] = {}
        chan: dict[str, int] = {}
        for topic, (sname, schema) in CHANNELS.items():
            if sname not in schema_ids:
                schema_ids[sname] = w.register_schema(
                    sname, "jsonschema", json.dumps(schema).encode())
            chan[topic] = w.register_channel(topic, "json", schema_ids[sname])
        stream.flush()
        status(bytes=stream.tell(), written=0)
        last = time.monotonic()
        end = None
        ticks = TickStream()
        while True:
            frame = frames.next(chunk_s - (time.monotonic() - last))
            item = None if frame is None else frame[0]
            if type(item[0] if item else None) is list:  # a batch: (records, tick scalars)
                for topic, t_ns, data in ticks.messages(*item, frame[1]):
                    w.add_message(chan[topic], t_ns, data, t_ns)
                    pending += 1
            elif item is not None and item[0] == "E":
                end = item
            now = time.monotonic()
            if end is not None or frames.eof or now - last >= chunk_s:
                if pending:
                    w.flush()
                    written += pending
                    pending = 0
                    status(bytes=stream.tell(), written=written)
                last = now
            if end is not None or (frames.eof and item is None):
                break
        if end is None:
            complete, reason, dropped = False, ("the console process ended without closing "
                                                "the recording (killed or crashed)"), 0
        else:
            _, complete, reason, dropped = end
        w.add_metadata(END_RECORD, _with_crc({
            "complete": "true" if complete else "false", "reason": reason,
            "messages": str(written), "dropped": str(dropped)}))
        w.finish()
        stream.close()
        status(bytes=os.path.getsize(path), written=written, done=True)
        return 0
    except OSError as e:
        what = e.strerror or str(e)
        if stream is not None:
            with contextlib.suppress(OSError):
                stream.close()
        try:  # a chunk may have reached the disk before its index failed: count what is there
            written = sum(open_reader(path).counts.values())
        except Exception:  # noqa: BLE001
            pass
        status(error=f"recording stopped: cannot write {path}: {what} (errno {e.errno}); "
                     f"the file is readable up to the failure and marked incomplete",
               written=written)
        return 1


# ---------------------------------------------------------------------------------------
# Tolerant reader
# ---------------------------------------------------------------------------------------

MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
_OP_CHUNK, _OP_ATTACHMENT, _OP_METADATA, _OP_DATA_END = 0x06, 0x09, 0x0C, 0x0F
_KNOWN_OPS = frozenset(range(0x01, 0x10))
_U64 = struct.Struct("<Q")
_MAX_UNCOMPRESSED = 1 << 30
_KEEP_UNCOMPRESSED = 64 << 20


@dataclass
class Message:
    """One decoded message: topic, log time (ns) and the JSON payload."""

    topic: str
    log_time_ns: int
    payload: dict


@dataclass
class Recording:
    """What could be read from one recording.

    Attributes:
        path: the file (or ``"<bytes>"``). size: bytes.
        session: the ``teleop.session`` record ({} when unreadable).
        end: the ``teleop.end`` record ({} when the file was not closed).
        metadata: every metadata record by name.
        attachments: name -> (media type, bytes), CRC-checked.
        channels: channel id -> (topic, schema name).
        counts: messages per topic in readable chunks.
        t_start_ns, t_end_ns: log-time range of readable messages (0 when none).
        damage: one line per problem (empty for a clean, complete file).
        closed: the file has its footer (it was finished).
        complete: closed, the writer said complete, and nothing is damaged.
        is_mcap: False when the leading magic is missing and no record could be read.
    """

    path: str
    size: int = 0
    session: dict[str, str] = field(default_factory=dict)
    end: dict[str, str] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: dict[str, tuple[str, bytes]] = field(default_factory=dict)
    channels: dict[int, tuple[str, str]] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)
    t_start_ns: int = 0
    t_end_ns: int = 0
    damage: list[str] = field(default_factory=list)
    closed: bool = False
    complete: bool = False
    is_mcap: bool = True
    _data: bytes = field(default=b"", repr=False)
    _chunks: list[tuple[int, int, bytes | None]] = field(default_factory=list, repr=False)
    """(start, end, uncompressed or None) of every readable chunk record's body in
    ``_data``: uncompressed chunks are kept up to ``_KEEP_UNCOMPRESSED`` bytes in all."""

    @property
    def duration_s(self) -> float:
        """Span of the readable messages (s)."""
        return (self.t_end_ns - self.t_start_ns) / 1e9 if self.t_end_ns else 0.0

    def messages(self, topics: Any = None) -> Iterator[Message]:
        """Decoded messages of the readable chunks, in file order (optionally by topic)."""
        want = None if topics is None else set(topics)
        ids = {cid: t for cid, (t, _) in self.channels.items() if want is None or t in want}
        for raw in self._chunk_bodies():
            for cid, log_time, data in _chunk_messages(raw):
                topic = ids.get(cid)
                if topic is None:
                    continue
                try:
                    payload = json.loads(data)
                except ValueError:
                    continue
                if isinstance(payload, dict):
                    yield Message(topic, log_time, payload)

    def log_times(self, topic: str) -> list[int]:
        """Log times (ns) of one topic's messages in the readable chunks, in file order,
        without decoding them (e.g. ``/command/raw``: one per engine tick)."""
        ids = {cid for cid, (t, _) in self.channels.items() if t == topic}
        return [t for raw in self._chunk_bodies() for cid, t, _ in _chunk_messages(raw)
                if cid in ids]

    def _chunk_bodies(self) -> Iterator[bytes]:
        """The uncompressed records of each readable chunk, in file order."""
        for start, end, kept in self._chunks:
            raw = kept
            if raw is None:  # decompressed again on demand (large files)
                try:
                    _, raw = _parse_chunk(self._data[start:end])
                except Exception:  # noqa: BLE001 - checked at open; the bytes are ours
                    continue
            yield raw

    def samples(self, role: str | None = None) -> list[tuple[int, Sample]]:
        """Recorded input samples as (engine tick time ns, ``Sample``), in file order.

        The tick at which the engine received a sample is the log time of the next
        ``/command/raw`` message (the engine logs inputs first, then the tick's commands);
        without one (end of file) the sample's own log time is used.
        """
        out: list[tuple[int, Sample]] = []
        pending: list[tuple[int, Sample]] = []
        for m in self.messages(_INPUT_SET | {"/command/raw"}):
            if m.topic == "/command/raw":
                out.extend((max(m.log_time_ns, lt), s) for lt, s in pending)
                pending = []
                continue
            try:
                s = sample_from_json(m.payload)
            except (KeyError, TypeError, ValueError):
                continue
            if role is None or s.source == role:
                pending.append((m.log_time_ns, s))
        out.extend(pending)
        return out

    def results(self) -> list[dict]:
        """The ``/trial/result`` payloads in order."""
        return [m.payload for m in self.messages(["/trial/result"])]

    def summary(self) -> dict:
        """JSON-ready overview: status, damage, counts, time span, metadata keys."""
        return {
            "path": self.path, "size": self.size, "is_mcap": self.is_mcap,
            "closed": self.closed, "complete": self.complete, "damage": list(self.damage),
            "messages": dict(self.counts), "duration_s": round(self.duration_s, 6),
            "session": {k: v for k, v in self.session.items()
                        if k not in ("profile", "profile_text", "effective_profile")},
            "attachments": sorted(self.attachments),
        }


def _chunk_messages(raw: bytes) -> Iterator[tuple[int, int, bytes]]:
    """(channel id, log time, data) of the messages in an uncompressed chunk."""
    pos, n = 0, len(raw)
    while pos + 9 <= n:
        op = raw[pos]
        (length,) = _U64.unpack_from(raw, pos + 1)
        body = pos + 9
        if body + length > n:
            return
        if op == _OP_MESSAGE and length >= 22:
            cid = raw[body] | (raw[body + 1] << 8)
            (log_time,) = _U64.unpack_from(raw, body + 6)
            yield cid, log_time, raw[body + 22: body + length]
        pos = body + length


def _chunk_records(raw: bytes) -> Iterator[tuple[int, bytes]]:
    pos, n = 0, len(raw)
    while pos + 9 <= n:
        op = raw[pos]
        (length,) = _U64.unpack_from(raw, pos + 1)
        if pos + 9 + length > n:
            return
        yield op, raw[pos + 9: pos + 9 + length]
        pos += 9 + length


def _stream(body: bytes) -> Any:
    from mcap.data_stream import ReadDataStream

    return ReadDataStream(BytesIO(body))


def _decompress(chunk: Any) -> bytes:
    if chunk.uncompressed_size > _MAX_UNCOMPRESSED:
        raise ValueError(f"implausible uncompressed size {chunk.uncompressed_size}")
    if chunk.compression == "zstd":
        import zstandard

        raw = zstandard.ZstdDecompressor().decompress(
            chunk.data, max_output_size=chunk.uncompressed_size)
    elif chunk.compression == "lz4":
        import lz4.frame

        raw = lz4.frame.decompress(chunk.data)
    elif chunk.compression == "":
        raw = chunk.data
    else:
        raise ValueError(f"unknown compression {chunk.compression[:20]!r}")
    if len(raw) != chunk.uncompressed_size:
        raise ValueError("uncompressed size mismatch")
    if chunk.uncompressed_crc == 0:
        raise ValueError("chunk has no CRC")
    if zlib.crc32(raw) != chunk.uncompressed_crc:
        raise ValueError("CRC mismatch")
    return raw


def _parse_chunk(body: bytes) -> tuple[Any, bytes]:
    from mcap.records import Chunk

    chunk = Chunk.read(_stream(body))
    return chunk, _decompress(chunk)


def open_reader(source: str | os.PathLike | bytes) -> Recording:
    """Read a recording, tolerating truncation and corruption (never raises on damage).

    Args:
        source: a path or the file's bytes.

    Returns:
        A ``Recording`` whose ``damage`` lists every problem found.

    Raises:
        RecordingError: the file cannot be opened at all (missing, unreadable).
    """
    if isinstance(source, (bytes, bytearray, memoryview)):
        data, name = bytes(source), "<bytes>"
    else:
        name = str(source)
        try:
            data = Path(source).read_bytes()
        except OSError as e:
            raise RecordingError(f"cannot read recording {name}: {e.strerror}") from e
    rec = Recording(path=name, size=len(data), _data=data)
    _scan(rec, data)
    return rec


def _scan(rec: Recording, data: bytes) -> None:  # noqa: C901 - one linear walk
    from mcap.records import Attachment, Channel, Footer, Metadata

    n = len(data)
    dmg = rec.damage
    if n < len(MAGIC) or data[:8] != MAGIC:
        if n == 0:
            dmg.append("empty file: not an MCAP recording")
            rec.is_mcap = False
            return
        dmg.append("bytes 0-7: leading MCAP magic damaged or missing")
    chunk_channels: dict[int, tuple[str, int]] = {}
    schemas: dict[int, str] = {}
    counts: dict[int, int] = {}
    t0 = t1 = 0
    pos = 8
    footer_at = -1
    summary_start = -1
    any_record = False
    kept_bytes = 0

    def resync(start: int) -> int:
        """Next offset > start where a checked chunk / teleop metadata / footer begins."""
        q = start
        while True:
            best = -1
            for op in (_OP_CHUNK, _OP_METADATA, _OP_DATA_END, _OP_ATTACHMENT):
                j = data.find(bytes([op]), q + 1)
                if j != -1 and (best == -1 or j < best):
                    best = j
            if best == -1 or best + 9 > n:
                return -1
            if _valid_record_at(data, best):
                return best
            q = best

    while pos < n:
        if footer_at >= 0:
            break
        if pos + 9 > n:
            dmg.append(f"byte {pos}: file ends inside a record header (truncated)")
            break
        op = data[pos]
        (length,) = _U64.unpack_from(data, pos + 1)
        end = pos + 9 + length
        if op not in _KNOWN_OPS or end > n:
            nxt = resync(pos)
            if nxt == -1:
                if op in _KNOWN_OPS and end > n:
                    kind = {_OP_CHUNK: "a chunk", _OP_METADATA: "a metadata record",
                            _OP_ATTACHMENT: "an attachment"}.get(op, "a record")
                    dmg.append(f"byte {pos}: file ends inside {kind} "
                               f"({n - pos} of {9 + length} bytes present): truncated")
                else:
                    dmg.append(f"bytes {pos}-{n - 1}: unreadable ({n - pos} bytes skipped)")
                break
            dmg.append(f"bytes {pos}-{nxt - 1}: unreadable ({nxt - pos} bytes skipped)")
            pos = nxt
            continue
        body = data[pos + 9:end]
        try:
            if op == _OP_HEADER:
                any_record = True
            elif op == _OP_CHUNK:
                chunk, raw = _parse_chunk(body)
                any_record = True
                for rop, rbody in _chunk_records(raw):
                    if rop == _OP_SCHEMA:
                        st = _stream(rbody)
                        sid = st.read2()
                        schemas[sid] = st.read_prefixed_string()
                    elif rop == _OP_CHANNEL:
                        ch = Channel.read(_stream(rbody))
                        chunk_channels[ch.id] = (ch.topic, ch.schema_id)
                for cid, lt, _ in _chunk_messages(raw):
                    counts[cid] = counts.get(cid, 0) + 1
                    t0 = lt if not t0 or lt < t0 else t0
                    t1 = max(t1, lt)
                keep = kept_bytes + len(raw) <= _KEEP_UNCOMPRESSED
                kept_bytes += len(raw) if keep else 0
                rec._chunks.append((pos + 9, end, raw if keep else None))
            elif op == _OP_METADATA:
                md = Metadata.read(_stream(body))
                any_record = True
                if md.name.startswith("teleop.") and not _check_crc(md.metadata):
                    dmg.append(f"byte {pos}: metadata record {md.name!r} failed its "
                               "checksum (ignored)")
                else:
                    rec.metadata[md.name] = dict(md.metadata)
            elif op == _OP_ATTACHMENT:
                att = Attachment.read(_stream(body))
                any_record = True
                (crc,) = struct.unpack_from("<I", body, len(body) - 4)
                if zlib.crc32(body[:-4]) != crc:
                    dmg.append(f"byte {pos}: attachment {att.name[:60]!r} failed its CRC "
                               "(ignored)")
                else:
                    rec.attachments[att.name] = (att.media_type, att.data)
            elif op == _OP_DATA_END:
                if length >= 4:
                    (dcrc,) = struct.unpack_from("<I", body)
                    if dcrc and zlib.crc32(data[:pos]) != dcrc:
                        dmg.append("data section CRC mismatch: some byte before "
                                   f"byte {pos} was altered")
                summary_start = end
            elif op == _OP_FOOTER:
                footer = Footer.read(_stream(body))
                footer_at = pos
                if footer.summary_crc:
                    s0 = footer.summary_start or pos
                    crc = zlib.crc32(data[s0:pos + 9 + 16]) if 0 < s0 <= pos else -1
                    if crc != footer.summary_crc:
                        dmg.append("summary section or footer failed its CRC "
                                   "(the messages are unaffected)")
                if data[end:end + 8] != MAGIC:
                    dmg.append(f"byte {end}: trailing MCAP magic damaged or missing")
        except Exception as e:  # noqa: BLE001 - every parse failure is reported, none raised
            what = {_OP_CHUNK: "chunk", _OP_METADATA: "metadata record",
                    _OP_ATTACHMENT: "attachment", _OP_FOOTER: "footer",
                    _OP_HEADER: "header"}.get(op, f"record (opcode 0x{op:02x})")
            extra = ""
            if op == _OP_CHUNK and len(body) >= 16:
                a, b = struct.unpack_from("<QQ", body)
                extra = f"; its messages (log time {a / 1e9:.3f}-{b / 1e9:.3f} s) are lost"
            dmg.append(f"bytes {pos}-{end - 1}: {what} unreadable ({type(e).__name__}: "
                       f"{str(e)[:80]}){extra}")
        pos = end
    del summary_start
    if not any_record and data[:8] != MAGIC:
        rec.is_mcap = False
    # Channel table: from the chunks; else the teleop.channels record; else our order.
    table = rec.metadata.get(CHANNELS_RECORD)
    if chunk_channels:
        for cid, (topic, sid) in chunk_channels.items():
            rec.channels[cid] = (topic, schemas.get(sid, CHANNELS.get(topic, ("?",))[0]))
    elif table:
        for topic, v in table.items():
            if topic == CRC_KEY:
                continue
            with contextlib.suppress(ValueError, TypeError, IndexError):
                cid, sname = json.loads(v)
                rec.channels[int(cid)] = (topic, str(sname))
        if rec.channels:
            dmg.append("channel records lost; topics taken from the teleop.channels record")
    elif counts:
        rec.channels = {i: (t, CHANNELS[t][0]) for t, i in _TOPIC_IDS.items()}
        dmg.append("channel records lost; topics assumed from this console's channel order")
    rec.counts = {rec.channels[c][0]: k for c, k in sorted(counts.items()) if c in rec.channels}
    unknown = sum(k for c, k in counts.items() if c not in rec.channels)
    if unknown:
        dmg.append(f"{unknown} messages on unknown channels (ignored)")
    rec.t_start_ns, rec.t_end_ns = t0, t1
    rec.session = rec.metadata.get(SESSION_RECORD, {})
    rec.end = rec.metadata.get(END_RECORD, {})
    if rec.is_mcap and not rec.session:
        dmg.append("no readable teleop.session metadata (profile, seed, versions unknown)")
    rec.closed = footer_at >= 0
    if rec.is_mcap and not rec.closed:
        dmg.append("no footer: the recording was not closed (killed, disk full, or still "
                   "being written); everything before the damage is reported")
    elif rec.closed and not rec.end:
        dmg.append("no teleop.end record: completeness unknown")
    elif rec.end.get("complete") == "false":
        dmg.append(f"incomplete session: {rec.end.get('reason', '?')}")
    rec.complete = rec.closed and rec.end.get("complete") == "true" and not rec.damage


def _valid_record_at(data: bytes, pos: int) -> bool:
    """A strong check that a record starts at ``pos`` (used to resynchronise)."""
    n = len(data)
    op = data[pos]
    (length,) = _U64.unpack_from(data, pos + 1)
    if pos + 9 + length > n:
        return False
    body = data[pos + 9:pos + 9 + length]
    try:
        if op == _OP_CHUNK:
            _parse_chunk(body)
            return True
        if op == _OP_METADATA:
            from mcap.records import Metadata

            md = Metadata.read(_stream(body))
            return md.name.startswith("teleop.") and _check_crc(md.metadata)
        if op == _OP_ATTACHMENT:
            (crc,) = struct.unpack_from("<I", body, len(body) - 4)
            return zlib.crc32(body[:-4]) == crc
        if op == _OP_DATA_END:
            return length == 4 and pos + 13 + 9 <= n and data[pos + 13] in _KNOWN_OPS
    except Exception:  # noqa: BLE001
        return False
    return False


def _floats(v: Any) -> Any:
    if isinstance(v, list):
        return [_floats(x) for x in v]
    if isinstance(v, str):
        return float(v)  # "NaN", "Infinity", "-Infinity"
    return v


def _event(e: str) -> ModeEvent:
    try:
        return ModeEvent(e)
    except ValueError:
        return ModeEvent[e]


def sample_from_json(p: Mapping[str, Any]) -> Sample:
    """Rebuild the ``console.Sample`` recorded on an ``/input/*`` topic (bit-exact arrays)."""
    values = {}
    shapes = p.get("shapes", {})
    dtypes = p.get("dtypes", {})
    for k, v in p["values"].items():
        dt = np.dtype(dtypes.get(k, "<f8"))
        if dt.kind in "fc":
            a = np.array(_floats(v), dtype=np.float64).astype(dt)
        else:
            a = np.array(v, dtype=dt)
        if k in shapes:
            a = a.reshape(shapes[k])
        a.setflags(write=False)
        values[k] = a
    g = p.get("gesture")
    gesture = None if g is None else GestureReading(
        int(g["label"]), str(g["name"]), float(g["log_likelihood"]), float(g["p0"]),
        int(g["debounce"]), int(g["debounce_frames"]))
    return Sample(t_ns=int(p["t_ns"]), source=str(p["source"]), kind=str(p["kind"]),
                  values=values, events=tuple(_event(e) for e in p.get("events", ())),
                  valid=bool(p.get("valid", True)), reason=str(p.get("reason", "")),
                  gesture=gesture, motion=bool(p.get("motion", True)))


if _WRITER_PROCESS and "--writer" in sys.argv:
    sys.exit(_writer_main())
