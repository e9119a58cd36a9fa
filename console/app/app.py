"""The operator console's Textual app (DESIGN §3, §17).

The app never touches a plugin or the robot. It owns an engine *handle*
(``console.engine.start_engine``): it reads the newest immutable ``Snapshot`` at the
profile's ``ui.refresh_hz`` (30 Hz) and sends ``OperatorCommand``s. With the default
``engine="process"`` transport the engine runs in its own OS process, so the dashboard
cannot steal its deadlines (the GIL); ``engine="inline"`` (a thread here) is for tests.

Faults are shown, never hidden: an invalid profile shows every ``FILE:LINE`` problem and
starts nothing; an engine that dies raises a banner within one refresh (≤ 1 s) naming why
and where its recording is; a disconnected or stale source turns its status row red and
the mode panel shows STALE_INPUT (from the governor's status).
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import functools
import os
import sys
import time
from datetime import datetime
from pathlib import Path
from typing import Any

from textual import work
from textual.app import App
from textual.binding import Binding, BindingsMap
from textual.events import Key

from console.app.screens import ConfirmScreen, Dashboard, ProfileErrorsScreen, ProfileListScreen
from console.app.views import format_bytes
from console.app.widgets import LogPanel
from console.engine.commands import CommandKind, OperatorCommand
from console.engine.transport import EngineHandle
from console.errors import ConsoleError, ProfileError
from console.profiles import DEFAULT_KEYS, Profile, list_profiles, load_profile, recordings_dir
from console.scales import ScaleSpec
from console.types import LATCHING, Snapshot

UI_NICENESS = 5
"""How far the dashboard lowers its own CPU priority below the engine process's."""
TERMINAL_CHECK_S = 0.25
"""How often the console checks that its terminal is still there (s)."""
HANGUP_EXIT = 129
"""Exit code after the terminal hung up (128 + SIGHUP, as a shell reports it)."""

BINDING_SPECS: tuple[tuple[str, str, str, bool], ...] = (
    # id, action, footer text, priority
    ("estop", "estop", "E-STOP", True),
    ("recover", "recover", "recover", False),
    ("trial", "trial", "trial", False),
    ("switch_profile", "switch_profile", "profile", False),
    ("clutch", "clutch", "clutch", False),
    ("keyboard", "keyboard", "drive", False),
    ("quit", "quit", "quit", False),
    ("help", "help", "help", False),
    ("log", "log", "log", False),
    ("view", "toggle_view", "log/map", False),
)
"""The dashboard's own bindings; default keys come from ``console.profiles.DEFAULT_KEYS`` and
a profile's ``[ui.keys]`` remaps them by id. E-stop is a priority binding: it acts on every
screen, modals included. The mapper's scale keys (its ``scale_specs``) go in after
``SCALE_KEYS_AFTER``, one group per scale."""
SCALE_KEYS_AFTER = "switch_profile"

DRIVE_SPECS: tuple[tuple[str, str, str], ...] = (
    # key, footer group, footer text: screen directions of the top view (x→ y↑)
    ("left", "x", "x−"), ("right", "x", "x+"),
    ("down", "y", "y−"), ("up", "y", "y+"),
    ("pagedown", "z", "z−"), ("pageup", "z", "z+"),
    ("g", "", "grip"), ("enter", "", "start"),
)
"""The keyboard source's keys, shown in the footer (and sent) while ``k`` is on."""

DRIVE_HELP = {
    "left": "TCP −x: left on the top view", "right": "TCP +x: right on the top view",
    "down": "TCP −y: down on the top view", "up": "TCP +y: up on the top view",
    "pagedown": "TCP −z: down on the side view", "pageup": "TCP +z: up on the side view",
    "g": "open / close the gripper", "enter": "START (leave STANDBY)",
}
"""What each driving key does, for the help screen."""

SHOWN_WHILE_DRIVING = ("trial", "keyboard", "quit", "help")
"""The dashboard keys the footer keeps (after e-stop and the driving keys) while the
keyboard drives; the others still act."""

