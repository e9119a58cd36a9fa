"""The recording writer process (``python -m console.recording.writer``, DESIGN.md §13).

It reads the recorder's frames (``console.framing``) on stdin, splits each batch back into
the channels' messages in the order they were logged (``TickStream``), builds the JSON
(orjson: ≈25 ns per float against ≈450 ns for the standard library) and the Foxglove
messages (``foxglove.PoseInFrame`` on ``/robot/eef``, ``foxglove.FrameTransforms`` on
``/tf``), and writes the MCAP file (zstd chunks, CRCs) to the fd the recorder created;
status lines (JSON: bytes, messages written, an error) go to stdout.

- It runs at nice 10 (it has a queue, the tick has deadlines) and off the core a
  real-time loop claims; it reads its pipe every ``console.framing.POLL_S`` instead of
  waiting on it, so the tick's writes wake nobody.
- It closes a chunk every ``chunk_seconds`` (0.5 s) as well as at 1 MiB, so a ``kill -9``
  of both processes loses at most ≈0.5 s; if only the console process dies, it sees
  end-of-input, records ``teleop.end`` with ``complete = false`` and writes a footer.
- It imports neither NumPy nor the console's other modules (start-up ≈0.1 s): arrays are
  rebuilt from their bytes with memoryview casts. Non-finite floats are written as the
  strings ``"NaN"``, ``"Infinity"``, ``"-Infinity"`` (the protobuf JSON convention).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import sys
import time
from collections.abc import Iterator, Sequence
from typing import Any

from orjson import dumps as _orjson_dumps

from console.framing import FrameReader
from console.recording.schema import (
    _CODE,
    _CONTACTS,
    _EXTRAS,
    _GESTURE_FIELDS,
    _INPUT,
    _SHAPES,
    _TICK_FIELDS,
    CHANNELS,
    CHANNELS_RECORD,
    END_RECORD,
    FORMAT,
    SESSION_RECORD,
    _with_crc,
)

_FORMATS: dict[str, Any] = {"<f8": "d", "<f4": "f", "<i8": "q", "<i4": "i", "<i2": "h", "|i1": "b",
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
     vibration, extras) = item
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
    if extras is not None:
        out.append(("/tf", _tf_payload(eef, extras)))
    out.append(("/robot/wrench", {"force": force, "torque": torque, "contacts": contacts}))
    if extras is not None:
        out.append(("/scene/force", {"force": force, "eef": eef, "code": code}))
        out.append(("/robot/force", {"force": force}))
    if vibration is not None:
        out.append(("/feedback/vibration", {"vibration_hz": vibration}))
    return out


def _tf_payload(eef: Any, extras: tuple) -> dict:
    """A tick's ``/tf`` payload: the tool and the objects, the links, the operator frames."""
    objects, links, operator = extras
    out: dict = {"frames": {"tool": eef, **objects}}
    if links:
        out["links"] = links
    if operator:
        out["operator"] = operator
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


def _relative(a: list, b: list) -> list:
    """``a⁻¹ b`` of two rigid (4, 4) transforms given as nested lists."""
    ra = [r[:3] for r in a[:3]]
    pa = [a[0][3], a[1][3], a[2][3]]
    d = [b[0][3] - pa[0], b[1][3] - pa[1], b[2][3] - pa[2]]
    out = []
    for i in range(3):  # row i of Rᵀ: column i of R
        col = (ra[0][i], ra[1][i], ra[2][i])
        out.append([col[0] * b[0][j] + col[1] * b[1][j] + col[2] * b[2][j] for j in range(3)]
                   + [col[0] * d[0] + col[1] * d[1] + col[2] * d[2]])
    out.append([0.0, 0.0, 0.0, 1.0])
    return out


def _transform(stamp: dict, parent: str, child: str, pose: Any) -> dict:
    pos, quat = _pose_parts(pose)
    return {"timestamp": stamp, "parent_frame_id": parent, "child_frame_id": child,
            "translation": _fox_vec(pos), "rotation": _fox_quat(quat)}


