"""The Leap tracking service's WebSocket JSON protocol v6, and the hand frames we use.

The service serves protocol v6 on ``ws://127.0.0.1:6437/v6.json`` (``DEFAULT_URL``; the
Leap service serves v1 on ``/``, Ultraleap's WebSocket bridge for Gemini closes any path
but ``/v6.json``). It first sends ``{"serviceVersion": "...", "version": 6}``, device
events ``{"event": {"type": "deviceEvent", "state": {"attached": true, "streaming": true,
"id": "...", "type": "..."}}}`` (older services: ``{"event": {"type": "deviceConnect",
"state": true}}``) whenever a device changes, and one JSON object per tracking frame::

    {"id": 4711, "timestamp": 123456789, "currentFrameRate": 110.0,
     "hands": [{"id": 7, "type": "left" | "right", "palmPosition": [x, y, z],
                "palmNormal": [..], "direction": [..], "confidence": 1.0, ...}],
     "pointables": [{"handId": 7, "type": 0..4, "carpPosition": [..], "mcpPosition": [..],
                     "pipPosition": [..], "dipPosition": [..], "btipPosition": [..], ...}],
     ...}

Positions are millimetres in the sensor frame ``L`` (x right, y up, z toward the user),
``timestamp`` microseconds; we convert to metres here, at the edge. ``palmNormal`` points
out of the palm, ``direction`` from the palm toward the fingers. The palm orientation
``R_LH`` has columns ``x_H = direction``, ``y_H = z_H × x_H``, ``z_H = palmNormal``.

Finger data is optional: early v6 services send no ``carpPosition``/``btipPosition``, some
pointables carry no ``type``; such a hand keeps its palm and has ``joints = None``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

PROTOCOL_VERSION = 6
DEFAULT_URL = "ws://127.0.0.1:6437/v6.json"
BONE_KEYS = ("carpPosition", "mcpPosition", "pipPosition", "dipPosition", "btipPosition")
MM = 1e-3
UNIT_TOL = 1e-3
"""Allowed deviation of a unit vector's norm from 1 (DESIGN.md §5)."""
ORTHO_TOL = 0.05
"""Allowed |palmNormal · direction| (the service reports them orthogonal)."""


class FrameError(ValueError):
    """A frame that cannot be used; the message says which field."""


@dataclass(frozen=True)
class Hand:
    """One tracked hand in SI units.

    Attributes:
        palm: palm position in ``L`` (m).
        rotation: ``R_LH`` palm orientation (3, 3).
        joints: ``(5, 5, 3)`` finger joints in ``L`` (m), thumb..pinky, ``carp..btip``;
            None when the frame carried no pointables for the hand.
        confidence: the service's tracking confidence 0..1.
        fingers: why ``joints`` is None ("" when it is not), e.g. "finger 0: missing
            'carpPosition'".
    """

    palm: np.ndarray
    rotation: np.ndarray
    joints: np.ndarray | None
    confidence: float = 1.0
    fingers: str = ""


@dataclass(frozen=True)
class HandFrame:
    """One tracking frame: at most one left and one right hand.

    Attributes:
        frame_id: the service's frame id. timestamp_us: the service's clock (µs).
        left, right: the hands, None when not seen.
    """

    frame_id: int
    timestamp_us: int
    left: Hand | None
    right: Hand | None


