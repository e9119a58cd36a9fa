"""The guard around every call into plugin code (DESIGN.md §6, PLUGIN_FAULT).

A plugin is named in every fault line as ``<kind> [<role>] <plugin>: <method>()``
(``label``): the kind, the profile role when it differs from the kind, the registered name.
Anything a plugin raises, ``BaseException`` included (a ``SystemExit`` or
``KeyboardInterrupt`` of its own), is the plugin's fault; only a ``KeyboardInterrupt`` that a
real SIGINT raised while the call ran (``SignalMark`` counts them) is the engine's own
shutdown and passes through.
"""

from __future__ import annotations

import dataclasses
import math
import signal
import threading
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from console.errors import ConsoleError, PluginError
from console.interfaces import InputSource
from console.profiles import PluginSpec
from console.types import Sample, Status, TrialResult

_signals = [0]
"""Real SIGINTs delivered since the process started (while a ``SignalMark`` was on)."""


def signals_seen() -> int:
    """How many real SIGINTs ``SignalMark`` has seen (compare before and after a call)."""
    return _signals[0]


def is_shutdown(exc: BaseException, signals_before: int) -> bool:
    """True when ``exc`` is the engine's shutdown, not the plugin's: a KeyboardInterrupt
    raised by a SIGINT that arrived after ``signals_before`` was read."""
    return isinstance(exc, KeyboardInterrupt) and _signals[0] != signals_before


class SignalMark:
    """While on, a real SIGINT is counted before the handler that was in place runs (the
    default raises KeyboardInterrupt). Only the main thread may change handlers; elsewhere
    (an inline engine's thread) nothing changes."""

    def __init__(self) -> None:
        self._previous: Any = None
        self._on = False

    def on(self) -> None:
        if self._on or threading.current_thread() is not threading.main_thread():
            return
        previous = signal.getsignal(signal.SIGINT)
        if not callable(previous):  # SIG_IGN / SIG_DFL: no Python exception to tell apart
            return

        def mark(signum: int, frame: Any) -> None:
            _signals[0] += 1
            previous(signum, frame)

        self._previous = previous
        signal.signal(signal.SIGINT, mark)
        self._on = True

    def off(self) -> None:
        if self._on:
            signal.signal(signal.SIGINT, self._previous)
            self._on = False


def label(kind: str, role: str, plugin: Any) -> str:
    """``"mapper faulty"``, ``"input arm imu-sim"``: who a fault line blames."""
    name = getattr(plugin, "name", "") or getattr(type(plugin), "__name__", "?")
    return f"{kind} {name}" if role in ("", kind) else f"{kind} {role} {name}"


def raised(exc: BaseException) -> str:
    """``"raised RuntimeError: boom"`` (the message cut to one line)."""
    text = str(exc).strip().splitlines()
    return f"raised {type(exc).__name__}" + (f": {text[0]}" if text and text[0] else "")


def wrong_type(value: Any, expected: type | tuple[type, ...]) -> str:
    """``"returned str, not a TaskStatus"``."""
    names = " or ".join(t.__name__ for t in (expected if isinstance(expected, tuple)
                                             else (expected,)))
    return f"returned {type(value).__name__}, not a {names}"


def construct(cls: type, kind: str, role: str, options: Mapping[str, Any],
              context: Any) -> Any:
    """``cls(options, context)``; anything it raises is one line naming plugin and role.

    Raises:
        PluginError: the constructor raised (a real SIGINT's KeyboardInterrupt passes).
    """
    before = signals_seen()
    try:
        return cls(options, context)
    except BaseException as exc:
        if is_shutdown(exc, before):
            raise
        who = label(kind, role, cls)
        raise PluginError(f"{who}: constructor {raised(exc)}") from exc


