"""Immutable values exchanged between the engine and plugins.

Conventions (DESIGN.md §5): SI units; time in integer nanoseconds; quaternions
``[w, x, y, z]``; twists ``[ω, v]`` (angular first) in the robot base frame ``B`` unless
stated; the wrench is the force/torque the environment exerts on the tool, in ``B``.
Arrays inside these dataclasses are treated as read-only by every consumer.
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Mapping
from dataclasses import MISSING, dataclass, field, fields
from typing import Any, TypeVar, dataclass_transform

import numpy as np

_T = TypeVar("_T")


class _Factory:
    """Stands for a default factory in a ``frozen`` signature (shown as dataclasses do)."""

    def __repr__(self) -> str:
        return "<factory>"


@dataclass_transform(frozen_default=True)
def frozen(cls: type[_T]) -> type[_T]:
    """``@dataclass(frozen=True, slots=True)`` with a cheaper ``__init__``.

    The generated ``__init__`` of a frozen dataclass stores each field through
    ``object.__setattr__`` (≈ 0.24 µs a field here); this one calls the slot's own
    descriptor (≈ 0.08 µs), with the same signature, defaults and default factories. The
    tick builds several of these values (a 12-field ``RobotState``, two ``TaskView`` values …)
    every 2 ms. Everything else (frozenness, ``__eq__``, ``replace``, pickling) is the
    dataclass's own.

    Raises:
        TypeError: a field kind this does not cover (keyword-only, ``init=False`` without
            a default) or a ``__post_init__``.
    """
    cls = dataclass(frozen=True, slots=True)(cls)
    if hasattr(cls, "__post_init__"):
        raise TypeError(f"frozen: {cls.__name__} has a __post_init__")
    scope: dict[str, Any] = {"_FACTORY": _Factory()}
    params: list[str] = []
    body: list[str] = []
    for f in fields(cls):  # type: ignore[arg-type]  # a dataclass from here on
        if f.kw_only or not f.init:
            raise TypeError(f"frozen: {cls.__name__}.{f.name} is keyword-only or init=False")
        scope[f"_set_{f.name}"] = getattr(cls, f.name).__set__
        if f.default is not MISSING:
            scope[f"_default_{f.name}"] = f.default
            params.append(f"{f.name}=_default_{f.name}")
        elif f.default_factory is not MISSING:
            scope[f"_factory_{f.name}"] = f.default_factory
            params.append(f"{f.name}=_FACTORY")
            body.append(f" if {f.name} is _FACTORY: {f.name} = _factory_{f.name}()")
        else:
            params.append(f.name)
        body.append(f" _set_{f.name}(self, {f.name})")
    source = f"def __init__(self, {', '.join(params)}):\n" + "\n".join(body or [" pass"])
    exec(source, scope)  # as dataclasses itself builds __init__
    init: Callable[..., None] = scope["__init__"]
    init.__qualname__ = f"{cls.__qualname__}.__init__"
    cls.__init__ = init  # type: ignore[method-assign]
    return cls


class Mode(enum.Enum):
    """States of the mode finite-state machine (DESIGN.md §7)."""

    STANDBY = "STANDBY"
    COARSE = "COARSE"
    FINE = "FINE"
    SINGLE_AXIS = "SINGLE_AXIS"
    CLUTCH = "CLUTCH"
    ROTATION = "ROTATION"
    REPRODUCTION = "REPRODUCTION"


class ModeEvent(enum.Enum):
    """Events that drive the mode FSM; they come from gestures, keys, buttons or the UI."""

    START = "START"
    STOP = "STOP"
    CLUTCH = "CLUTCH"
    REPRODUCE = "REPRODUCE"
    COARSE = "COARSE"
    FINE = "FINE"
    SINGLE_AXIS_HELD = "SINGLE_AXIS_HELD"
    SINGLE_AXIS_RELEASED = "SINGLE_AXIS_RELEASED"
    ROTATION = "ROTATION"
    GRIPPER_OPEN = "GRIPPER_OPEN"
    GRIPPER_CLOSE = "GRIPPER_CLOSE"


class Status(enum.IntEnum):
    """Safety governor status codes (DESIGN.md §6), ordered by severity."""

    OK = 0
    WORKSPACE_BOUND = 1
    JOINT_BOUND = 2
    DECEL_SINGULARITY = 3
    FORCE_GATED = 4
    HALT_SINGULARITY = 5
    STALE_INPUT = 6
    INVALID_INPUT = 7
    FORCE_STOP = 8
    ESTOP = 9
    PLUGIN_FAULT = 10
    ROBOT_FAULT = 11
    """The robot's own controller stopped it (``RobotState.robot_fault`` says why)."""