ACTION_HELP = {
    "estop": "e-stop: latch ESTOP now (works on every screen)",
    "recover": "recover: clear the latches after a yes (the robot stays still)",
    "trial": "start a trial, or stop the running one (shown as stopped)",
    "switch_profile": "switch profile (between trials); the new engine homes the robot",
    "clutch": "clutch: robot still; origins renewed on release",
    "keyboard": "keyboard driving on/off (then the keys below drive the TCP)",
    "help": "this help",
    "log": "the session's full log, scrollable (Esc closes)",
    "toggle_view": "swap the workspace and the log in their shared panel",
    "quit": "quit: hold the robot, close the recording (asks while recording)",
    "command_palette": "command palette: every action by name",
}
"""What each dashboard action does, for the help screen and the command palette."""


def _core_bindings() -> list[Binding]:
    out = [Binding(DEFAULT_KEYS[bid], action, text, id=bid, priority=priority)
           for bid, action, text, priority in BINDING_SPECS]
    out.append(Binding("ctrl+p", "command_palette", "palette", show=False, priority=True))
    groups = {g: Binding.Group(f"{g} ", compact=True) for _, g, _ in DRIVE_SPECS if g}
    # no ids: the keymap moves the bindings it names to the end, these stay first
    out += [Binding(key, f"drive({key!r})", text if not group else group,
                    key_display=PAGE_KEYS.get(key), group=groups.get(group))
            for key, group, text in DRIVE_SPECS]
    return out


PAGE_KEYS = {"pagedown": "⇟", "pageup": "⇞"}
"""How the footer writes the page keys (their names are too long for a compact group)."""


def scale_bindings(specs: tuple[ScaleSpec, ...]) -> list[Binding]:
    """The down / up bindings of every scale that declares keys, grouped per scale."""
    out = []
    for spec in specs:
        group = Binding.Group(f"{spec.label} ", compact=True)  # a space before the next key
        for direction, key in ((-1, spec.key_down), (1, spec.key_up)):
            if key:
                out.append(Binding(key, f"scale({spec.name!r}, {direction})", spec.label,
                                   id=f"{spec.name}_{'down' if direction < 0 else 'up'}",
                                   group=group))
    return out


def default_recording_path(profile: Profile) -> Path:
    """``<recordings dir>/<profile>-<YYYYmmdd-HHMMSS>.mcap`` (local time; see
    ``console.profiles.recordings_dir``)."""
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    return recordings_dir() / f"{profile.name}-{stamp}.mcap"


