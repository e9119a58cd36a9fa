"""Small plugins that misbehave on purpose (loaded with ``--plugins-dir``, as a user would).

Every plugin takes ``method`` (which of its methods misbehaves), ``how`` (``raise``: a
RuntimeError; ``exit``: ``SystemExit``; ``interrupt``: ``KeyboardInterrupt``; ``type``: a
value of the wrong type) and ``at`` (the call of that method that misbehaves, 1 = the
first; the constructor misbehaves when ``method = "init"``). ``bad-source`` also sends bad
*values* (``values``: ``nan``, ``huge``, ``shape``, ``outside``, ``marked``) from
``at_s`` for ``for_s`` seconds of engine time after its first read; ``bad-mapper``
commands ``twist``.
``jumpy`` wraps a registered source and moves one value by ``offset`` between ``at_s`` and
``at_s + for_s`` (a tracking jump), or scales it (a quaternion glitch).
"""

from __future__ import annotations

import json

import numpy as np

from console import (
    Command,
    Feedback,
    FeedbackSink,
    InputSource,
    Limits,
    Mapper,
    ModeEvent,
    Option,
    RobotBackend,
    RobotState,
    Sample,
    SampleBounds,
    SourceHealth,
    Task,
    TaskSetup,
    TaskStatus,
    TaskView,
    TrialResult,
    hookimpl,
)

HOWS = ("raise", "exit", "interrupt", "type")


def _options(*extra: Option) -> tuple[Option, ...]:
    return (Option("method", "str", "", "the method that misbehaves ('' = none)"),
            Option("how", "str", "raise", "raise | exit | interrupt | type", choices=HOWS),
            Option("at", "int", 20, "the call that misbehaves (1 = the first)", min=1),
            *extra)


class _Bad:
    """The misbehaviour shared by every bad plugin."""

    opts: dict

    def _init_bad(self) -> None:
        self._calls: dict[str, int] = {}
        if self.opts["method"] == "init":
            self._act("init")

    def _act(self, method: str, value: object = None) -> object:
        """``value``, unless ``method`` is the one to misbehave at this call."""
        if self.opts["method"] != method:
            return value
        n = self._calls[method] = self._calls.get(method, 0) + 1
        if n != self.opts["at"] and method != "init":
            return value
        how = self.opts["how"]
        if how == "raise":
            raise RuntimeError(f"boom in {method}")
        if how == "exit":
            raise SystemExit(7)
        if how == "interrupt":
            raise KeyboardInterrupt
        return "not what you asked for"


class BadSource(_Bad, InputSource):
    name = "bad-source"
    description = "sends a +x twist of 0.05 m/s; misbehaves on purpose"
    kind = "eef"
    bounds = SampleBounds(ranges={"twist": (-1.0, 1.0)}, shapes={"twist": (6,)})
    options = _options(
        Option("values", "str", "", "bad values: nan | huge | shape | outside | marked"),
        Option("at_s", "float", 0.2, "bad values from this engine time (s)", min=0.0),
        Option("for_s", "float", 0.05, "bad values for this long (s)", min=0.0))

    def __init__(self, options=None, context=None) -> None:
        super().__init__(options, context)
        self._init_bad()
        self._first = True

    def open(self) -> None:
        self._act("open")

    def close(self) -> None:
        self._act("close")

    def wants_view(self, now_ns: int) -> bool:
        return self._act("wants_view", True)

    def observe(self, state, view) -> None:
        self._act("observe")

    def read(self, now_ns: int):
        twist = np.array([0.0, 0.0, 0.0, 0.05, 0.0, 0.0])
        valid, reason = True, ""
        if self._first:
            self._t0 = now_ns  # times are from the first read (real time: a monotonic clock)
        t = (now_ns - self._t0) * 1e-9
        how = self.opts["values"]
        if how and self.opts["at_s"] <= t < self.opts["at_s"] + self.opts["for_s"]:
            if how == "nan":
                twist[3] = np.nan
            elif how == "huge":
                twist[3] = 1e30
            elif how == "shape":
                twist = twist[:5]
            elif how == "outside":
                twist[3] = 2.0
            elif how == "marked":
                valid, reason = False, "the sensor says no"
        events = (ModeEvent.START,) if self._first else ()
        self._first = False
        return self._act("read", Sample(now_ns, self.context.role, "eef", {"twist": twist},
                                        events, valid, reason))

    def health(self, now_ns: int):
        return self._act("health", SourceHealth(self.context.role, 500.0, 0.0))


class BadMapper(_Bad, Mapper):
    name = "bad-mapper"
    description = "forwards the eef twist, or commands its own; misbehaves on purpose"
    options = _options(Option("twist", "floats", [], "command this twist instead ([] = "
                                                   "forward the source's)"),
                       Option("from_call", "int", 0, "command `twist` from this map() call "
                              "on (0 = always)", min=0))

    def __init__(self, options=None, context=None) -> None:
        super().__init__(options, context)
        self._init_bad()
        self.maps = 0
        self.resets = 0

    def reset(self, state) -> None:
        self.resets += 1
        self._act("reset")

    def map(self, samples, mode, state, dt):
        self.maps += 1
        own = self.opts["twist"]
        if own and self.maps >= self.opts["from_call"]:
            cmd = Command(np.array(own, dtype=float))
        else:
            s = next((s for s in samples.values() if s.kind == "eef"), None)
            cmd = Command(np.asarray(s.values["twist"], float)) if s is not None else \
                Command.hold()
        return self._act("map", cmd)

    def scales(self):
        return self._act("scales", {"scale": 1.0})

    def scale_label(self):
        return self._act("scale_label", "1")