def call_hooks(pm: Any, hook: str, on_fault: Callable[[str], None], **kwargs: Any) -> None:
    """Call every implementation of the observer ``hook`` (pluggy's order), each guarded:
    one that raises is reported through ``on_fault`` (naming its plugin) and the others
    still run."""
    if pm is None:
        return
    for impl in reversed(getattr(pm.hook, hook).get_hookimpls()):  # pluggy calls LIFO
        before = signals_seen()
        try:
            impl.function(**{k: v for k, v in kwargs.items() if k in impl.argnames})
        except BaseException as exc:
            if is_shutdown(exc, before):
                raise
            on_fault(f"observer {impl.plugin_name}: {hook}() {raised(exc)}")


class Guarded:
    """``Session``'s plugin calls outside the tick's ``_call`` (a part of ``Session``):
    opening, observers, closing, the mapper's scales, implausible commands and samples."""

    # the Session's state these use
    _who: dict[int, str]
    profile: Any
    registry: Any
    backend: Any
    mapper: Any
    governor: Any
    state: Any
    events: Any
    latest: dict
    validity: Any
    _call: Any  # Session._call
    _fault: Any  # Session._fault
    _log_event: Any  # Outputs._log_event
    task: Any
    keyboard: bool
    _kb: Any
    _reanchor: bool
    _input_names: dict[str, str]
    _make: Any  # Session._make

    def _setup(self, plugin: Any, fn: Callable, *args: Any,
               expect: type | None = None) -> Any:
        """A plugin call while the session opens: what it raises (or a wrong type) is one
        line naming plugin and method, recorded when the recording is open.

        Raises:
            ConsoleError: a device's own error as it is; any other as a ``PluginError``.
        """
        who = self._name(plugin)
        before = signals_seen()
        try:
            out = fn(*args)
        except ConsoleError:
            raise
        except BaseException as exc:
            if is_shutdown(exc, before):
                raise
            why = f"{who}: {fn.__name__}() {raised(exc)}"
            self._log_event("plugin_fault", {"reason": why})
            raise PluginError(why) from exc
        if expect is not None and not isinstance(out, expect):
            why = f"{who}: {fn.__name__}() {wrong_type(out, expect)}"
            self._log_event("plugin_fault", {"reason": why})
            raise PluginError(why)
        return out

    def _name(self, plugin: Any) -> str:
        """Who ``plugin`` is in fault lines (``guard.label``)."""
        return self._who.get(id(plugin)) or label("plugin", "", plugin)

    def _jacobian(self, q: np.ndarray) -> np.ndarray | None:
        """The backend's Jacobian for the governor's probe, guarded (None when it fails)."""
        jac = self._call(self._name(self.backend), self.backend.jacobian, q)
        return jac if jac is None or isinstance(jac, np.ndarray) else None

    def _hook(self, name: str, **kwargs: Any) -> None:
        """Call an observer hook; one that raises latches PLUGIN_FAULT (recorded while the
        recording is open: not after ``session_finished``'s close), and the other
        observers still run."""
        def fault(why: str) -> None:
            if name != "session_finished":
                self._fault(why)
                return
            self.events.append(f"PLUGIN_FAULT: {why}")
            self.governor.latch(Status.PLUGIN_FAULT, why)

        call_hooks(self.registry.pm, name, fault, **kwargs)

    def _scales(self) -> dict[str, float]:
        """The mapper's ``scales()``, guarded ({} when it fails)."""
        return self._call(self._name(self.mapper), self.mapper.scales, fallback={}, expect=dict)

    def _scale_label(self) -> str:
        """The mapper's ``scale_label()``, guarded ("?" when it fails)."""
        return self._call(self._name(self.mapper), self.mapper.scale_label, fallback="?",
                          expect=str)

    def _implausible(self, who: str, twist: np.ndarray) -> bool:
        """True (and PLUGIN_FAULT latched) when ``twist`` is faster than
        ``safety.implausible_factor`` × the EEF speed limits: garbage, not a command."""
        c = self.profile.safety
        w0, w1, w2, v0, v1, v2 = twist.tolist()
        w, v = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2), math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        k = c.implausible_factor
        for speed, limit, unit, name in ((v, c.max_linear_speed, "m/s", "max_linear_speed"),
                                         (w, c.max_angular_speed, "rad/s",
                                          "max_angular_speed")):
            if speed > k * limit:
                self._fault(f"{who}: map() commanded {speed:.3g} {unit}, above "
                            f"implausible_factor {k:g} × {name} ({k * limit:g} {unit})")
                return True
        return False

    def _judge(self, role: str, src: InputSource, sample: Sample, now_ns: int) -> None:
        """Keep a sample that may drive; count a rejected one (its source's INVALID_INPUT
        episode opens, one event)."""
        why = self.validity.judge(role, sample, src.bounds)
        if not why:
            self.latest[role] = sample
            self.validity.valid_sample(role, now_ns)
            return
        if self.validity.rejected_sample(role, why, now_ns) is not None:
            self._log_event("invalid_input", {"source": role, "reason": why})

    def _set_scale(self, value: tuple[str, float]) -> None:
        name, new = value
        try:
            new = float(new)
        except (TypeError, ValueError):
            self.events.append(f"scale: {new!r} is not a number", "key")
            return
        who = self._name(self.mapper)
        before = signals_seen()
        try:
            self.mapper.set_scale(name, new)
        except ValueError as exc:  # the documented refusal: the operator is told why
            self.events.append(f"scale: {exc}", "key")
            return
        except BaseException as exc:
            if is_shutdown(exc, before):
                raise
            self._fault(f"{who}: set_scale() {raised(exc)}")
            return
        self._call(who, self.mapper.reset, self.state)

    def _close_episodes(self, now_ns: int) -> None:
        """Close the INVALID_INPUT episodes that are due: one event each; re-anchor."""
        for role, ep in self.validity.close_due(now_ns):
            self._reanchor = True
            self.events.append(f"input {role} valid again after {ep.rejected} rejected "
                               f"sample{'s' * (ep.rejected != 1)}: re-anchored", "device")
            self._log_event("input_valid", {"source": role, "rejected": ep.rejected,
                                            "invalid_s": (now_ns - ep.start_ns) * 1e-9})

    def _trial_result(self) -> TrialResult:
        """The task's ``result()``: failed when it fails or a PLUGIN_FAULT is latched."""
        task = self.task
        result = self._call(self._name(task), task.result, expect=TrialResult)
        if result is None:
            result = TrialResult(task=task.name, success=False)
        if self.governor is not None and Status.PLUGIN_FAULT in self.governor.latched \
                and result.success is not False:
            result = dataclasses.replace(result, success=False)
        return result

    def _set_keyboard(self, on: bool) -> None:
        if on and self._kb is None:
            try:
                src = self._make("input", PluginSpec(
                    "keyboard", self._defaults("input", "keyboard")), "keyboard")
                mapper = self._make("mapper", PluginSpec(
                    "passthrough", self._defaults("mapper", "passthrough")), "keyboard")
            except ConsoleError as exc:
                self.events.append(f"keyboard driving: {exc}", "key")
                return
            self._who[id(src)] = self._input_names["keyboard"] = label("input", "keyboard", src)
            self._who[id(mapper)] = label("mapper", "keyboard", mapper)
            self._call(self._name(src), src.open)
            self._kb = (src, mapper)
        self.keyboard = on
        assert self.state is not None
        mapper = self._kb[1] if on and self._kb else self.mapper
        self._call(self._name(mapper), mapper.reset, self.state)
        self.events.append(f"keyboard driving {'on' if on else 'off'}", "key")

    def _defaults(self, kind: str, name: str) -> dict[str, Any]:
        return {o.name: o.default for o in self.registry.get(kind, name).options}


    def _close_plugin(self, plugin: Any) -> None:
        """``plugin.close()``; a failure is an event (and recorded), not a stop."""
        before = signals_seen()
        try:
            plugin.close()
        except BaseException as exc:
            if is_shutdown(exc, before):
                raise
            self.events.append(f"{self._name(plugin)}: close() {raised(exc)}")
            self._log_event("close_failed", {"reason": self.events[-1]})
