"""Which LSL channel holds which IMU component: from a stream's XDF metadata or declared.

A layout maps each of the segments a stream carries (``pelvis``, ``upper_arm``,
``forearm``) to the channels of its orientation ``q_G_Si`` (``qw qx qy qz``, unit
quaternion, G z up) and its gyro (``gx gy gz`` in the sensor frame), with the gyro's unit.

From metadata (``layout = "metadata"``): the stream's ``<desc><channels>`` as in the XDF
MoCap meta-data convention (github.com/sccn/xdf/wiki/MoCap-Meta-Data): per channel a
``label``, a ``type`` and a ``unit``, and the segment in ``object`` (or ``marker``).
Quaternion components by type: ``OrientationA`` is the scalar part, ``OrientationB``,
``C``, ``D`` the axial x, y, z. The convention names no gyro type; ``AngularVelocityX``,
``Y``, ``Z`` are read, with the unit ``rad/s`` or ``deg/s`` required. Other channels
(positions, confidence, accelerations) are ignored.

Declared (no metadata needed), per sensor in segment order pelvis, upper arm, forearm:

- ``teleop``: ``qw qx qy qz gx gy gz``, rad/s (this project's outlets);
- ``xyzw``: ``qx qy qz qw gx gy gz``, rad/s (scalar last);
- ``yost``: Yost Labs' LSL app (App-YostMiniWireless2LSL, ``yost3sLSL.py``) with streaming
  slots ``READ_TARED_ORIENTATION_AS_QUAT`` (x, y, z, w) and
  ``READ_CORRECTED_GYROSCOPE_VECTOR`` (rad/s): ``qx qy qz qw gx gy gz``; that app stamps
  samples with the sensor's own clock (see the clock check in ``teleop_imu.lsl``);
- ``map``: an explicit channel map, one name per channel: ``SEGMENT.COMPONENT``
  (``pelvis.qw``, ``forearm.gz``…) or ``-`` for a channel to ignore.

Pure parsing, no I/O.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

SEGMENTS = ("pelvis", "upper_arm", "forearm")
COMPONENTS = ("qw", "qx", "qy", "qz", "gx", "gy", "gz")
TYPES = {"OrientationA": "qw", "OrientationB": "qx", "OrientationC": "qy",
         "OrientationD": "qz", "AngularVelocityX": "gx", "AngularVelocityY": "gy",
         "AngularVelocityZ": "gz"}
"""XDF channel ``type`` -> component."""
GYRO_UNITS = {"rad/s": 1.0, "radians/s": 1.0, "rad/sec": 1.0, "radians/second": 1.0,
              "deg/s": math.pi / 180.0, "degrees/s": math.pi / 180.0,
              "deg/sec": math.pi / 180.0, "degrees/second": math.pi / 180.0,
              "dps": math.pi / 180.0}
"""Gyro unit (lower case) -> factor to rad/s."""
PRESETS = {"teleop": ("qw", "qx", "qy", "qz", "gx", "gy", "gz"),
           "xyzw": ("qx", "qy", "qz", "qw", "gx", "gy", "gz"),
           "yost": ("qx", "qy", "qz", "qw", "gx", "gy", "gz")}
"""Declared layouts: the components of one sensor in channel order (gyro in rad/s)."""
LAYOUTS = ("metadata", *PRESETS, "map")


class LayoutError(ValueError):
    """The stream cannot be read with the layout asked for; the message says what was found."""


@dataclass(frozen=True)
class Layout:
    """Channel indices of each segment's components, and the gyro unit.

    Attributes:
        name: ``metadata``, a preset name or ``map``. channels: the stream's channel count.
        index: segment -> seven channel indices in ``COMPONENTS`` order.
        gyro_scale: segment -> factor from the stream's gyro unit to rad/s.
    """

    name: str
    channels: int
    index: dict[str, tuple[int, ...]]
    gyro_scale: dict[str, float]

    def split(self, row) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """One stream row -> segment -> (quat ``[w, x, y, z]`` (4,), gyro (3,) rad/s)."""
        r = np.asarray(row, dtype=float)
        out = {}
        for seg, idx in self.index.items():
            v = r[list(idx)]
            out[seg] = (v[:4].copy(), v[4:] * self.gyro_scale[seg])
        return out

    def describe(self) -> str:
        """One line: which channel holds what (for the health line and the docs)."""
        names = ["-"] * self.channels
        for seg, idx in self.index.items():
            for comp, i in zip(COMPONENTS, idx, strict=True):
                names[i] = f"{seg}.{comp}"
        return " ".join(names)


def channels_from_xml(xml: str) -> list[dict[str, str]] | None:
    """The ``<desc><channels><channel>`` entries of a stream's XML header (label, type,
    unit, object, marker; '' when absent), or None when the stream has none."""
    try:
        root = ET.fromstring(xml)
    except ET.ParseError:
        return None
    chans = root.find("./desc/channels")
    if chans is None:
        return None
    out = []
    for ch in chans.findall("channel"):
        out.append({k: (ch.findtext(k) or "").strip()
                    for k in ("label", "type", "unit", "object", "marker")})
    return out or None


def _segment(name: str) -> str:
    return name.strip().lower().replace("-", "_").replace(" ", "_").replace("upperarm",
                                                                             "upper_arm")


def _build(name: str, count: int, names: list[str | None], scales: dict[str, float],
           segments: tuple[str, ...]) -> Layout:
    """``names[i]`` = ``SEGMENT.COMPONENT`` of channel i (None: unused) -> Layout."""
    where: dict[str, dict[str, int]] = {s: {} for s in segments}
    for i, n in enumerate(names):
        if n is None:
            continue
        seg, comp = n.split(".")
        if seg not in where:
            raise LayoutError(f"channel {i} is {n}, but this stream carries "
                              f"{', '.join(segments)} only")
        if comp in where[seg]:
            raise LayoutError(f"channels {where[seg][comp]} and {i} are both {n}")
        where[seg][comp] = i
    for seg in segments:
        missing = [c for c in COMPONENTS if c not in where[seg]]
        if missing:
            raise LayoutError(f"no channel for {', '.join(f'{seg}.{c}' for c in missing)}")
    return Layout(name, count, {s: tuple(where[s][c] for c in COMPONENTS) for s in segments},
                  {s: scales.get(s, 1.0) for s in segments})


def from_metadata(chans: list[dict[str, str]], count: int,
                  segments: tuple[str, ...] = SEGMENTS) -> Layout:
    """The layout an XDF ``<channels>`` list declares (see the module docstring).

    Raises:
        LayoutError: channel count, segment, type or gyro unit missing or unknown.
    """
    if len(chans) != count:
        raise LayoutError(f"the metadata describes {len(chans)} channels, the stream has "
                          f"{count}")
    names: list[str | None] = []
    scales: dict[str, float] = {}
    for i, ch in enumerate(chans):
        comp = TYPES.get(ch["type"])
        if comp is None:
            names.append(None)
            continue
        what = f"channel {i} {ch['label']!r} ({ch['type']})"
        seg = _segment(ch["object"] or ch["marker"])
        if not seg and len(segments) == 1:
            seg = segments[0]
        if seg not in SEGMENTS:
            raise LayoutError(f"{what}: body segment {ch['object'] or ch['marker']!r} "
                              f"(<object>) is not one of {', '.join(SEGMENTS)}")
        if comp[0] == "g":
            scale = GYRO_UNITS.get(ch["unit"].lower())
            if scale is None:
                raise LayoutError(f"{what}: unit {ch['unit']!r} is not rad/s or deg/s")
            if scales.setdefault(seg, scale) != scale:
                raise LayoutError(f"{what}: unit {ch['unit']!r} differs from the other "
                                  f"{seg} gyro channels")
        names.append(f"{seg}.{comp}")
    if not any(names):
        found = sorted({ch["type"] or "''" for ch in chans})
        raise LayoutError(f"no Orientation/AngularVelocity channel types in the metadata "
                          f"(types found: {', '.join(found)})")
    return _build("metadata", count, names, scales, segments)


def declared(name: str, count: int, segments: tuple[str, ...] = SEGMENTS,
             channel_map: str = "", gyro_unit: str = "rad/s") -> Layout:
    """A preset (``teleop``, ``xyzw``, ``yost``) or ``map`` (``channel_map``) for a stream
    carrying ``segments`` in that order.

    Raises:
        LayoutError: the channel count or the map does not fit.
    """
    if name in PRESETS:
        want = len(PRESETS[name]) * len(segments)
        if count != want:
            raise LayoutError(f"{count} channels, expected {want} for layout {name!r} "
                              f"({len(segments)} x {' '.join(PRESETS[name])})")
        names: list[str | None] = [f"{s}.{c}" for s in segments for c in PRESETS[name]]
        return _build(name, count, names, {}, segments)
    if name != "map":
        raise LayoutError(f"unknown layout {name!r} (choose {', '.join(LAYOUTS)})")
    words = channel_map.replace(",", " ").split()
    if len(words) != count:
        raise LayoutError(f"channel_map names {len(words)} channels, the stream has {count}")
    names = []
    for w in words:
        if w == "-":
            names.append(None)
            continue
        seg, _, comp = w.partition(".")
        if _segment(seg) not in SEGMENTS or comp not in COMPONENTS:
            raise LayoutError(f"channel_map entry {w!r} is not SEGMENT.COMPONENT "
                              f"({'|'.join(SEGMENTS)} . {'|'.join(COMPONENTS)}) or '-'")
        names.append(f"{_segment(seg)}.{comp}")
    scale = GYRO_UNITS.get(gyro_unit.lower())
    if scale is None:
        raise LayoutError(f"gyro_unit {gyro_unit!r} is not rad/s or deg/s")
    return _build("map", count, names, {s: scale for s in segments}, segments)


def resolve(name: str, count: int, xml: str, segments: tuple[str, ...] = SEGMENTS,
            channel_map: str = "", gyro_unit: str = "rad/s") -> Layout:
    """The layout to read a stream with: its metadata (``name = "metadata"``), or the
    declared one, checked against the metadata when the stream has some.

    Raises:
        LayoutError: metadata required and missing, or contradicting the declared layout.
    """
    chans = channels_from_xml(xml)
    if name == "metadata":
        if chans is None:
            raise LayoutError(f"{count} channels without <desc><channels> metadata; declare "
                              "the layout (layout = teleop | xyzw | yost | map)")
        return from_metadata(chans, count, segments)
    lay = declared(name, count, segments, channel_map, gyro_unit)
    if chans is None or not any(ch["type"] in TYPES for ch in chans):
        return lay
    try:
        meta = from_metadata(chans, count, segments)
    except LayoutError as exc:
        raise LayoutError(f"layout {name!r}, but the stream's metadata: {exc}") from None
    for seg in segments:
        for comp, i, j in zip(COMPONENTS, lay.index[seg], meta.index[seg], strict=True):
            if i != j:
                ch = chans[j]
                raise LayoutError(
                    f"layout {name!r} puts {seg}.{comp} on channel {i}, the stream's metadata "
                    f"on channel {j} ({ch['label']!r}, {ch['type']}); channel {i} is "
                    f"{chans[i]['label']!r} ({chans[i]['type'] or 'no type'})")
        if not math.isclose(lay.gyro_scale[seg], meta.gyro_scale[seg]):
            unit = chans[meta.index[seg][4]]["unit"]
            raise LayoutError(f"layout {name!r} reads the {seg} gyro in "
                              f"{gyro_unit if name == 'map' else 'rad/s'}, the stream's "
                              f"metadata says {unit!r}")
    return lay

