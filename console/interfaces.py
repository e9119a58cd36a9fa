"""The abstract bases every plugin class derives from (DESIGN.md §4).

A plugin class declares ``name``, ``description`` and ``options`` as class attributes,
so the console can list and validate it without instantiating anything. The engine
constructs it with the validated options (defaults filled in) and a ``PluginContext``.
Hooks only *register* these classes; the methods below do the work.
"""

from __future__ import annotations

import abc
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from console.plausibility import SampleBounds
from console.scales import ScaleSpec
from console.types import (
    Command,
    Feedback,
    Limits,
    Mode,
    ModeEvent,
    RobotState,
    SafetyStatus,
    Sample,
    Shape,
    SourceHealth,
    TaskSetup,
    TaskStatus,
    TaskView,
    TrialResult,
)


@dataclass(frozen=True)
class Option:
    """One option a plugin accepts.

    Attributes:
        name: the key in the profile section.
        type: ``"float" | "int" | "bool" | "str" | "floats"`` (a list of floats).
        default: the value used when the profile omits the key.
        doc: one line, with the unit.
        min, max: inclusive numeric bounds (None = unbounded); for ``floats``, per element.
        choices: the allowed values for ``str`` options.
        length: the required list length for ``floats`` (None = any).
    """

    name: str
    type: str
    default: Any
    doc: str
    min: float | None = None
    max: float | None = None
    choices: tuple[str, ...] | None = None
    length: int | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description."""
        return {
            "name": self.name,
            "type": self.type,
            "default": self.default,
            "doc": self.doc,
            "min": self.min,
            "max": self.max,
            "choices": list(self.choices) if self.choices else None,
        }


@dataclass(frozen=True)
class PluginContext:
    """What a plugin instance may know about the session.

    Attributes:
        role: the instance's name in the profile (``"arm"`` for ``[input.arm]``; the kind
            otherwise).
        seed: the session seed; derive generators with ``rng()``.
        period_s: the engine tick period (s).
        user_dir: the operator's directory (profiles, calibrations, gesture models).
        profile_name: the profile's name.
        profile: the effective profile (plain dict, defaults filled in), read-only.
        profile_path: the file the profile came from (None when built in code).
        recorded: in a replay, the attachments of the recording replayed (name -> bytes;
            see ``Plugin.attachments``); None in a live session.
    """

    role: str = ""
    seed: int = 0
    period_s: float = 0.002
    user_dir: Path = Path(".")
    profile_name: str = ""
    profile: Mapping[str, Any] = field(default_factory=dict)
    profile_path: Path | None = None
    recorded: Mapping[str, bytes] | None = None

    def rng(self, salt: str = "") -> np.random.Generator:
        """A generator seeded from the session seed, the role and ``salt``."""
        words = [self.seed, *(ord(c) for c in f"{self.role}/{salt}")]
        return np.random.default_rng(words)


class Plugin:
    """Common declarations of every plugin class."""

    name: ClassVar[str] = ""
    description: ClassVar[str] = ""
    options: ClassVar[Sequence[Option]] = ()

    def __init__(self, options: Mapping[str, Any] | None = None,
                 context: PluginContext | None = None) -> None:
        merged = {o.name: o.default for o in self.options}
        merged.update(options or {})
        self.opts: dict[str, Any] = merged
        self.context = context or PluginContext(role=self.name)

    @classmethod
    def validate(cls, options: Mapping[str, Any]) -> list[str]:
        """Problems across options that each passed its own ``Option`` check (``f_min_hz``
        above ``f_max_hz``, a file that is missing): one line each, starting with the
        option it concerns as ``"<option>: why"``, so ``profile check`` reports it at that
        key's line. ``options`` has every default filled in. Runs while a profile is loaded,
        before anything is constructed; nothing is opened. Default: no problems."""
        return []

    def attachments(self) -> dict[str, tuple[str, bytes]]:
        """What the session's recording must carry to replay this plugin (a gesture model,
        a calibration read from the operator's files): name -> (media type, bytes). Asked
        once, when the recording opens. A replay hands the bytes back in
        ``context.recorded``, so it does not depend on the files where it runs."""
        return {}


class InputSource(Plugin, abc.ABC):
    """A device or simulated operator producing samples at its own rate.

    ``read`` never blocks: it returns the newest sample (or None when nothing new
    arrived since the last call). Simulated sources compute their samples from
    ``now_ns`` so headless runs are deterministic.
    """

    kind: ClassVar[str] = ""
    display_name: ClassVar[str] = ""
    """How the dashboard's status panel names this source (e.g. ``"Leap Motion"``);
    "" shows the plugin's ``name``."""
    bounds: ClassVar[SampleBounds | None] = None
    """The physical range of this source's samples (``console.SampleBounds``): per value
    key its range, unit quaternions, the fastest change a person or the device can make,
    and its shape. A sample outside them is a bad reading (INVALID_INPUT for this
    source), never motion; the contract suite checks that the source's own samples pass.
    None: only finiteness is checked."""

    def open(self) -> None:
        """Connect / start. Calling it twice is harmless."""

    def close(self) -> None:
        """Disconnect / stop. Calling it twice is harmless."""

    def __enter__(self) -> InputSource:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @abc.abstractmethod
    def read(self, now_ns: int) -> Sample | None:
        """The newest sample, or None; never blocks."""

    @abc.abstractmethod
    def health(self, now_ns: int) -> SourceHealth:
        """Rate, age of the newest sample, drops, connection."""

    def observe(self, state: RobotState, view: TaskView) -> None:
        """Let a simulated operator see the scene (default: ignore). Called before ``read``
        on every tick where ``wants_view`` is true."""

    def wants_view(self, now_ns: int) -> bool:
        """Whether a simulated operator (a source that overrides ``observe``) looks at the
        scene at ``now_ns``; default every tick. One that samples slower than the tick
        and sees only what its next sample needs may say no in between, and the engine
        builds no task view on ticks where no source looks."""
        return True

    def key(self, key: str, now_ns: int) -> bool:
        """Take a key press from the console (keyboard driving); False if not a key source."""
        return False