def _frame_transforms(t_ns: int, payload: Any) -> dict:
    """``/tf``: the arm's links (each relative to its parent; poses given in B), the
    frames not among them (parent ``base``: the tool, the objects), and the operator's
    frames with their parents."""
    if isinstance(payload.get("transforms"), list):  # already a foxglove.FrameTransforms
        return payload
    d = _unpack(payload)
    parent = str(d.get("parent", "base"))
    frames = d.get("frames", {k: v for k, v in d.items()
                              if k not in ("parent", "links", "operator")})
    links = d.get("links") or {}
    stamp = _stamp(t_ns)
    out = []
    in_base: dict[str, Any] = {}  # each link's pose in B
    for name, (link_parent, pose) in links.items():
        ref = in_base.get(link_parent)
        out.append(_transform(stamp, str(link_parent), str(name),
                              pose if ref is None else _relative(ref, pose)))
        in_base[name] = pose
    for child, pose in frames.items():
        if child not in in_base:
            out.append(_transform(stamp, parent, str(child), pose))
    for child, (frame_parent, pose) in (d.get("operator") or {}).items():
        out.append(_transform(stamp, str(frame_parent), str(child), pose))
    return {"transforms": out}


FORCE_ARROW_M_PER_N = 0.005
"""The ``/scene/force`` arrow's length per newton (70 N: 0.35 m)."""
FORCE_ARROW_MIN_N = 0.5
"""Below this the arrow is not drawn (the entity stays, empty)."""
_FORCE_COLORS = {"FORCE_GATED": (1.0, 0.55, 0.0), "FORCE_STOP": (0.9, 0.1, 0.1)}
_FORCE_OK = (0.2, 0.8, 0.2)


def _force_color(n: float, code: str) -> tuple[float, float, float]:
    """Red at the stop, orange at the gate, else green: by the governor's code, or by |F|
    (N) against the session's ``FORCE_LIMITS`` when it shows a code more severe (ESTOP)."""
    gate, stop = FORCE_LIMITS
    if code == "FORCE_STOP" or (stop is not None and n >= stop):
        return _FORCE_COLORS["FORCE_STOP"]
    if code == "FORCE_GATED" or (gate is not None and n >= gate):
        return _FORCE_COLORS["FORCE_GATED"]
    return _FORCE_OK


def _force_arrow(t_ns: int, payload: Any) -> dict:
    """``/scene/force``: the contact force as an arrow from the TCP (entity ``force`` in
    ``base``), coloured by gate and stop (``_force_color``)."""
    d = _unpack(payload)
    fx, fy, fz = (float(v) for v in d["force"])
    eef = d["eef"]
    n = math.sqrt(fx * fx + fy * fy + fz * fz)
    arrows = []
    if n >= FORCE_ARROW_MIN_N and math.isfinite(n):
        ux, uy, uz = fx / n, fy / n, fz / n
        w, x, y, z = 1.0 + ux, 0.0, -uz, uy  # the rotation taking +x onto the force
        if w < 1e-9:
            w, x, y, z = 0.0, 0.0, 0.0, 1.0
        q = math.sqrt(w * w + x * x + y * y + z * z)
        r, g, b = _force_color(n, str(d.get("code", "")))
        length = n * FORCE_ARROW_M_PER_N
        arrows.append({
            "pose": {"position": {"x": float(eef[0][3]), "y": float(eef[1][3]),
                                  "z": float(eef[2][3])},
                     "orientation": {"x": x / q, "y": y / q, "z": z / q, "w": w / q}},
            "shaft_length": 0.8 * length, "shaft_diameter": 0.008,
            "head_length": 0.2 * length, "head_diameter": 0.02,
            "color": {"r": r, "g": g, "b": b, "a": 1.0}})
    stamp = _stamp(t_ns)
    return {"deletions": [], "entities": [{
        "timestamp": stamp, "frame_id": "base", "id": "force", "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": False, "metadata": [{"key": "force_n", "value": f"{n:.1f}"}],
        "arrows": arrows, "cubes": [], "spheres": [], "cylinders": [], "lines": [],
        "triangles": [], "texts": [], "models": []}]}


FORCE_LIMITS: list = [None, None]
"""The session's gate (``safety.f_threshold_n``) and stop (``safety.f_max_n``), N, read from
its ``effective_profile`` metadata when the writer starts (None: unknown)."""


def _force_level(t_ns: int, payload: Any) -> dict:
    """``/robot/force``: |F|, the largest axis, the gate and the stop (N)."""
    fx, fy, fz = (float(v) for v in _unpack(payload)["force"])
    return {"norm": math.sqrt(fx * fx + fy * fy + fz * fz),
            "max_axis": max(abs(fx), abs(fy), abs(fz)),
            "gate_n": FORCE_LIMITS[0], "stop_n": FORCE_LIMITS[1]}


