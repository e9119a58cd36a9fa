"""Console-side packing (DESIGN.md §13): payloads -> fresh builtin values a batch can
marshal (arrays as raw bytes, no float formatting). The writer process turns them into
JSON (``console.recording.writer``)."""

from __future__ import annotations

import enum
import json
from collections.abc import Mapping
from itertools import chain
from typing import Any

import numpy as np

from console.recording.schema import _TICK_FIELDS, FORMAT, _sha256, _with_crc
from console.recording.writer import _tojson
from console.types import Sample

_ND = np.ndarray
_F8 = np.dtype(np.float64)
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
    return repr(v)  # anything else (bytes, a date, a plugin's object) as its repr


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
    """Messages of one ``log_tick``: five, with vibration, and /tf, /scene/force and
    /robot/force when given."""
    return 5 + (vibration is not None) + (3 if tf else 0)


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