class Mapper(Plugin, abc.ABC):
    """Turns samples into EEF commands; owns its mapping origins.

    Origins are re-anchored on ``reset``, on leaving CLUTCH and on every mode change, so
    a command never jumps.
    """

    scale_specs: ClassVar[tuple[ScaleSpec, ...]] = ()
    """The scales ``scales()`` can return, declared (``console.ScaleSpec``: name, label,
    step or ladder, range, default keys): the dashboard's scale keys and scales panel and
    a profile's ``[ui.keys]`` read them. A scale without a spec is shown, never stepped."""

    @abc.abstractmethod
    def reset(self, state: RobotState) -> None:
        """Re-anchor at the robot's current state (after home, recover, reacquire)."""

    @abc.abstractmethod
    def map(self, samples: Mapping[str, Sample], mode: Mode, state: RobotState,
            dt: float) -> Command:
        """The command for this tick from the newest sample of each source (by role)."""

    def scales(self) -> dict[str, float]:
        """Active scale factors in display order (name -> value)."""
        return {}

    def set_scale(self, name: str, value: float) -> None:
        """Change a scale factor at run time; raise ValueError naming the valid ones."""
        raise ValueError(f"{self.name} has no scale {name!r}")

    def scale_label(self) -> str:
        """The scale setting as the scoreboard shows it (e.g. ``"5:4"``)."""
        return ":".join(f"{v:g}" for v in self.scales().values())

    def frames(self) -> Mapping[str, tuple[str, np.ndarray]]:
        """The operator frames the scheme uses, for the recording's ``/tf``: child ->
        (parent, (4, 4) pose of the child in the parent, m). A parent is another of these
        frames, ``"base"`` (``B``) or a frame of the scheme's own (e.g. the IMUs' world
        ``G``), which then roots a tree of its own. Asked on the ticks that record ``/tf``
        (50 Hz); cheap, no I/O. Default: none."""
        return {}