class TeleopApp(App[int]):
    """The dashboard app; the exit code (``return_code``) is 0, or 2 on an invalid profile.

    Args:
        profile: a ``Profile``, a profile name or path, or None for the embedded default.
        engine: ``"process"`` or ``"inline"`` (a transport for ``start_engine``), or a
            ready engine handle to attach to (embedding).
        seed: session seed. record: MCAP path, True (a new file in the user's
            ``recordings/``) or None / False (no recording).
        viewer: also ask the engine for MuJoCo's passive viewer (see ``console.app.cli``).
        registry: the plugin registry profiles are loaded with (``teleop`` hands down its
            own, so ``--plugins-dir`` reaches the engine); default: entry points only.
    """

    CSS_PATH = "console.tcss"
    TITLE = "teleop console"
    ENABLE_COMMAND_PALETTE = True
    COMMAND_PALETTE_BINDING = "ctrl+p"
    BINDINGS = [*_core_bindings()]  # a list display: typed as App's own BINDINGS

    def __init__(self, profile: Profile | str | Path | None = None, *,
                 engine: str | EngineHandle = "process", seed: int | None = None,
                 record: str | Path | bool | None = None, viewer: bool = False,
                 registry: Any = None, foxglove: tuple[str, int] | None = None) -> None:
        super().__init__()
        self.registry = registry
        self.transport = engine if isinstance(engine, str) else "attached"
        self.handle: EngineHandle | None = None if isinstance(engine, str) else engine
        self.closing: EngineHandle | None = None
        """The engine being closed by ``shutdown_engine`` (the hang-up backstop waits on it)."""
        self.seed = seed
        self.record = record
        self.viewer = viewer
        self.foxglove = foxglove  # (host, port) to stream to Foxglove live, or None
        self.profile: Profile | None = None
        self.profile_source = str(profile) if profile is not None else "default profile"
        self.problems: list[str] = []
        self._bound_driving = False
        self.scale_specs: tuple[ScaleSpec, ...] = ()
        """The profile's mapper's scale declarations (its keys are bound)."""
        self.last: Snapshot | None = None
        self.recordings: list[tuple[str, float, int]] = []
        """Recordings written so far: (path, duration s, finished trials)."""
        self.engine_state = "starting"
        self.started_at = time.monotonic()
        self.first_snapshot_s: float | None = None
        self.polls = 0
        stdin = sys.__stdin__
        self.terminal_fd: int | None = (  # a terminal at start: checked until it hangs up
            stdin.fileno() if stdin is not None and os.isatty(stdin.fileno()) else None)
        """Dashboard refreshes so far (one per poll of the engine)."""
        self.dashboard = Dashboard(id="dashboard")
        self._niced = False
        self._cores = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
        """The console's cores when it started (an engine process is spawned on them)."""
        self._loop_core: int | None = None  # the engine loop's core, chosen at its start
        self._moved = False  # this process's threads were moved off the loop's core
        if self.transport == "process":
            # multiprocessing's resource tracker is spawned with our stderr's descriptor;
            # start it now, before Textual replaces stdio (else every spawn fails later).
            from multiprocessing import resource_tracker

            resource_tracker.ensure_running()
        self._load(profile)

    # ---------------------------------------------------------------- set-up

    def _load(self, profile: Profile | str | Path | None) -> None:
        if isinstance(profile, Profile):
            self.profile = profile
        else:
            try:
                self.profile = load_profile(profile, registry=self.registry)
            except ProfileError as exc:
                self.problems = list(exc.problems)
                return
        self.profile_source = str(self.profile.path or self.profile.name)
        self._bind_profile(self.profile)
        self.sub_title = self.profile.name

    def _bind_profile(self, profile: Profile, driving: bool = False) -> None:
        """The dashboard's bindings with ``profile``'s mapper's scale keys, then its keys.
        ``driving`` (keyboard driving on): the footer shows the driving keys, with e-stop,
        trial, keyboard, quit and help; the other keys still act but leave the footer."""
        self.scale_specs = self._mapper_specs(profile)
        self._bound_driving = driving
        core = _core_bindings()
        at = [b.id for b in core].index(SCALE_KEYS_AFTER) + 1
        bindings = [*core[:at], *scale_bindings(self.scale_specs), *core[at:]]
        if driving:
            first = [b for b in bindings if b.action.startswith("drive(")] + [
                b for b in bindings if b.id == "estop" or b.id in SHOWN_WHILE_DRIVING]
            bindings = first + [dataclasses.replace(b, show=False) for b in bindings
                                if b not in first]
        self._bindings = BindingsMap(bindings)
        self.set_keymap(dict(profile.ui_keys))

    def _mapper_specs(self, profile: Profile) -> tuple[ScaleSpec, ...]:
        """The profile's mapper's scale declarations (none when it is not registered)."""
        from console.errors import PluginError
        from console.plugins import registry

        reg = self.registry or registry(profile.plugins_dir)
        try:
            return tuple(reg.get_mapper(profile.mapper.plugin).scale_specs)
        except PluginError:
            return ()

    def on_mount(self) -> None:
        """Show the dashboard (or the profile's problems) and start the engine."""
        self.push_screen(self.dashboard)
        hz = float(self.profile.ui.get("refresh_hz", 30.0)) if self.profile else 30.0
        self.set_interval(1.0 / hz, self.poll, name="engine-poll")
        if self.terminal_fd is not None:
            self.set_interval(TERMINAL_CHECK_S, self.check_terminal, name="terminal-check")
        if self.problems:
            self.push_screen(ProfileErrorsScreen(self.profile_source, self.problems))
            return
        if self.handle is None:
            # after the first frame: spawning the engine process (its imports, the scene)
            # would compete with the first paint for the CPU
            self.call_after_refresh(self.start_engine)
        else:
            self.engine_state = self.dashboard.engine = "running"

    def recording_path(self) -> Path | None:
        """Where this session records (None: not recording)."""
        if self.record is None or self.record is False or self.profile is None:
            return None
        path = default_recording_path(self.profile) if self.record is True else Path(
            str(self.record))
        return path  # the recorder makes missing folders in the recordings dir only

    @work(thread=True, exclusive=True, group="engine", exit_on_error=False)
    def start_engine(self) -> None:
        """Start the engine off the event loop (a process takes a moment to spawn)."""
        from console.engine.realtime import loop_core
        from console.engine.transport import start_engine

        assert self.profile is not None
        if self._cores:  # this worker thread; the engine process inherits the console's cores
            with contextlib.suppress(OSError):
                os.sched_setaffinity(0, self._cores)
        try:
            # chosen once among the console's cores (the user's TELEOP_RT_CORE, else the
            # quietest) and handed to the engine
            self._loop_core = loop_core(self._cores) if self._cores else None
            kwargs: dict[str, Any] = {}
            if self.viewer:
                kwargs["viewer"] = True
            if self.foxglove:
                kwargs["foxglove"] = self.foxglove
            handle = start_engine(self.profile, transport=self.transport, seed=self.seed,
                                  record=self.recording_path(), core=self._loop_core, **kwargs)
        except ProfileError as exc:
            self.call_from_thread(self.show_problems, list(exc.problems))
            return
        except Exception as exc:  # any failure to start is shown, never swallowed
            why = str(exc) if isinstance(exc, ConsoleError) else f"{type(exc).__name__}: {exc}"
            self.call_from_thread(self.engine_died, f"engine failed to start: {why}")
            return
        self.call_from_thread(self.attach, handle)

    def attach(self, handle: EngineHandle) -> None:
        """Start reading from ``handle``; the UI yields the CPU to an engine process."""
        self.handle = handle
        self.engine_state = self.dashboard.engine = "running"
        if self.transport != "process":
            return
        # Drawing must never cost the 500 Hz loop a deadline (DESIGN §3): the engine process
        # is already spawned at the normal priority on the console's cores; the UI steps
        # back, and every thread and child process of it (Textual's writer and input
        # threads, workers, multiprocessing's helpers) leaves the engine's core.
        from console.engine.realtime import move_tasks

        with contextlib.suppress(OSError, AttributeError):
            if not self._niced:
                self._niced = True
                os.nice(UI_NICENESS)
            loop = self._loop_core
            if len(self._cores) >= 2 and loop is not None:  # the engine's loop takes it
                engine = getattr(getattr(handle, "process", None), "pid", None)
                move_tasks({c for c in self._cores if c != loop}, spare={engine} if engine else ())
                self._moved = True

    def show_problems(self, problems: list[str]) -> None:
        """The profile is invalid: list the problems; nothing runs."""
        self.problems = problems
        self.push_screen(ProfileErrorsScreen(self.profile_source, problems))

    # ------------------------------------------------------------------ loop

    def poll(self) -> None:
        """Take the engine's newest snapshot; notice an engine that died."""
        self.polls += 1
        handle = self.handle
        if handle is None or self.engine_state == "died":
            return
        try:
            alive = handle.alive()  # first: a snapshot sent before dying is still read
            snap = handle.latest()
        except Exception as exc:  # a broken transport is an engine fault, shown as one
            self.engine_died(f"lost the engine: {type(exc).__name__}: {exc}")
            return
        if snap is not None and snap is not self.last:
            if self.first_snapshot_s is None:
                self.first_snapshot_s = time.monotonic() - self.started_at
            rebind = self.last is None or [n for n, _ in self.last.scales] != [
                n for n, _ in snap.scales]
            self.last = snap
            self.dashboard.snapshot = snap
            if self.dashboard.switching:
                self.dashboard.switching = ""  # the new engine is live
            if snap.keyboard != self._bound_driving and self.profile is not None:
                self._bind_profile(self.profile, snap.keyboard)  # the footer's driving keys
            elif rebind:
                self.refresh_bindings()  # show only the scale keys this mapper has
        if not alive:
            self.engine_died(handle.error() or "the engine stopped")

    def check_terminal(self) -> None:
        """The terminal hung up (an SSH link dropped, the tmux server killed) while this
        process kept running, as under ``make``, which takes the SIGHUP and waits: nobody
        sees the dashboard any more, so e-stop the robot and quit (closing the recording),
        with the exit code of a hangup."""
        if self.terminal_fd is None or os.isatty(self.terminal_fd):
            return
        self.terminal_fd = None
        if self.handle is not None and self.engine_state == "running":
            self.handle.send(OperatorCommand(CommandKind.ESTOP))
        self.run_worker(self._quit(HANGUP_EXIT), exclusive=True, group="quit")

    def engine_died(self, why: str) -> None:
        """Raise the banner: why, that the robot is not driven, where the recording is."""
        self.engine_state = self.dashboard.engine = "died"
        self.dashboard.switching = ""
        rec = ""
        if self.last is not None and self.last.recording:
            rec = (f" Recording {self.last.recording} "
                   f"({format_bytes(self.last.recording_bytes)}) is readable.")
        self.dashboard.set_banner(f"ENGINE STOPPED: {why}. Nothing drives the robot.{rec}"
                                  " q quits.")
        self.bell()

    # -------------------------------------------------------------- commands

    def send(self, kind: CommandKind | str, value: Any = None) -> bool:
        """Send an operator command (a ``CommandKind`` or its name); False (and a notice)
        when no engine runs."""
        if self.handle is None or self.engine_state != "running":
            self.notify(f"no engine running: {kind} not sent", severity="error")
            return False
        self.handle.send(OperatorCommand(kind, value))
        return True

    @property
    def driving(self) -> bool:
        """Keyboard driving is on (the engine's newest snapshot says so)."""
        return self.last is not None and self.last.keyboard

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        """Driving keys only while the keyboard drives; hide scale keys the profile's mapper
        has no scale for, and the view swap where both views are shown."""
        if action == "drive":
            return self.driving
        if action == "toggle_view" and self.dashboard.layout_name == "wide":
            return False  # both are shown
        if action == "scale" and self.last is not None:
            return parameters[0] in dict(self.last.scales)
        return True

    def action_drive(self, key: str) -> None:
        """A driving key: to the engine's keyboard source."""
        self.send(CommandKind.KEY, key)

    def action_help(self) -> None:
        """Every key of this profile and what it does."""
        from console.app.screens import HelpScreen

        if not isinstance(self.screen, HelpScreen):
            self.push_screen(HelpScreen(self.key_help()))

    def action_log(self) -> None:
        """The session's full log, scrollable."""
        from console.app.screens import LogScreen

        if not isinstance(self.screen, LogScreen):
            self.push_screen(LogScreen(self.dashboard.query_one("#log")))

    def action_toggle_view(self) -> None:
        """Swap the workspace and the log in their shared panel."""
        self.dashboard.toggle_slot()

    def key_help(self) -> list[tuple[str, str, str]]:
        """(section, key as shown, what it does) for every binding of the active profile,
        remapped keys included."""
        rows = []
        for binding in dict.fromkeys(b for bs in self._bindings.key_to_bindings.values()
                                     for b in bs):
            key = self._keymap.get(binding.id or "", binding.key)
            shown = ", ".join(self.get_key_display(Binding(k, "")) for k in key.split(","))
            name = binding.action.split("(")[0]
            if name == "drive":
                section, what = "keyboard driving (while on)", DRIVE_HELP[binding.key]
            elif name == "scale":
                down = (binding.id or "").endswith("down")
                section = "scales"
                what = f"{binding.description} {'down' if down else 'up'} one step"
            else:
                section, what = "dashboard", ACTION_HELP.get(name, binding.description)
            rows.append((section, shown, what))
        order = ("dashboard", "scales", "keyboard driving (while on)")
        return sorted(rows, key=lambda r: order.index(r[0]))  # stable: binding order within

    def get_system_commands(self, screen: Any) -> Any:
        """The command palette: every dashboard action, then Textual's own."""
        from textual.app import SystemCommand

        commands = [
            ("E-stop", ACTION_HELP["estop"], self.action_estop),
            ("Recover", ACTION_HELP["recover"], self.action_recover),
            ("Trial: start / stop", ACTION_HELP["trial"], self.action_trial),
            ("Profile: switch", ACTION_HELP["switch_profile"], self.action_switch_profile),
            ("Clutch", ACTION_HELP["clutch"], self.action_clutch),
            ("Keyboard driving", ACTION_HELP["keyboard"], self.action_keyboard),
            ("Log", ACTION_HELP["log"], self.action_log),
            ("Help: keys", ACTION_HELP["help"], self.action_help),
            ("Recordings folder", "show where recordings are written",
             self.action_recordings_folder),
            ("Quit", ACTION_HELP["quit"], self.action_quit),
        ]
        for spec in self.scale_specs:
            if self.last is not None and spec.name not in dict(self.last.scales):
                continue
            for direction, word in ((-1, "down"), (1, "up")):
                commands.append((f"Scale {spec.label} {word}",
                                 f"step {spec.label} one notch {word}",
                                 functools.partial(self.action_scale, spec.name, direction)))
        for title, help_text, callback in commands:
            yield SystemCommand(title, help_text, callback)
        for command in super().get_system_commands(screen):
            if command.title not in ("Quit", "Keys"):
                yield command

    def action_recordings_folder(self) -> None:
        """Say where this session records (and the folder of all recordings)."""
        path = self.last.recording if self.last is not None and self.last.recording else ""
        self.notify(f"recording to {path}" if path else
                    f"not recording; recordings go to {recordings_dir()}", timeout=10)

    def action_estop(self) -> None:
        """E-stop: the governor latches ESTOP in its next tick."""
        self.send(CommandKind.ESTOP)

    def action_recover(self) -> None:
        """Ask, then clear the latches (the robot stays still until new operator motion)."""
        latched = sorted(self.last.safety.latched & LATCHING, reverse=True) if self.last else []
        what = ", ".join(s.name for s in latched)
        question = (f"Recover from {what}?" if what else "Nothing is latched. Recover anyway?"
                    ) + "\nLatches clear; the robot stays still until you move again."

        def answered(yes: bool | None) -> None:
            if yes:
                self.send(CommandKind.RECOVER)

        self.push_screen(ConfirmScreen(question, yes="Recover", no="Cancel"), answered)

    def action_trial(self) -> None:
        """Start a trial, or stop the running one."""
        self.send(CommandKind.TRIAL)

    def action_clutch(self) -> None:
        """Toggle CLUTCH (robot still; origins renewed on release)."""
        self.send(CommandKind.CLUTCH)

    def action_keyboard(self) -> None:
        """Toggle keyboard driving (the ``keyboard`` source); unbound keys then drive."""
        on = not (self.last.keyboard if self.last else False)
        self.send(CommandKind.KEYBOARD, on)

    def action_scale(self, name: str, direction: int) -> None:
        """Step scale ``name`` one notch (its ``ScaleSpec.stepped``) and send the new value."""
        scales = dict(self.last.scales) if self.last else {}
        if name not in scales:
            self.notify(f"this profile's mapper has no scale {name!r}", severity="warning")
            return
        spec = next(s for s in self.scale_specs if s.name == name)
        self.send(CommandKind.SET_SCALE, (name, spec.stepped(scales[name], int(direction))))

    def action_switch_profile(self) -> None:
        """List the profiles; switching is allowed only between trials (the robot idles).

        Simulated operators engage (leave STANDBY) as soon as they see it, so "between
        trials" is the reachable form of the STANDBY rule; the new engine homes the robot.
        """
        if self.last is not None and self.last.trial_running:
            self.notify("switch profiles between trials (t stops the running one)",
                        severity="warning")
            return
        current = self.profile.name if self.profile else ""
        self.push_screen(ProfileListScreen(list_profiles(), current), self.switch_to)

    def switch_to(self, path: Path | None) -> None:
        """Load ``path``; if valid, stop this engine and start one on it."""
        if path is None:
            return
        if self.transport == "attached":
            self.notify("this console was handed its engine; it cannot start another",
                        severity="warning")
            return
        try:
            profile = load_profile(path, registry=self.registry)
        except ProfileError as exc:
            self.dashboard.set_banner(f"profile {path} is invalid; staying on "
                                      f"{self.profile.name if self.profile else '?'}:\n"
                                      + "\n".join(exc.problems))
            return
        self.run_worker(self._restart(profile), exclusive=True, group="switch")

    async def _restart(self, profile: Profile) -> None:
        old, self.handle = self.handle, None
        self.engine_state = self.dashboard.engine = "starting"
        self.dashboard.switching = profile.name
        if old is not None:
            self._note_recording()
            await asyncio.to_thread(old.close)
        self.dashboard.query_one(LogPanel).new_engine()
        self.profile = profile
        self.profile_source = str(profile.path or profile.name)
        self.problems = []
        while isinstance(self.screen, ProfileErrorsScreen):
            self.pop_screen()
        self._bind_profile(profile)
        self.sub_title = profile.name
        self.last = None
        self.dashboard.set_banner("")
        self.start_engine()

    def action_quit(self) -> None:  # type: ignore[override]  # Textual runs sync actions too
        """Quit (asking first while recording): the engine holds the robot and closes."""
        if self.last is not None and self.last.recording and self.engine_state == "running":
            def answered(yes: bool | None) -> None:
                if yes:
                    self.run_worker(self._quit(), exclusive=True, group="quit")

            self.push_screen(ConfirmScreen(
                f"Quit? The recording {self.last.recording} will be closed.", yes="Quit",
                no="Stay"), answered)
            return
        self.run_worker(self._quit(), exclusive=True, group="quit")

    async def _quit(self, code: int | None = None) -> None:
        await self.shutdown_engine()
        if code is None:
            code = 2 if self.problems else 0
        self.exit(code, return_code=code)

    async def shutdown_engine(self) -> None:
        """Close the engine (idempotent), off the event loop; ``closing`` holds it
        meanwhile, so the hang-up backstop (``cli``) can wait for this close to finish."""
        handle, self.handle = self.handle, None
        if handle is not None:
            self.closing = handle
            self._note_recording()
            await asyncio.to_thread(handle.close)

    def _note_recording(self) -> None:
        """Keep the closing engine's recording for the summary printed on quit."""
        snap = self.last
        if snap is None or not snap.recording or self.profile is None:
            return
        if any(r[0] == snap.recording for r in self.recordings):
            return
        period_s = float(self.profile.engine.get("period_s", 0.002))
        trials = len(snap.results) + int(snap.trial_running)  # closing ends the running one
        self.recordings.append((snap.recording, snap.ticks * period_s, trials))

    def recording_summary(self) -> list[str]:
        """One line per recording this console wrote: path, duration, trials and the
        command that reads it."""
        return [f"recorded {path} ({duration:.0f} s, {trials} trial{'s' * (trials != 1)}); "
                f"read it with: teleop report {path}" for path, duration, trials in self.recordings]

    def on_unmount(self) -> None:
        """Never leave an engine behind; give this process's threads back the cores they
        had (a console run inside a longer-lived process, a test's, must not keep it off
        a core)."""
        if self.handle is not None:
            self._note_recording()
            self.handle.close()
            self.handle = None
        if self._moved:
            from console.engine.realtime import move_tasks

            move_tasks(set(self._cores))
            self._moved = False

    def on_key(self, event: Key) -> None:
        """While keyboard driving is on, unbound keys go to the engine's keyboard source."""
        if self.last is None or not self.last.keyboard or self.screen is not self.dashboard:
            return
        if event.key in self.screen.active_bindings:
            return
        self.send(CommandKind.KEY, event.key)
        event.stop()


def create_app(profile: Profile | str | Path | None = None, *,
               engine: str | EngineHandle = "process", seed: int | None = None,
               record: str | Path | bool | None = None, viewer: bool = False,
               registry: Any = None, foxglove: tuple[str, int] | None = None) -> TeleopApp:
    """The console app, ready to ``run()`` or ``run_test()``.

    Args:
        profile: a ``Profile``, a name or path; None = the embedded default profile.
        engine: ``"process"`` (default; the engine in its own OS process), ``"inline"``
            (a thread here, for tests) or an engine handle to attach to.
        seed: session seed. record: MCAP path, True for a new file, None for none.
        viewer: ask for MuJoCo's passive viewer.
        registry: the plugin registry (``console.plugins.Registry``) profiles load with.
        foxglove: (host, port) to stream the session to Foxglove live (None: off).
    """
    return TeleopApp(profile, engine=engine, seed=seed, record=record, viewer=viewer,
                     registry=registry, foxglove=foxglove)