LATCHING = frozenset({Status.FORCE_STOP, Status.ESTOP, Status.PLUGIN_FAULT, Status.ROBOT_FAULT})
"""Codes that latch: only an explicit operator recover clears them."""


@frozen
class GestureReading:
    """The left-hand classifier's view of one frame.

    Attributes:
        label: gesture id 1..10, or 0 when rejected.
        name: gesture name ("" when rejected).
        log_likelihood: best log-likelihood over gestures (nats).
        p0: the rejection threshold (nats).
        debounce: consecutive frames the current label has held.
        debounce_frames: frames needed before the label acts.
    """

    label: int
    name: str
    log_likelihood: float
    p0: float
    debounce: int
    debounce_frames: int


@frozen
class Sample:
    """The newest reading of one input source.

    Attributes:
        t_ns: acquisition time (engine clock, ns).
        source: the source instance's role name in the profile (e.g. ``"arm"``).
        kind: payload family: ``"imu"``, ``"hands"``, ``"keys"``, ``"eef"`` (desired EEF
            motion from an oracle or script), ``"twist"``.
        values: named arrays; each kind documents its keys, units and frames.
        events: mode events carried by this sample (debounced gestures, buttons, keys).
        valid: False when the source saw a bad reading at its edge (then ``reason``).
        reason: why the sample is invalid ("" when valid).
        gesture: the left-hand classification, when the source classifies gestures.
        motion: True when the sample carries operator motion (its age drives STALE_INPUT);
            False for command-only sources such as a button.
    """

    t_ns: int
    source: str
    kind: str
    values: Mapping[str, np.ndarray] = field(default_factory=dict)
    events: tuple[ModeEvent, ...] = ()
    valid: bool = True
    reason: str = ""
    gesture: GestureReading | None = None
    motion: bool = True


@frozen
class Command:
    """What a mapper asks of the robot for one tick.

    Attributes:
        twist: desired EEF twist ``[ω, v]`` at the TCP, expressed in ``B`` (rad/s, m/s).
        gripper: desired gripper closure, 0 = fully open .. 1 = fully closed; None = keep.
        reanchor: True when the mapper re-anchored its origins this tick (never a jump).
    """

    twist: np.ndarray
    gripper: float | None = None
    reanchor: bool = False

    @staticmethod
    def hold(gripper: float | None = None) -> Command:
        """A zero-twist command."""
        return Command(np.zeros(6), gripper)


@frozen
class Limits:
    """Static limits a backend declares.

    Attributes:
        q_min, q_max: joint position limits (rad), shape (n,); empty for a bare EEF.
        qd_max: joint speed limits (rad/s), shape (n,).
        workspace_min, workspace_max: the EEF workspace box corners in ``B`` (m), (3,).
    """

    q_min: np.ndarray
    q_max: np.ndarray
    qd_max: np.ndarray
    workspace_min: np.ndarray
    workspace_max: np.ndarray