class RobotBackend(Plugin, abc.ABC):
    """A robot: real or simulated. Commands arrive only through the safety governor."""

    requires_device: ClassVar[bool] = False
    """True when the backend drives hardware an option names (no default reaches one): the
    contract suite's ``backend_plugin`` fixture skips it, and its package runs
    ``check_backend(cls, options)`` against its own simulator."""

    def open(self) -> None:
        """Load / connect. Calling it twice is harmless."""

    def close(self) -> None:
        """Release. Calling it twice is harmless."""

    @abc.abstractmethod
    def home(self, setup: TaskSetup) -> RobotState:
        """Move to the home pose, place the task objects, and return the state."""

    @abc.abstractmethod
    def send(self, command: Command) -> None:
        """Set the governed command for the next step."""

    @abc.abstractmethod
    def step(self, dt: float) -> None:
        """Advance by ``dt`` seconds (simulation) or wait for the robot's cycle (real)."""

    @abc.abstractmethod
    def hold(self) -> None:
        """Command zero motion now, and keep it until ``send`` brings a zero twist.

        Safe to call from any thread, also while ``step`` runs in another thread, and
        idempotent: the engine's watchdog calls it from its own thread when the loop hangs,
        so it must not wait for the loop (no lock the loop holds across a step). A
        simulated robot stops at once (no further motion beyond the step under way); a
        real one maps it to its controller's stop with the deceleration it allows (UR
        RTDE: ``speedStop``, then ``servoStop``).
        """

    @abc.abstractmethod
    def state(self) -> RobotState:
        """The state after the last step."""

    @abc.abstractmethod
    def limits(self) -> Limits:
        """Joint and workspace limits."""

    def capabilities(self) -> frozenset[str]:
        """What it can do: ``arm``, ``physics``, ``gripper``, ``force``."""
        return frozenset()

    def open_viewer(self) -> Any:
        """Open a live 3-D view of the robot: an object with ``sync()`` and ``close()``.

        Raises:
            DeviceError: the backend has no viewer, or there is no display.
        """
        from console.errors import DeviceError

        raise DeviceError(f"backend {self.name!r} has no viewer")

    def frames(self, state: RobotState) -> Mapping[str, tuple[str, np.ndarray]]:
        """The arm's link frames at ``state``, from the backend's own kinematics, for the
        recording's ``/tf`` (asked at 50 Hz: cheap, no I/O): name -> (parent, (4, 4) pose
        of the link in ``B``), parents first; a parent is ``"base"`` or an earlier name.
        Listing ``"tool"`` (the TCP, ``state.eef``) hangs it from its parent instead of
        ``base``. Default: none (``/tf`` then holds the tool and the objects only)."""
        return {}

    def scene(self) -> tuple[Shape, ...]:
        """The geometry of the robot and its surroundings (``console.Shape``: primitives
        or meshes, each fixed in a link of ``frames``, an object, ``"tool"`` or
        ``"base"``), for the recording's ``/scene``. Asked after every ``home``; the scene
        is recorded again when it changed. Default: none."""
        return ()

    def jacobian(self, q: np.ndarray) -> np.ndarray | None:
        """The TCP Jacobian (6×n, rows ``[ω, v]`` in ``B``) at ``q``, without moving.

        The governor probes it to tell which way a singularity lies (MoveIt Servo's
        test); None (the default) makes it treat motion either way as toward one.
        """
        return None


class Task(Plugin, abc.ABC):
    """A trial: its setup, its scoring, and what an operator may see."""

    result_fields: ClassVar[tuple[tuple[str, str], ...]] = ()
    """The task's own figures in ``TrialResult.metrics`` (beyond the common fields), as
    (metric key, column heading): ``teleop report``'s scoreboard shows them in this order."""

    @abc.abstractmethod
    def reset(self, rng: np.random.Generator) -> TaskSetup:
        """Start a new trial; return where the objects go (jittered from ``rng``)."""

    @abc.abstractmethod
    def update(self, state: RobotState, safety: SafetyStatus,
               events: Sequence[ModeEvent]) -> TaskStatus:
        """Score one tick."""

    @abc.abstractmethod
    def result(self) -> TrialResult:
        """The trial's score so far."""

    @abc.abstractmethod
    def view(self, state: RobotState) -> TaskView:
        """What a person at the table could see now."""


class FeedbackSink(Plugin, abc.ABC):
    """Renders contact feedback to the operator (vibration, sound, ...)."""

    def open(self) -> None:
        """Start the device. Calling it twice is harmless."""

    def close(self) -> None:
        """Stop the device. Calling it twice is harmless."""

    @abc.abstractmethod
    def feed(self, force: np.ndarray, torque: np.ndarray, safety: SafetyStatus) -> Feedback:
        """Render the wrench (N, N·m in ``B``); return what was rendered."""


KINDS: dict[str, type[Plugin]] = {
    "input": InputSource,
    "mapper": Mapper,
    "backend": RobotBackend,
    "task": Task,
    "feedback": FeedbackSink,
}
"""Plugin kinds by the name used in ``teleop plugins`` and profiles."""
