"""Foxglove's own message definitions, read from ``foxglove-sdk`` (the protobuf
``FileDescriptorSet`` each ``foxglove.messages`` class publishes as its schema), and a
check of a JSON message against them, with Foxglove's JSON conventions (proto field
names; ``{sec, nsec}`` times; enums as integers; bytes as base64 strings).

A small decoder of the protobuf wire format, so the check needs nothing but the SDK.
"""

from __future__ import annotations

import base64
from typing import Any

_TIMES = (".google.protobuf.Timestamp", ".google.protobuf.Duration")
_FLOATS, _SIGNED = {1, 2}, {3, 5, 15, 16, 17, 18}
_UNSIGNED = {4, 6, 7, 13}


def _varint(buf: bytes, i: int) -> tuple[int, int]:
    shift = out = 0
    while True:
        b = buf[i]
        i += 1
        out |= (b & 0x7F) << shift
        shift += 7
        if not b & 0x80:
            return out, i


def _fields(buf: bytes) -> list[tuple[int, Any]]:
    out, i = [], 0
    while i < len(buf):
        key, i = _varint(buf, i)
        num, wire = key >> 3, key & 7
        if wire == 0:
            v, i = _varint(buf, i)
        elif wire == 2:
            n, i = _varint(buf, i)
            v, i = buf[i:i + n], i + n
        elif wire == 1:
            v, i = buf[i:i + 8], i + 8
        elif wire == 5:
            v, i = buf[i:i + 4], i + 4
        else:
            raise ValueError(f"wire type {wire}")
        out.append((num, v))
    return out


def _message(buf: bytes, prefix: str, table: dict) -> None:
    name, fields, nested = "", {}, []
    for num, v in _fields(buf):
        if num == 1:
            name = v.decode()
        elif num == 2:
            f = dict(_fields(v))
            fields[f[1].decode()] = (f.get(5, 0), f.get(4, 1), f.get(6, b"").decode())
        elif num == 3:
            nested.append(v)
    full = f"{prefix}.{name}"
    table[full] = fields
    for v in nested:
        _message(v, full, table)


def definitions(schema_data: bytes) -> dict[str, dict[str, tuple[int, int, str]]]:
    """Message full name (".foxglove.Pose") -> field -> (type, label, type name)."""
    table: dict = {}
    for num, fd in _fields(schema_data):
        if num != 1:
            continue
        parts = _fields(fd)
        package = next((v.decode() for n, v in parts if n == 2), "")
        for n, v in parts:
            if n == 4:
                _message(v, f".{package}", table)
    return table


def sdk_schema(name: str) -> tuple[str, dict]:
    """(full name, definitions) of ``foxglove.<Name>`` from foxglove-sdk."""
    import foxglove.messages as fm

    schema = getattr(fm, name.split(".", 1)[1]).get_schema()
    assert schema.name == name and schema.encoding == "protobuf"
    return f".{name}", definitions(schema.data)


def problems(value: Any, name: str, table: dict, path: str = "") -> list[str]:
    """What is wrong with ``value`` as the JSON of message ``name`` (every field present,
    none unknown, each of its type)."""
    if name in _TIMES:
        ok = (isinstance(value, dict) and set(value) == {"sec", "nsec"}
              and all(type(value[k]) is int for k in value) and 0 <= value["nsec"] < 10**9)
        return [] if ok else [f"{path}: not a {{sec, nsec}} time: {value!r:.80}"]
    if not isinstance(value, dict):
        return [f"{path}: not an object"]
    fields = table[name]
    out = [f"{path}.{k}: no such field in {name}" for k in value if k not in fields]
    out += [f"{path}.{k}: missing" for k in fields if k not in value]
    for k, (ftype, label, tname) in fields.items():
        if k not in value:
            continue
        v = value[k]
        items = v if label == 3 else [v]
        if label == 3 and not isinstance(v, list):
            out.append(f"{path}.{k}: not a list")
            continue
        for j, x in enumerate(items):
            where = f"{path}.{k}" + (f"[{j}]" if label == 3 else "")
            if ftype == 11:
                out += problems(x, tname, table, where)
            elif ftype in _FLOATS:
                if type(x) not in (int, float):
                    out.append(f"{where}: not a number: {x!r:.40}")
            elif ftype in _SIGNED or ftype in _UNSIGNED or ftype == 14:
                if type(x) is not int or (ftype in _UNSIGNED and x < 0):
                    out.append(f"{where}: not an integer of its kind: {x!r:.40}")
            elif ftype == 8:
                if type(x) is not bool:
                    out.append(f"{where}: not a boolean")
            elif ftype == 9:
                if type(x) is not str:
                    out.append(f"{where}: not a string")
            elif ftype == 12:
                try:
                    base64.b64decode(x, validate=True)
                except (TypeError, ValueError):
                    out.append(f"{where}: not base64 bytes")
    return out
