"""Recording format (DESIGN.md §13): record names, JSON Schemas, the channel table, the
checksums of ``teleop.*`` metadata, and the tags of the batches the recorder hands to the
writer process. Standard library only: the writer process imports it.
"""

from __future__ import annotations

import hashlib
import json
import zlib
from collections.abc import Mapping
from typing import Any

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
_VIBRATION = _obj("teleop.Vibration", "Vibrotactile frequency per axis x, y, z of B (Hz) "
                  "rendered by one feedback sink: sink (its role) is absent for the first "
                  "sink of the session's feedback metadata", vibration_hz=_VEC3,
                  sink={"type": "string", "description": "the sink's role in the profile"})
_TRUTH = _obj("teleop.OperatorTruth", "The simulated operator's true hand pose (motion "
              "capture): position (m) and orientation [w, x, y, z] in frame_id",
              frame_id={"type": "string"}, position=_VEC3,
              orientation={"type": "array", "items": _NUM})
_TRIAL_EVENT = _obj("teleop.TrialEvent", "Trial lifecycle event", event={"type": "string"},
                    trial={"type": "integer"})
_TRIAL_RESULT = _obj("teleop.TrialResult", "One trial's score (console.TrialResult) with its "
                     "trial number and scale label", trial={"type": "integer"},
                     scale={"type": "string"}, result={"type": "object"})

_FOX_COLOR = {"title": "foxglove.Color", "type": "object",
              "properties": {k: {"type": "number", "minimum": 0, "maximum": 1} for k in "rgba"}}
_FOX_PRIMITIVE = {"type": "array", "items": {"type": "object", "properties": {
    "pose": _FOX_POSE, "color": _FOX_COLOR}}}
_FOX_SCENE_UPDATE = {
    "title": "foxglove.SceneUpdate", "type": "object",
    "description": "An update to the entities displayed in a 3D scene",
    "properties": {
        "deletions": {"type": "array", "items": {
            "title": "foxglove.SceneEntityDeletion", "type": "object", "properties": {
                "timestamp": _TIME, "type": {"type": "integer", "description":
                                             "0 MATCHING_ID, 1 ALL"},
                "id": {"type": "string"}}}},
        "entities": {"type": "array", "items": {
            "title": "foxglove.SceneEntity", "type": "object", "properties": {
                "timestamp": _TIME, "frame_id": {"type": "string"}, "id": {"type": "string"},
                "lifetime": {"title": "duration", "type": "object", "properties": {
                    "sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
                "frame_locked": {"type": "boolean"},
                "metadata": {"type": "array"},
                **{k: _FOX_PRIMITIVE for k in ("arrows", "cubes", "spheres", "cylinders",
                                              "lines", "triangles", "texts", "models")}}}}}}
_FOX_LOG = {
    "title": "foxglove.Log", "type": "object", "description": "A log message",
    "properties": {"timestamp": _TIME,
                   "level": {"type": "integer", "description":
                             "1 DEBUG, 2 INFO, 3 WARNING, 4 ERROR, 5 FATAL"},
                   "message": {"type": "string"}, "name": {"type": "string"},
                   "file": {"type": "string"}, "line": {"type": "integer", "minimum": 0}}}
_FORCE_LEVEL = _obj("teleop.ForceLevel", "The contact force against the governor's limits "
                    "(for a force plot with its gate and stop lines): |F| and the largest "
                    "axis |F_i| (N, in B), the per-axis gate f_threshold_n and the stop "
                    "f_max_n of the session's profile (N; null when unknown)",
                    norm=_NUM, max_axis=_NUM, gate_n={"type": ["number", "null"]},
                    stop_n={"type": ["number", "null"]})
_MODE_STATE = _obj("teleop.ModeState", "The mode from this time on (for Foxglove's State "
                   "Transitions panel): its name and its number in console.Mode's order",
                   mode={"type": "string"}, index={"type": "integer"})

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
    "/scene": ("foxglove.SceneUpdate", _FOX_SCENE_UPDATE),
    "/scene/force": ("foxglove.SceneUpdate", _FOX_SCENE_UPDATE),
    "/log": ("foxglove.Log", _FOX_LOG),
    "/mode/state": ("teleop.ModeState", _MODE_STATE),
    "/robot/force": ("teleop.ForceLevel", _FORCE_LEVEL),
}
"""topic -> (schema name, JSON Schema). Channel ids are 1.. in this order.

What ``Recorder.log`` expects per topic (plain dicts; values may be NumPy arrays/scalars,
enums, frozen dataclasses):

- ``/input/*``: a ``console.Sample`` (use ``log_sample``); the topic follows its kind.
- ``/robot/eef``: ``{"pose": (4, 4) T_B_TCP}`` or ``{"position": (3,), "orientation": (4,)
  [w, x, y, z]}``; optional ``frame_id`` (default ``"base"``).
- ``/tf``: ``{"frames": {child: pose}}`` (or the mapping itself) where a pose is a (4, 4)
  transform or ``[x, y, z, qw, qx, qy, qz]`` (``RobotState.objects``), parent ``"base"``
  unless ``"parent"`` is given; optional ``"links"``: ``{name: [parent, (4, 4) pose in B]}``
  (``RobotBackend.frames``), recorded relative to their parents (``tool`` among them
  replaces the frame of that name); optional ``"operator"``: ``{child: [parent, pose]}``
  (``Mapper.frames``).
- ``/scene``: ``{"entities": [...]}`` of ``console.recording.scene.scene_entities``; the
  writer stamps them and deletes the previous scene first.
- ``/scene/force``: ``{"force": (3,) N in B, "eef": (4, 4) T_B_TCP, "code": status}``:
  an arrow at the TCP, green / orange (FORCE_GATED) / red (FORCE_STOP); the writer
  also derives it from every ``/tf`` tick.
- ``/log`` (``foxglove.Log``): written by the writer for every ``/trial/events``,
  ``/safety`` and ``/mode`` message; ``/mode/state``: ``{"mode", "index"}``.
- ``/robot/force``: ``{"force": (3,) N in B}``; the writer adds the norm and the profile's
  gate and stop (also derived from every ``/tf`` tick).
- ``/command/*``: ``{"twist", "gripper", "reanchor"}`` or a ``console.Command``;
  ``/safety``: a ``SafetyStatus`` or its fields; ``/gesture``: a ``GestureReading``.
- ``/robot/joint_states``: ``{"position", "velocity", "gripper"}``; ``/robot/wrench``:
  ``{"force", "torque"}``; ``/feedback/vibration``: ``{"vibration_hz"}`` (the first sink),
  ``{"vibration_hz", "sink"}`` (the others, by role);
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