@frozen
class RobotState:
    """The backend's state after a step.

    Attributes:
        t_ns: simulation / robot time (ns).
        q, qd: joint positions (rad) and velocities (rad/s), shape (n,).
        eef: TCP pose in ``B``, (4, 4) homogeneous transform.
        eef_twist: measured TCP twist ``[ω, v]`` in ``B`` (rad/s, m/s).
        jacobian: TCP Jacobian mapping qd to ``[ω, v]`` in ``B``, (6, n); None without arm.
        force, torque: wrench the environment exerts on the tool, in ``B`` (N, N·m).
        gripper: gripper opening (m); 0 closed.
        objects: task object poses in ``B``: name -> (7,) ``[x, y, z, qw, qx, qy, qz]``.
        contacts: contact pairs this step, e.g. ``("robot", "object")``, ``("object", "table")``.
        fault: non-empty when the backend detected a fault (MuJoCo warning, NaN state).
        robot_fault: non-empty while the robot's own controller holds the arm stopped (a
            protective or emergency stop, a lost link, a stopped program), in the
            controller's words; it latches ROBOT_FAULT, and a recover re-latches it while
            the controller still reports it.
    """

    t_ns: int
    q: np.ndarray
    qd: np.ndarray
    eef: np.ndarray
    eef_twist: np.ndarray
    jacobian: np.ndarray | None
    force: np.ndarray
    torque: np.ndarray
    gripper: float
    objects: Mapping[str, np.ndarray] = field(default_factory=dict)
    contacts: frozenset[tuple[str, str]] = frozenset()
    fault: str = ""
    robot_fault: str = ""

    @property
    def position(self) -> np.ndarray:
        """TCP position in ``B`` (m)."""
        return self.eef[:3, 3]


@frozen
class Shape:
    """One piece of scene geometry, fixed in a frame (what a backend's ``scene()`` lists).

    Attributes:
        name: unique within the scene (e.g. the MJCF geom's name).
        frame: the frame it moves with: a link of ``RobotBackend.frames``, an object of
            ``RobotState.objects``, ``"tool"`` (the TCP) or ``"base"`` (``B``).
        kind: ``"box"`` | ``"sphere"`` | ``"cylinder"`` (along its z) | ``"capsule"``
            (along its z) | ``"mesh"``.
        pose: (4, 4) pose of the shape's centre in ``frame``.
        size: (3,) full extents (m): box x, y, z; sphere and cylinder diameters x, y and
            the cylinder's height z; capsule diameter, diameter, length between the caps'
            centres. Unused for a mesh.
        rgba: colour, each 0..1.
        vertices: a mesh's (n, 3) vertices in the shape's frame (m); None otherwise.
        triangles: a mesh's (m, 3) vertex indices; None otherwise.
    """

    name: str
    frame: str
    kind: str
    pose: np.ndarray
    size: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rgba: tuple[float, float, float, float] = (0.7, 0.7, 0.7, 1.0)
    vertices: np.ndarray | None = None
    triangles: np.ndarray | None = None


SHAPE_KINDS = ("box", "sphere", "cylinder", "capsule", "mesh")
"""The kinds of ``Shape``."""


@frozen
class TaskSetup:
    """Initial object poses a task asks the backend to place (``B``, ``[x,y,z,qw,qx,qy,qz]``)."""

    objects: Mapping[str, np.ndarray] = field(default_factory=dict)


@frozen
class TaskView:
    """What a person at the table could see: positions in ``B`` (m).

    Attributes:
        t_ns: time of the view.
        eef: the TCP position.
        gripper: gripper opening (m).
        objects: visible object positions, name -> (3,).
        goals: goal areas, name -> (4,) ``[x, y, z, radius]``.
        targets: task waypoints a person would aim at (e.g. circle centre), name -> (3,).
        phase: the task phase a person would know they are in.
        grasped: True when the gripper visibly holds the object.
        force: the felt / displayed contact force in ``B`` (N).
        mode: the mode the operator sees on the console.
        scales: the scale factors shown on the console (e.g. ``eps_a``, ``eps_l``, ``s``).
        safety: the governor status shown on the console.
        trial: the trial number shown on the console (0 before the first); a new number
            is a new trial's scene, the task reset and the robot homed.
    """

    t_ns: int
    eef: np.ndarray
    gripper: float
    objects: Mapping[str, np.ndarray] = field(default_factory=dict)
    goals: Mapping[str, np.ndarray] = field(default_factory=dict)
    targets: Mapping[str, np.ndarray] = field(default_factory=dict)
    phase: str = ""
    grasped: bool = False
    force: np.ndarray = field(default_factory=lambda: np.zeros(3))
    mode: str = "STANDBY"
    scales: Mapping[str, float] = field(default_factory=dict)
    safety: Status = Status.OK
    trial: int = 0

    def on_console(self, mode: str, scales: Mapping[str, float], safety: Status,
                   trial: int = 0) -> TaskView:
        """This view with what the console shows filled in (the engine's, every tick;
        ``dataclasses.replace`` costs twice as much)."""
        return TaskView(self.t_ns, self.eef, self.gripper, self.objects, self.goals,
                        self.targets, self.phase, self.grasped, self.force, mode, scales, safety,
                        trial)