class BadTask(_Bad, Task):
    name = "bad-task"
    description = "no goal; misbehaves on purpose"
    options = _options()

    def __init__(self, options=None, context=None) -> None:
        super().__init__(options, context)
        self._init_bad()

    def reset(self, rng):
        return self._act("reset", TaskSetup())

    def update(self, state, safety, events):
        return self._act("update", TaskStatus("free"))

    def result(self):
        return self._act("result", TrialResult(self.name, True))

    def view(self, state):
        return self._act("view", TaskView(state.t_ns, state.position.copy(), state.gripper))


class BadSink(_Bad, FeedbackSink):
    name = "bad-sink"
    description = "renders nothing; misbehaves on purpose"
    options = _options()

    def __init__(self, options=None, context=None) -> None:
        super().__init__(options, context)
        self._init_bad()

    def open(self) -> None:
        self._act("open")

    def close(self) -> None:
        self._act("close")

    def feed(self, force, torque, safety):
        return self._act("feed", Feedback((1.0, 2.0, 3.0)))


class BadBackend(_Bad, RobotBackend):
    """A bare EEF point that integrates the commanded linear velocity."""

    name = "bad-point"
    description = "a point robot; misbehaves on purpose"
    options = _options()

    def __init__(self, options=None, context=None) -> None:
        super().__init__(options, context)
        self._init_bad()
        self._p = np.array([0.4, 0.0, 0.3])
        self._v = np.zeros(3)
        self._t = 0

    def open(self) -> None:
        self._act("open")

    def close(self) -> None:
        self._act("close")

    def limits(self):
        e = np.zeros(0)
        return self._act("limits", Limits(e, e, e, np.array([-1.0, -1.0, 0.0]),
                                          np.array([1.0, 1.0, 1.0])))

    def home(self, setup):
        self._p = np.array([0.4, 0.0, 0.3])
        return self._act("home", self._state())

    def send(self, command) -> None:
        self._act("send")
        self._v = np.asarray(command.twist[3:], float)

    def hold(self) -> None:
        self._act("hold")
        self._v = np.zeros(3)

    def step(self, dt) -> None:
        self._act("step")
        self._p = self._p + self._v * dt
        self._t += int(dt * 1e9)

    def state(self):
        return self._act("state", self._state())

    def _state(self) -> RobotState:
        eef = np.eye(4)
        eef[:3, 3] = self._p
        e = np.zeros(0)
        return RobotState(self._t, e, e, eef, np.concatenate([np.zeros(3), self._v]), None,
                          np.zeros(3), np.zeros(3), 0.0)


class Jumpy(InputSource):
    """Another registered source, with one value glitched for a while."""

    name = "jumpy"
    description = "wraps a source; moves (or scales) one value for a while"
    kind = "hands"
    options = (Option("inner", "str", "leap-sim", "the registered source wrapped"),
               Option("inner_options", "str", "{}", "its options (JSON)"),
               Option("key", "str", "right_palm", "the value glitched"),
               Option("offset", "floats", [], "added to the value (its units)"),
               Option("scale", "float", 1.0, "multiplies the value (1 = not)"),
               Option("row", "int", -1, "only this row of the value (-1 = all)", min=-1),
               Option("at_s", "float", 5.0, "the glitch starts (engine time, s)", min=0.0),
               Option("for_s", "float", 0.5, "the glitch lasts (s)", min=0.0))

    def __init__(self, options=None, context=None) -> None:
        super().__init__(options, context)
        from console.plugins import registry

        cls = registry().get("input", self.opts["inner"])
        self.inner = cls(json.loads(self.opts["inner_options"]), context)
        self.kind = cls.kind
        self.bounds = cls.bounds
        self.glitched: list[int] = []  # engine times (ns) of the samples glitched

    def open(self) -> None:
        self.inner.open()

    def close(self) -> None:
        self.inner.close()

    def wants_view(self, now_ns):
        return self.inner.wants_view(now_ns)

    def observe(self, state, view) -> None:
        self.inner.observe(state, view)

    def health(self, now_ns):
        return self.inner.health(now_ns)

    def read(self, now_ns):
        sample = self.inner.read(now_ns)
        t = now_ns * 1e-9
        key = self.opts["key"]
        if sample is None or not self.opts["at_s"] <= t < self.opts["at_s"] + self.opts["for_s"]:
            return sample
        if key not in sample.values:
            return sample
        value = np.array(sample.values[key], dtype=float)
        part = value if self.opts["row"] < 0 else value[self.opts["row"]]
        part *= self.opts["scale"]
        if self.opts["offset"]:
            part += np.array(self.opts["offset"], dtype=float)
        self.glitched.append(now_ns)
        values = {**sample.values, key: value}
        return Sample(sample.t_ns, sample.source, sample.kind, values, sample.events,
                      sample.valid, sample.reason, sample.gesture, sample.motion)


@hookimpl
def register_input_sources(register):
    register(BadSource)
    register(Jumpy)


@hookimpl
def register_mappers(register):
    register(BadMapper)


@hookimpl
def register_tasks(register):
    register(BadTask)


@hookimpl
def register_feedback_sinks(register):
    register(BadSink)


@hookimpl
def register_robot_backends(register):
    register(BadBackend)


@hookimpl
def session_started(session):
    if session.profile.name == "observer-raises-at-start":
        raise RuntimeError("an observer that fails")


@hookimpl
def session_finished(session, results):
    if session.profile.name == "observer-exits-at-finish":
        raise SystemExit(9)