def _vec(obj: dict, key: str, where: str) -> np.ndarray:
    if key not in obj:
        raise FrameError(f"{where}: missing {key!r}")
    try:
        v = np.asarray(obj[key], dtype=float)
    except (TypeError, ValueError) as exc:
        raise FrameError(f"{where}: {key!r} is not a number list") from exc
    if v.shape != (3,):
        raise FrameError(f"{where}: {key!r} must have 3 numbers, got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise FrameError(f"{where}: {key!r} is not finite")
    return v


def rotation_from(direction: np.ndarray, normal: np.ndarray, where: str = "hand") -> np.ndarray:
    """``R_LH`` from the unit ``direction`` and ``palmNormal`` vectors (checked)."""
    for name, v in (("direction", direction), ("palmNormal", normal)):
        if abs(float(np.linalg.norm(v)) - 1.0) > UNIT_TOL:
            raise FrameError(f"{where}: {name} is not a unit vector (norm "
                             f"{float(np.linalg.norm(v)):.4f})")
    if abs(float(direction @ normal)) > ORTHO_TOL:
        raise FrameError(f"{where}: palmNormal and direction are not orthogonal")
    x = direction / np.linalg.norm(direction)
    z = normal - (normal @ x) * x
    z /= np.linalg.norm(z)
    return np.column_stack([x, np.cross(z, x), z])


def _joints(fingers: dict[int, dict]) -> tuple[np.ndarray | None, str]:
    """``(5, 5, 3)`` joints (m) from one hand's pointables by type, or None and why not."""
    if len(fingers) < 5:
        missing = [t for t in range(5) if t not in fingers]
        return None, f"no pointable of type {missing[0]}"
    joints = np.empty((5, 5, 3))
    try:
        for t in range(5):
            for b, key in enumerate(BONE_KEYS):
                joints[t, b] = _vec(fingers[t], key, f"finger {t}") * MM
    except FrameError as exc:
        return None, str(exc)
    return joints, ""


def parse_frame(obj: dict) -> HandFrame:
    """A v6 tracking frame (decoded JSON) -> ``HandFrame`` in SI units.

    Raises:
        FrameError: a field is missing, malformed or not finite (named in the message).
    """
    if not isinstance(obj, dict):
        raise FrameError("frame is not a JSON object")
    hands_raw = obj.get("hands")
    if not isinstance(hands_raw, list):
        raise FrameError("frame: missing 'hands' list")
    pointables = obj.get("pointables", [])
    if not isinstance(pointables, list):
        raise FrameError("frame: 'pointables' is not a list")
    by_hand: dict[object, dict[int, dict]] = {}
    untyped: set[object] = set()
    for p in pointables:
        if isinstance(p, dict) and "handId" in p:
            if p.get("type") in (0, 1, 2, 3, 4):
                by_hand.setdefault(p["handId"], {})[int(p["type"])] = p
            else:
                untyped.add(p["handId"])
    out: dict[str, Hand] = {}
    for i, h in enumerate(hands_raw):
        if not isinstance(h, dict):
            raise FrameError(f"hands[{i}] is not an object")
        side = h.get("type")
        if side not in ("left", "right"):
            raise FrameError(f"hands[{i}]: 'type' must be 'left' or 'right', got {side!r}")
        where = f"hands[{i}] ({side})"
        palm = _vec(h, "palmPosition", where) * MM
        rot = rotation_from(_vec(h, "direction", where), _vec(h, "palmNormal", where), where)
        joints, why = _joints(by_hand.get(h.get("id"), {}))
        if joints is None and h.get("id") in untyped:
            why = "pointables without a finger 'type'"
        try:
            conf = float(h.get("confidence", 1.0))
        except (TypeError, ValueError) as exc:
            raise FrameError(f"{where}: 'confidence' is not a number") from exc
        if side not in out:  # the service reports at most one of each; keep the first
            out[side] = Hand(palm, rot, joints, conf if np.isfinite(conf) else 0.0, why)
    return HandFrame(int(obj.get("id", 0)), int(obj.get("timestamp", 0)),
                     out.get("left"), out.get("right"))


@dataclass(frozen=True)
class ServiceVersion:
    """The service's first message: its protocol ``version`` (None when not an integer)
    and its software version (``serviceVersion``, "" when absent)."""

    version: int | None
    service: str = ""


@dataclass(frozen=True)
class DeviceState:
    """A device event: the device is plugged in (``attached``) and sends images
    (``streaming``); ``device`` names it ("" when the event does not)."""

    attached: bool
    streaming: bool
    device: str = ""

    def name(self) -> str:
        """"device" and its name, for status lines."""
        return f"device {self.device}" if self.device else "device"


def _device(event: dict) -> DeviceState:
    kind, state = event.get("type"), event.get("state")
    if kind == "deviceConnect":  # services before 1.2: a bare flag
        return DeviceState(bool(state), bool(state))
    if kind == "deviceEvent" and isinstance(state, dict):
        name = " ".join(str(state[k]) for k in ("type", "id") if state.get(k))
        return DeviceState(bool(state.get("attached")), bool(state.get("streaming")), name)
    raise FrameError(f"event: unknown type {kind!r} or state {state!r}")


def parse_message(text: str | bytes) -> HandFrame | ServiceVersion | DeviceState:
    """One WebSocket message -> a frame, the version message or a device event.

    Raises:
        FrameError: not JSON, or a frame or event that cannot be used.
    """
    try:
        obj = json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise FrameError(f"message is not JSON ({exc})") from exc
    if isinstance(obj, dict) and "version" in obj and "hands" not in obj:
        v = obj.get("version")
        return ServiceVersion(v if isinstance(v, int) and not isinstance(v, bool) else None,
                              str(obj.get("serviceVersion", "")))
    if isinstance(obj, dict) and isinstance(obj.get("event"), dict):
        return _device(obj["event"])
    return parse_frame(obj)


def hand_json(hand_id: int, side: str, palm_m: np.ndarray, rotation: np.ndarray,
              joints_m: np.ndarray | None) -> tuple[dict, list[dict]]:
    """The v6 ``hands[]`` entry and ``pointables[]`` entries of one hand (mm).

    Used by simulated peers (tests, demos) to speak the service's protocol.
    """
    hand = {"id": hand_id, "type": side, "confidence": 1.0,
            "palmPosition": (np.asarray(palm_m) / MM).tolist(),
            "stabilizedPalmPosition": (np.asarray(palm_m) / MM).tolist(),
            "palmNormal": rotation[:, 2].tolist(), "direction": rotation[:, 0].tolist(),
            "palmVelocity": [0.0, 0.0, 0.0], "timeVisible": 1.0}
    pointables = []
    if joints_m is not None:
        for t in range(5):
            p = {"id": hand_id * 10 + t, "handId": hand_id, "type": t, "tool": False,
                 "extended": True}
            for b, key in enumerate(BONE_KEYS):
                p[key] = (joints_m[t, b] / MM).tolist()
            p["tipPosition"] = p["btipPosition"]
            pointables.append(p)
    return hand, pointables


def frame_json(frame_id: int, timestamp_us: int,
               hands: list[tuple[dict, list[dict]]]) -> str:
    """A complete v6 frame message."""
    return json.dumps({
        "id": frame_id, "timestamp": timestamp_us, "currentFrameRate": 110.0,
        "hands": [h for h, _ in hands], "pointables": [p for _, ps in hands for p in ps],
        "gestures": [], "interactionBox": {"center": [0.0, 200.0, 0.0],
                                           "size": [235.0, 235.0, 147.0]},
        "r": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "s": 1.0, "t": [0.0, 0.0, 0.0]})


VERSION_MESSAGE = json.dumps({"serviceVersion": "2.3.1+33747", "version": 6})
