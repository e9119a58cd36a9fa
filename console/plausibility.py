"""Plausibility of a source's samples: the physical range each source declares (pure, no I/O).

A source class declares ``bounds: SampleBounds`` (see ``InputSource.bounds``): the range of
each value, which values are unit quaternions, how fast a value may change and the shape
it must have. ``check_sample`` judges one sample against them and against the source's
last valid sample: a finite value far outside what the device can measure or a person can
do (a 1e30 twist, a palm 5 m from a tracker that sees 1 m) is a bad reading, not motion.
Keys a bound names but a sample lacks are not checked (hand keys are absent while the hand
is not tracked); keys a bound does not name are only checked to be finite.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from console.types import Sample

QUAT_TOL = 1e-3
"""Allowed | ‖q‖ − 1 | of a unit quaternion (DESIGN.md §5)."""


@dataclass(frozen=True)
class SampleBounds:
    """Physical range a source's samples must lie in (declared by the source class).

    Attributes:
        ranges: ``values[key]``: every element within ``[lo, hi]`` (units of that key).
        unit_quaternions: ``values[key]`` holds ``[w, x, y, z]`` quaternion(s) (last axis
            4): ``| ‖q‖ − 1 | ≤ 1e-3``.
        max_rate: ``‖values[key] − previous‖ / dt ≤ rate`` per row (the last axis; e.g. a
            palm speed in m/s), ``dt`` from the samples' ``t_ns``.
        shapes: required shapes of ``values[key]``.
    """

    ranges: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    unit_quaternions: tuple[str, ...] = ()
    max_rate: Mapping[str, float] = field(default_factory=dict)
    shapes: Mapping[str, tuple[int, ...]] = field(default_factory=dict)
    _rules: dict[str, _Rule] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        keys = [*self.shapes, *self.ranges, *self.unit_quaternions, *self.max_rate]
        rules = {}
        for key in dict.fromkeys(keys):
            shape = self.shapes.get(key)
            lo, hi = self.ranges.get(key, (None, None))
            rules[key] = _Rule(None if shape is None else tuple(shape), lo, hi,
                               key in self.unit_quaternions, self.max_rate.get(key))
        object.__setattr__(self, "_rules", rules)


@dataclass(frozen=True, slots=True)
class _Rule:
    """Everything ``SampleBounds`` says about one key, looked up once per value."""

    shape: tuple[int, ...] | None
    lo: float | None
    hi: float | None
    quaternion: bool
    rate: float | None


def check_sample(sample: Sample, bounds: SampleBounds | None, previous: Sample | None) -> str:
    """'' when the sample is plausible, else one line naming the key, the value and the bound.

    Per value: finite (always), then with ``bounds`` its declared shape, range, quaternion
    norms, and rate against ``previous`` (the source's last *valid* sample; skipped when it
    lacks the key or ``dt ≤ 0``). Looks at ``values`` only, not at ``sample.valid``.
    """
    # the arrays are tiny (≤ 25 elements): Python floats beat NumPy's per-call overhead
    rules = bounds._rules if bounds is not None else {}
    dt = 0.0 if previous is None else (sample.t_ns - previous.t_ns) * 1e-9
    for key, value in sample.values.items():
        a = value if type(value) is np.ndarray and value.dtype.kind in "fiub" else \
            _numbers(value)
        if a is None:
            return f"{key} is not an array of real numbers ({type(value).__name__})"
        flat = a.ravel().tolist()
        # a sum is finite unless an element is inf/nan or the sum overflows
        if not math.isfinite(sum(flat)) and not all(map(math.isfinite, flat)):
            i = next(i for i, x in enumerate(flat) if not math.isfinite(x))
            return f"{key}{_index(a.shape, i)} = {flat[i]}: not finite"
        rule = rules.get(key)
        if rule is None:
            continue
        if rule.shape is not None and a.shape != rule.shape:
            return f"{key} has shape {a.shape}, expected {rule.shape}"
        lo, hi = rule.lo, rule.hi
        if lo is not None and flat and (min(flat) < lo or max(flat) > hi):
            i = next(i for i, x in enumerate(flat) if not lo <= x <= hi)
            return f"{key}{_index(a.shape, i)} = {flat[i]:.6g} outside [{lo:g}, {hi:g}]"
        if rule.quaternion:
            problem = _quaternions(key, a.shape, flat)
            if problem:
                return problem
        if rule.rate is not None and previous is not None and dt > 0:
            problem = _rate(key, a.shape, flat, previous.values.get(key), rule.rate, dt)
            if problem:
                return problem
    return ""


def _numbers(value: object) -> np.ndarray | None:
    """``value`` as a float array, None when it is no array of real numbers."""
    try:
        a = np.asarray(value)
        return np.asarray(a, dtype=float) if a.dtype.kind in "fiub" else None
    except (TypeError, ValueError):
        return None


def _quaternions(key: str, shape: tuple[int, ...], flat: list[float]) -> str:
    if not shape or shape[-1] != 4:
        return f"{key} has shape {shape}: quaternions need a last axis of 4 (w, x, y, z)"
    for i in range(0, len(flat), 4):
        w, x, y, z = flat[i:i + 4]
        norm = math.sqrt(w * w + x * x + y * y + z * z)
        if abs(norm - 1.0) > QUAT_TOL:
            where = _index(shape[:-1], i // 4)
            return f"{key}{where} |q| = {norm:.6g}: not a unit quaternion within {QUAT_TOL:g}"
    return ""


def _rate(key: str, shape: tuple[int, ...], flat: list[float], before: Any, rate: float,
          dt: float) -> str:
    if before is None or np.shape(before) != shape:
        return ""
    old = np.ravel(before).tolist()
    n = shape[-1] if shape else 1
    limit = rate * dt
    for i in range(0, len(flat), n):
        sq = 0.0
        for j in range(i, i + n):
            d = flat[j] - old[j]
            sq += d * d
        if sq > limit * limit:
            step = math.sqrt(sq)
            where = _index(shape[:-1], i // n) if len(shape) > 1 else ""
            return (f"{key}{where} moved {step:.6g} in {dt * 1e3:.3g} ms = {step / dt:.6g}/s, "
                    f"above {rate:g}/s")
    return ""


def _index(shape: tuple[int, ...], flat: int) -> str:
    """``[i, j]`` for element ``flat`` of an array of ``shape`` ('' for a scalar)."""
    if not shape:
        return ""
    return "[" + ", ".join(str(int(i)) for i in np.unravel_index(flat, shape)) + "]"