def set_force_limits(session: dict) -> None:
    """``FORCE_LIMITS`` from a ``teleop.session`` record (its ``effective_profile``)."""
    try:
        safety = json.loads(session.get("effective_profile", "{}")).get("safety", {})
        FORCE_LIMITS[:] = [float(safety["f_threshold_n"]), float(safety["f_max_n"])]
    except (ValueError, KeyError, TypeError, AttributeError):
        FORCE_LIMITS[:] = [None, None]


def _scene_update(t_ns: int, payload: Any) -> dict:
    """``/scene``: the entities stamped, after deleting the scene sent before."""
    d = _unpack(payload)
    stamp = _stamp(t_ns)
    return {"deletions": [{"timestamp": stamp, "type": 1, "id": ""}],
            "entities": [{**e, "timestamp": stamp} for e in d.get("entities", [])]}


_ADAPTERS = {"/robot/eef": _pose_in_frame, "/tf": _frame_transforms,
             "/scene": _scene_update, "/scene/force": _force_arrow,
             "/robot/force": _force_level}

_LEVELS = {"DEBUG": 1, "INFO": 2, "WARNING": 3, "ERROR": 4, "FATAL": 5}
_EVENT_LEVELS = {"plugin_fault": 4, "stall": 3, "deadline_miss": 3}


def log_messages(topic: str, t_ns: int, packed: Any) -> list[bytes]:
    """The ``foxglove.Log`` messages (JSON) the writer adds to ``/log`` for a message of
    ``/trial/events``, ``/safety`` or ``/mode`` (none for other topics)."""
    if topic not in ("/trial/events", "/safety", "/mode"):
        return []
    try:
        d = _unpack(packed)
        if topic == "/safety":
            code = str(d.get("code", ""))
            level = 4 if d.get("latched") else 2 if code == "OK" else 3
            text = f"{code}: {d.get('message', '')}".rstrip(": ")
            name = "teleop.safety"
        elif topic == "/mode":
            level, name = 2, "teleop.mode"
            text = f"{d.get('event', '')}: {d.get('from', '')} → {d.get('to', '')}"
        else:
            event = str(d.get("event", ""))
            level, name = _EVENT_LEVELS.get(event, 2), "teleop.events"
            rest = " ".join(f"{k}={json.dumps(_tojson(v), ensure_ascii=False)}"
                            for k, v in d.items() if k != "event")
            text = f"{event} {rest}".strip()
    except Exception as e:  # noqa: BLE001 - a bad payload must not stop the recording
        level, name, text = 4, "teleop.recording", f"unreadable {topic} message: {e}"[:300]
    return [_orjson_dumps({"timestamp": _stamp(t_ns), "level": level, "message": text,
                           "name": name, "file": "", "line": 0})]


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
     contacts, vibration, extras) = item
    f = memoryview(data).cast("d").tolist()
    if (shapes[4] == (4, 4) and len(shapes[0]) == len(shapes[1]) == len(shapes[2])
            == len(shapes[3]) == len(shapes[5]) == len(shapes[6]) == 1
            and type(reanchor) is bool and math.isfinite(sum(f))
            and _finite_floats((raw_gripper, governed_gripper, gripper, *(vibration or ())))):
        with contextlib.suppress(TypeError):  # orjson refused a string: the general path
            return _usual_tick_messages(t_ns, f, shapes, raw_gripper, reanchor,
                                        governed_gripper, code, gripper, contacts, vibration,
                                        extras)
    return [(topic, encode_message(topic, t_ns, packed))
            for topic, packed in _tick_payloads(item)]


def _usual_tick_messages(t_ns: int, f: Sequence[float], shapes: tuple, raw_gripper: Any,
                         reanchor: bool, governed_gripper: Any, code: str, gripper: Any,
                         contacts: list[str], vibration: Any,
                         extras: Any) -> list[tuple[str, bytes]]:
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
    if extras is not None:
        out.append(("/tf", encode_message("/tf", t_ns, _tf_payload(rows, extras))))
    out.append(("/robot/wrench", enc({"force": f[d:e], "torque": f[e:e + shapes[6][0]],
                                      "contacts": contacts})))
    if extras is not None:
        out.append(("/scene/force", encode_message("/scene/force", t_ns, {
            "force": f[d:e], "eef": rows, "code": code})))
        out.append(("/robot/force", encode_message("/robot/force", t_ns, {"force": f[d:e]})))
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
            extras = None
            if ri < nr and records[ri][0] == j and records[ri][1] == _EXTRAS:
                extras = records[ri][2:]  # objects, links, operator frames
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
                    self.code, gripper, self.names, vibration, extras)):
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
        else:  # Recorder.log (and the /log lines it implies)
            _, topic, t_ns, packed = r
            yield topic, t_ns, encode_message(topic, t_ns, packed)
            for line in log_messages(topic, t_ns, packed):
                yield "/log", t_ns, line