@frozen
class TaskStatus:
    """A task's verdict after a tick: ``done`` ends the trial; ``success`` None until done."""

    phase: str
    done: bool = False
    success: bool | None = None


@frozen
class TrialResult:
    """One trial's score (the paper's Table 6 columns plus peg-in-hole figures).

    Attributes:
        task: task plugin name.
        success: None when the task has no end.
        touch_violations: picking-touch contact episodes (count).
        boundary_violation: object at rest not fully inside the goal.
        total_time_s: first motion to release at rest (s); None if never.
        max_force_n: largest contact force magnitude seen (N).
        time_over_threshold_s: time with |F| above f_threshold (s).
        force_stops: FORCE_STOP latches during the trial.
        phases: phase name -> duration (s).
        metrics: further task-specific figures (e.g. size_ratio, shape_ratio).
    """

    task: str
    success: bool | None = None
    touch_violations: int = 0
    boundary_violation: bool = False
    total_time_s: float | None = None
    max_force_n: float = 0.0
    time_over_threshold_s: float = 0.0
    force_stops: int = 0
    phases: Mapping[str, float] = field(default_factory=dict)
    metrics: Mapping[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict:
        """JSON-ready dict."""
        return {
            "task": self.task,
            "success": self.success,
            "touch_violations": self.touch_violations,
            "boundary_violation": self.boundary_violation,
            "total_time_s": self.total_time_s,
            "max_force_n": self.max_force_n,
            "time_over_threshold_s": self.time_over_threshold_s,
            "force_stops": self.force_stops,
            "phases": dict(self.phases),
            "metrics": dict(self.metrics),
        }


@frozen
class SourceHealth:
    """Health of one input source, shown in the status panel.

    Attributes:
        name: role name in the profile. rate_hz: measured sample rate.
        age_s: age of the newest sample (s), inf when none. drops: samples lost or rejected.
        connected: device / peer reachable. error: last problem ("" when none).
        note: what a source adds for the operator (service version, device state, clock
            quality, hints; "" when none), shown beside its row when there is no error.
    """

    name: str
    rate_hz: float = 0.0
    age_s: float = float("inf")
    drops: int = 0
    connected: bool = True
    error: str = ""
    note: str = ""


LOG_ORIGINS = ("key", "gesture", "governor", "engine", "device", "recording")
"""Where a log line came from: an operator key, a gesture, the safety governor, the engine
itself, an input device, the recording."""


@frozen
class LogLine:
    """One line of the session's log (``Snapshot.log``).

    Attributes:
        seq: its number in the session (from 1; a line rewritten in place keeps it).
        t_s: session time (s since the first tick). origin: one of ``LOG_ORIGINS``.
        text: the full message.
    """

    seq: int
    t_s: float
    origin: str
    text: str


@frozen
class SafetyStatus:
    """The governor's verdict for one tick.

    Attributes:
        code: the most severe active code.
        active: every code that acted this tick.
        latched: latched codes (cleared only by recover).
        message: a short human-readable reason for ``code``.
    """

    code: Status = Status.OK
    active: frozenset[Status] = frozenset()
    latched: frozenset[Status] = frozenset()
    message: str = ""


@frozen
class DeadlineMiss:
    """One real-time period that ended past its deadline, split into where its time went.

    Attributes:
        t_ns: ``time.monotonic_ns()`` when the period's work ended (the system-wide
            monotonic clock, comparable with other processes' timestamps).
        late_us: how far past the deadline it ended (µs).
        woke_us: how late after the period's start the tick began (µs): a late wake-up
            (the OS, or the previous period's overrun).
        tick_us: the tick's own cost (µs). between_us: the work after it (µs): snapshot
            publish, operator commands.
    """

    t_ns: int
    late_us: float
    woke_us: float
    tick_us: float
    between_us: float


@frozen
class Feedback:
    """What a feedback sink rendered: per-axis vibration frequency (Hz) for x, y, z of ``B``."""

    vibration_hz: tuple[float, float, float] = (0.0, 0.0, 0.0)


@frozen
class Snapshot:
    """Immutable state published to the UI at ~30 Hz (plain data, picklable).

    Attributes:
        t_ns: engine time. mode: FSM state name. safety: governor status.
        gesture: latest gesture reading (None for schemes without gestures).
        scales: active scale factors by name, in display order (e.g. eps_a, eps_l or s).
        scale_specs: the mapper's ``console.ScaleSpec`` declarations of them.
        force, torque: wrench in ``B`` (N, N·m). force_peak: the largest |Fx|, |Fy|, |Fz|
        and |F| of the last 2 s of engine time (N). vibration_hz: the first feedback sink's
        output per axis (Hz). feedback: every sink's output by role, in profile order.
        eef: TCP position (m). target: the operator's commanded target position, if any.
        objects: object positions (m). goals: goal areas ``[x, y, z, r]``.
        sources: per-source health. source_names: role -> the source's declared
        ``display_name`` (only sources that declare one). tick_p99_us: recent tick p99 (µs).
        rejected: samples the engine rejected (INVALID_INPUT) per source role, for the
            roles that had any.
        deadline_misses: missed deadlines so far. ticks: ticks so far.
        recent_misses: the newest missed deadlines, oldest first (``DeadlineMiss``).
        trial: trial number (0 before the first). trial_running: a trial is in progress.
        results: finished trials of this session, in order, with their scale label.
        events: the newest safety / mode events (text, newest last).
        log: the same events as ``LogLine``s (time, origin), newest last.
        recording: recording path and size in bytes ("" / 0 when not recording).
        live: the Foxglove live stream: its URL and client count, or why it did not
            start ("" when not streaming).
        profile: the profile name. keyboard: keyboard driving on.
        workspace: the backend's workspace box (low, high corners in B, m), if any.
    """

    t_ns: int = 0
    mode: str = "STANDBY"
    safety: SafetyStatus = field(default_factory=SafetyStatus)
    gesture: GestureReading | None = None
    scales: tuple[tuple[str, float], ...] = ()
    scale_specs: tuple[Any, ...] = ()
    force: tuple[float, float, float] = (0.0, 0.0, 0.0)
    torque: tuple[float, float, float] = (0.0, 0.0, 0.0)
    force_peak: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    vibration_hz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    feedback: tuple[tuple[str, tuple[float, float, float]], ...] = ()
    eef: tuple[float, float, float] = (0.0, 0.0, 0.0)
    target: tuple[float, float, float] | None = None
    objects: tuple[tuple[str, tuple[float, float, float]], ...] = ()
    goals: tuple[tuple[str, tuple[float, float, float, float]], ...] = ()
    sources: tuple[SourceHealth, ...] = ()
    source_names: tuple[tuple[str, str], ...] = ()
    rejected: tuple[tuple[str, int], ...] = ()
    tick_p99_us: float = 0.0
    deadline_misses: int = 0
    recent_misses: tuple[DeadlineMiss, ...] = ()
    ticks: int = 0
    trial: int = 0
    trial_running: bool = False
    results: tuple[tuple[str, TrialResult], ...] = ()
    events: tuple[str, ...] = ()
    log: tuple[LogLine, ...] = ()
    recording: str = ""
    recording_bytes: int = 0
    live: str = ""
    profile: str = ""
    keyboard: bool = False
    workspace: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    f_threshold_n: float = 40.0
    f_max_n: float = 70.0