def _writer_main() -> int:  # pragma: no cover - runs in the writer process (tested e2e)
    """The writer process: frames on stdin -> MCAP file; JSON status lines on stdout."""
    from mcap.writer import CompressionType, Writer

    # The tick has deadlines, this process has a queue: at nice 10 it runs on the CPU time
    # the engine leaves, and waking it (a batch every 50 ms) no longer preempts the tick
    # on a busy machine (bench/recording.py measured ≈1.7 ms -> ≈0.35 ms per hand-over).
    with contextlib.suppress(OSError, AttributeError):
        # a real-time parent's SCHED_FIFO is inherited: give it up, so nice 10 applies
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    with contextlib.suppress(OSError, AttributeError):
        os.nice(10)
    # A signal to the whole process group (Ctrl-C, a service manager's SIGTERM) is the
    # console's to handle: this process finishes the file when its input ends (the
    # recorder stops it with SIGKILL only when it cannot wait).
    for sig in ("SIGINT", "SIGTERM", "SIGHUP", "SIGXFSZ"):
        if hasattr(signal, sig):
            signal.signal(getattr(signal, sig), signal.SIG_IGN)
    out = sys.stdout.buffer
    frames = FrameReader(sys.stdin.buffer.fileno())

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
    # ... and off the core a real-time loop claims (the set-up's loop_core, else the last):
    # allowed there, the kernel's fair server would run this process on the loop's core
    # for milliseconds at a time, ahead of the SCHED_FIFO tick
    with contextlib.suppress(OSError, AttributeError, ValueError):
        cores = sorted(os.sched_getaffinity(0))
        loop = cores[-1] if cfg.get("loop_core") is None else int(cfg["loop_core"])
        if len(cores) >= 2:
            os.sched_setaffinity(0, [c for c in cores if c != loop])
    path, chunk_s = cfg["path"], cfg["chunk_seconds"]
    set_force_limits(cfg["session"])
    written = pending = 0
    stream = None
    try:
        stream = os.fdopen(cfg["fd"], "wb")  # created by the recorder (0600, no symlink)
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
        live = None
        live_info: dict[str, Any] = {}
        if cfg.get("foxglove"):
            from console.recording.live import LiveServer

            try:
                live = LiveServer(cfg["foxglove"][0], int(cfg["foxglove"][1]), CHANNELS)
                live_info = {"live": live.url, "clients": 0}
            except Exception as e:  # noqa: BLE001 - the recording goes on without it
                live_info = {"live_error": f"Foxglove server on {cfg['foxglove'][0]}:"
                                           f"{cfg['foxglove'][1]} did not start: {e}"[:300]}
        status(bytes=stream.tell(), written=0, **live_info)
        last = time.monotonic()
        end = None
        ticks = TickStream()
        while True:
            frame = frames.next(chunk_s - (time.monotonic() - last))
            item = None if frame is None else frame[0]
            if type(item[0] if item else None) is list:  # a batch: (records, tick scalars)
                assert frame is not None and item is not None
                for topic, t_ns, data in ticks.messages(item[0], item[1], frame[1]):
                    w.add_message(chan[topic], t_ns, data, t_ns)
                    if live is not None:
                        live.log(topic, t_ns, data)
                    pending += 1
            elif item is not None and item[0] == "E":
                end = item
            sync = item is not None and item[0] == "F"  # Recorder.sync: finish the chunk
            now = time.monotonic()
            if end is not None or frames.eof or sync or now - last >= chunk_s:
                if live is not None:
                    live_info["clients"] = live.clients
                if pending:
                    w.flush()
                    written += pending
                    pending = 0
                    status(bytes=stream.tell(), written=written, **live_info)
                elif sync or live is not None:
                    status(written=written, **live_info)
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
        if live is not None:
            live.close()
        w.finish()
        stream.flush()
        size = os.fstat(stream.fileno()).st_size
        stream.close()
        status(bytes=size, written=written, done=True)
        return 0
    except OSError as e:
        what = e.strerror or str(e)
        if stream is not None:
            with contextlib.suppress(OSError):
                stream.close()
        try:  # a chunk may have reached the disk before its index failed: count what is there
            from console.recording.reader import open_reader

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


if __name__ == "__main__":
    sys.exit(_writer_main())
