"""The dashboard driven by Pilot against the real engine (``point`` backend, ``scripted`` source).

Every test runs the real ``console.engine``: ``inline`` (a thread of this process) for the
panels and keys, ``process`` (its own OS process) for the kill and quit tests.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from console.app import create_app
from console.app.screens import ConfirmScreen, ProfileErrorsScreen, ProfileListScreen
from console.app.widgets import Panel, WorkspacePanel
from console.engine import InlineEngine, Session, loop_core
from console.profiles import load_profile
from console.types import Status

ROOT = Path(__file__).resolve().parent.parent
DEMO = ROOT / "profiles" / "demo-point.toml"
INLINE: list[str] = []
"""Overrides every inline test applies to the demo profile (none: it runs as shipped)."""
PANELS = ("mode", "gesture", "scales", "forces", "safety", "scoreboard", "status", "workspace")


def demo(*overrides: str):
    """The demo-point profile with ``overrides`` (``section.key=value``)."""
    return load_profile(DEMO, overrides=[*INLINE, *overrides])


async def press(pilot, *keys: str) -> None:
    """Key presses as a terminal sends them. (Pilot's own ``press`` waits for an idle CPU,
    up to 1 s per key, which a 500 Hz engine thread in this process never gives.)"""
    for key in keys:
        pilot.app.simulate_key(key)
        await pilot.pause(0.005)


async def until(pilot, cond, timeout: float = 3.0, what: str = "condition") -> float:
    """Pause until ``cond()``; the time it took (s). Fails after ``timeout``."""
    t0 = time.monotonic()
    while not cond():
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        await pilot.pause(0.01)
    return time.monotonic() - t0


def screen_text(app) -> str:
    """What the terminal shows, as plain text lines."""
    strips = app.screen._compositor.render_strips()
    return "\n".join("".join(seg.text for seg in strip) for strip in strips)


def panel_text(app, panel_id: str) -> str:
    """The on-screen text of one widget of the dashboard (its region cut from the screen)."""
    widget = app.dashboard.query_one(f"#{panel_id}")
    region = widget.region
    lines = screen_text(app).splitlines()[region.y: region.y + region.height]
    return "\n".join(line[region.x: region.x + region.width] for line in lines)


def _tasks(pid: int, spare: int | None = None) -> dict[int, set[int]]:
    """Every thread of ``pid`` and of its descendants but ``spare``'s: tid -> CPU affinity."""
    out, todo = {}, [pid]
    while todo:
        p = todo.pop()
        for tid in map(int, os.listdir(f"/proc/{p}/task")):
            with contextlib.suppress(OSError):  # a thread that ended meanwhile
                out[tid] = os.sched_getaffinity(tid)
                kids = Path(f"/proc/{p}/task/{tid}/children").read_text().split()
                todo.extend(k for k in map(int, kids) if k != spare)
    return out


@pytest.fixture(autouse=True)
def restore_affinity():
    """This process's threads and children get their CPU affinity back after each test, and
    this thread its niceness: a console on a process engine moves them all off the engine's
    core and nices its own thread by ``UI_NICENESS`` (``attach``); the next console would
    inherit both (an inline engine's thread at nice 15–19 can lose its core to any other
    task for tens of milliseconds: the likely cause of one 124 ms e-stop press, once, in a
    full run)."""
    before = _tasks(os.getpid())
    nice = os.getpriority(os.PRIO_PROCESS, 0)  # this thread (Linux)
    yield
    for tid, cores in before.items():
        with contextlib.suppress(OSError):
            os.sched_setaffinity(tid, cores)
    with contextlib.suppress(OSError):  # lowering it needs the privilege
        os.setpriority(os.PRIO_PROCESS, 0, nice)


async def started(pilot, timeout: float = 5.0) -> None:
    """Wait for the first snapshot on screen."""
    app = pilot.app
    await until(pilot, lambda: app.last is not None, timeout, "the first snapshot")
    await pilot.pause(0.1)


async def test_every_panel_exists_and_updates_from_a_scripted_session():
    app = create_app(demo(), engine="inline")
    async with app.run_test(size=(100, 30)) as pilot:
        await started(pilot)
        for pid in PANELS:
            assert isinstance(app.dashboard.query_one(f"#{pid}"), Panel), pid
        assert not app.dashboard.query_one("#banner").display
        # the scripted source's first sample carries START
        await until(pilot, lambda: app.last.mode == "COARSE", what="COARSE")
        await pilot.pause(0.1)
        assert "COARSE" in panel_text(app, "mode")
        assert "profile demo-point" in panel_text(app, "mode")
        assert "no gesture source" in panel_text(app, "gesture")
        assert "scale = 1" in panel_text(app, "scales")
        forces = panel_text(app, "forces")
        assert "gate 40 N" in forces and "stop 70 N" in forces and "Fz" in forces
        assert "START: STANDBY → COARSE" in panel_text(app, "safety")
        status = panel_text(app, "status")
        assert "script" in status and " Hz" in status and "rec off" in status
        # the workspace follows the EEF as the script drives it toward the reach target
        ws = app.dashboard.query_one(WorkspacePanel)
        first = ws.view.eef
        assert "◆" in panel_text(app, "workspace") and "×" in panel_text(app, "workspace")
        await until(pilot, lambda: np.linalg.norm(np.subtract(ws.view.eef, first)) > 0.01,
                    what="the EEF to move 1 cm")
        # a trial: t starts it, t stops it, the scoreboard gains a Table 6 row
        assert "no trials yet" in panel_text(app, "scoreboard")
        await press(pilot, "t")
        await until(pilot, lambda: app.last.trial_running, what="trial start")
        await pilot.pause(0.1)
        assert "running" in panel_text(app, "scoreboard")
        assert "trial 1" in panel_text(app, "mode")
        await press(pilot, "t")
        await until(pilot, lambda: len(app.last.results) == 1, what="trial result")
        await pilot.pause(0.1)
        board = panel_text(app, "scoreboard")
        assert "ratio" in board and "touch" in board and "boundary" in board
        row = next(line for line in board.splitlines() if "stopped" in line)
        assert row.split()[1:5] == [app.last.results[0][0], "1", "0", "In"]


async def test_forces_panel_shows_the_wall_contact_and_the_gate():
    # Straight down into the point backend's virtual wall (z = 0.05 m, 5000 N/m).
    app = create_app(demo("input.script.waypoints=[0.4, 0.0, 0.0]", "input.script.speed=0.25"),
                     engine="inline")
    async with app.run_test(size=(100, 30)) as pilot:
        await started(pilot)
        await until(pilot, lambda: app.last.force[2] >= 30.0, 4.0, "contact force ≥ 30 N")
        await pilot.pause(0.1)
        fz = app.dashboard.query_one("#forces").view.force[2]
        assert fz >= 30.0
        line = next(s for s in panel_text(app, "forces").splitlines() if "Fz" in s)
        assert f"{fz:+6.1f} N" in line and line.count("█") >= 8
        assert Status.FORCE_GATED in app.last.safety.active or (
            Status.FORCE_STOP in app.last.safety.latched)
        assert "FORCE_" in panel_text(app, "safety")


class LatchWatch:
    """Stamps (perf_counter) the moment the governor's latch set gains ESTOP, from a thread."""

    def __init__(self, governor) -> None:
        self.governor = governor
        self.stamp: float | None = None
        self.armed = threading.Event()
        self.done = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self.done.is_set():
            if self.armed.is_set() and self.stamp is None and (
                    Status.ESTOP in self.governor.latched):
                self.stamp = time.perf_counter()
            time.sleep(0.0002)

    def arm(self) -> None:
        self.stamp = None
        self.armed.set()


@pytest.mark.timing
async def test_estop_latency_screen_and_recover_needs_confirm_and_never_moves():
    # The script holds the home pose, so any motion after recover would be the recover's.
    app = create_app(demo("input.script.waypoints=[0.4, 0.0, 0.3]"), engine="inline")
    async with app.run_test(size=(100, 30)) as pilot:
        await started(pilot)
        watch = LatchWatch(app.handle.session.governor)
        to_latch, to_screen, frames = [], [], []
        try:
            for i in range(50):
                home = app.last.eef
                watch.arm()
                t0 = time.perf_counter()
                app.simulate_key("space")  # what the terminal's key press becomes
                while watch.stamp is None:
                    assert time.perf_counter() - t0 < 2.0, "no latch"
                    await asyncio.sleep(0.001)
                to_latch.append(watch.stamp - t0)
                polls = app.polls
                # on screen in the next frame: the first refresh that sees the snapshot
                while "ESTOP" not in panel_text(app, "mode"):
                    assert time.perf_counter() - t0 < 2.0, "ESTOP never shown"
                    await asyncio.sleep(0.001)
                to_screen.append(time.perf_counter() - watch.stamp)
                frames.append(app.polls - polls)
                if i < 3:  # the operator's way back: r, a confirm, y
                    await press(pilot, "r")
                    assert isinstance(app.screen, ConfirmScreen)
                    if i == 0:  # declining keeps the latch
                        await press(pilot, "n")
                        await pilot.pause(0.05)
                        assert Status.ESTOP in app.handle.session.governor.latched
                        assert not isinstance(app.screen, ConfirmScreen)
                        await press(pilot, "r")
                    await press(pilot, "y")
                else:  # re-arm quickly for the latency figure
                    app.send("recover")
                await until(pilot, lambda: Status.ESTOP not in app.last.safety.latched, 1.0,
                            "latch cleared")
                if i < 3:
                    await pilot.pause(0.3)
                assert np.allclose(app.last.eef, home, atol=1e-6), "recover moved the robot"
        finally:
            watch.done.set()
        assert "ESTOP" not in panel_text(app, "mode")
        latch = np.array(to_latch) * 1e3
        screen = np.array(to_screen) * 1e3
        print(f"e-stop key -> governor latch: p50 {np.median(latch):.1f} ms, p99 "
              f"{np.percentile(latch, 99):.1f} ms; latch -> on screen: p50 "
              f"{np.median(screen):.1f} ms, p99 {np.percentile(screen, 99):.1f} ms, "
              f"refreshes {max(frames)} at most ({len(latch)} presses)")
        assert np.percentile(latch, 99) <= 50.0
        # The latch can land just after a refresh read the previous snapshot, so the
        # refresh after next is the first that can show it; it must, every time.
        assert max(frames) <= 2


async def test_bindings_clutch_keyboard_and_unbound_keys_drive():
    app = create_app(demo("input.script.waypoints=[0.4, 0.0, 0.3]"), engine="inline")
    async with app.run_test(size=(100, 30)) as pilot:
        await started(pilot)
        await until(pilot, lambda: app.last.mode == "COARSE", what="COARSE")
        await press(pilot, "c")
        await until(pilot, lambda: app.last.mode == "CLUTCH", 1.0, "CLUTCH")
        await press(pilot, "c")
        await until(pilot, lambda: app.last.mode == "COARSE", 1.0, "out of CLUTCH")
        await press(pilot, "k")
        await until(pilot, lambda: app.last.keyboard, 1.0, "keyboard on")
        await pilot.pause(0.1)
        assert "keyboard driving ON" in panel_text(app, "mode")
        x0 = app.last.eef[0]
        for _ in range(15):  # a held "right" key: the terminal repeats it at ~30 Hz
            await press(pilot, "right")
            await pilot.pause(0.03)
        await until(pilot, lambda: app.last.eef[0] > x0 + 0.01, 1.0, "keyboard motion +x")
        await press(pilot, "k")
        await until(pilot, lambda: not app.last.keyboard, 1.0, "keyboard off")
        await pilot.pause(0.1)  # the footer leaves the driving keys
        # scale keys: the passthrough mapper has no eps_a / eps_l / s, so they are hidden
        footer = screen_text(app).splitlines()[-1]
        assert "clutch" in footer and "ε_a" not in footer and "eps_a" not in footer \
            and "-= s" not in footer
        sent = []
        orig = app.handle.send
        app.handle.send = lambda cmd: (sent.append(cmd), orig(cmd))
        await press(pilot, "left_square_bracket", "minus")
        await pilot.pause(0.05)
        assert not [c for c in sent if c.kind == "set_scale"]


SCALE_MAPPERS = {"cwr": ("eps_a", "eps_l"), "incremental": ("s",)}


@pytest.mark.parametrize("mapper", sorted(SCALE_MAPPERS))
async def test_scale_keys_step_the_mapper_scales(mapper, tmp_path):
    from console.plugins import registry

    if mapper not in registry().names("mapper"):
        pytest.skip(f"mapper {mapper!r} is not registered yet")
    names = SCALE_MAPPERS[mapper]
    app = create_app(demo(f'mapper.plugin="{mapper}"'), engine="inline")
    keys = {"eps_a": ("left_square_bracket", "right_square_bracket"),
            "eps_l": ("left_curly_bracket", "right_curly_bracket"), "s": ("minus", "equals_sign")}
    async with app.run_test(size=(100, 30)) as pilot:
        await started(pilot)
        specs = {s.name: s for s in app.scale_specs}
        for name in names:
            before = dict(app.last.scales)[name]
            await press(pilot, keys[name][1])
            want = specs[name].stepped(before, +1)
            await until(pilot, lambda n=name, w=want: dict(app.last.scales)[n] == w, 1.0, name)
            await press(pilot, keys[name][0])
            await until(pilot, lambda n=name, b=before: dict(app.last.scales)[n] == b, 1.0, name)


async def test_profile_keys_remap_bindings(tmp_path):
    path = tmp_path / "remapped.toml"
    path.write_text(DEMO.read_text() + '\n[ui.keys]\nestop = "e"\ntrial = "x"\n')
    app = create_app(load_profile(path, overrides=INLINE), engine="inline")
    async with app.run_test(size=(100, 30)) as pilot:
        await started(pilot)
        footer = screen_text(app).splitlines()[-1]
        assert "e E-STOP" in footer and "x trial" in footer and "space" not in footer
        await press(pilot, "space", "t")
        await pilot.pause(0.15)
        assert not app.last.safety.latched - {Status.PLUGIN_FAULT} and not app.last.trial_running
        await press(pilot, "x")
        await until(pilot, lambda: app.last.trial_running, 1.0, "trial via x")
        await press(pilot, "e")
        await until(pilot, lambda: Status.ESTOP in app.last.safety.latched, 1.0, "ESTOP via e")


async def test_profile_switch_only_between_trials_then_restarts_the_engine(
        teleop_user_dir, tmp_path):
    other = Path(teleop_user_dir) / "profiles" / "point-b.toml"
    other.parent.mkdir(parents=True, exist_ok=True)
    other.write_text(DEMO.read_text())
    # The scripted operator engages by itself whenever it sees STANDBY; a keyboard-only
    # demo-point stays in STANDBY until the operator presses enter.
    kb = tmp_path / "demo-point-kb.toml"
    text = DEMO.read_text()
    head, tail = text.split("[input.script]")
    kb.write_text(head + '[input.kb]\nplugin = "keyboard"\n\n[mapper]' + tail.split("[mapper]")[1])
    app = create_app(load_profile(kb), engine="inline")
    async with app.run_test(size=(100, 30)) as pilot:
        await started(pilot)
        await press(pilot, "k")  # keyboard driving; enter engages (START)
        await until(pilot, lambda: app.last.keyboard, what="keyboard on")
        await press(pilot, "enter")
        await until(pilot, lambda: app.last.mode == "COARSE", what="COARSE")
        app.send("mode_event", "STOP")  # the Stop gesture / button of a real scheme
        await until(pilot, lambda: app.last.mode == "STANDBY", what="STANDBY")
        await press(pilot, "t")  # refused while a trial runs
        await until(pilot, lambda: app.last.trial_running, what="trial")
        await press(pilot, "p")
        await pilot.pause(0.1)
        assert not isinstance(app.screen, ProfileListScreen)
        await press(pilot, "t")
        await until(pilot, lambda: not app.last.trial_running and app.last.mode == "STANDBY",
                    what="trial stop")
        old = app.handle
        await press(pilot, "p")
        await until(pilot, lambda: isinstance(app.screen, ProfileListScreen), 1.0, "list")
        names = [name for name, _ in app.screen.profiles]
        assert "point-b" in names and "demo-point" in names
        from textual.widgets import OptionList

        options = app.screen.query_one(OptionList)
        await until(pilot, lambda: options.has_focus, 1.0, "the list to take focus")
        options.highlighted = names.index("point-b")
        await press(pilot, "enter")
        await until(pilot, lambda: app.last is not None and app.last.profile == "point-b", 5.0,
                    "the new engine's first snapshot")
        assert app.handle is not old and not old.alive()
        assert "profile point-b" in panel_text(app, "mode")


async def test_bad_profile_shows_every_problem_and_starts_nothing(tmp_path):
    import multiprocessing

    bad = tmp_path / "bad.toml"
    bad.write_text(DEMO.read_text().replace("speed = 0.1", "speeed = 0.1").replace(
        "f_max_n = 70.0", "f_max_n = -3.0"))
    before = set(multiprocessing.active_children())
    app = create_app(bad, engine="process")
    async with app.run_test(size=(100, 30)) as pilot:
        await pilot.pause(0.3)
        assert isinstance(app.screen, ProfileErrorsScreen)
        text = screen_text(app)
        assert "PROFILE INVALID" in text and "nothing was started" in text
        assert len(app.problems) >= 2
        for problem in app.problems:
            assert problem.startswith(f"{bad}:")
            assert problem.split(":")[1].isdigit()  # FILE:LINE
            assert problem[:60] in text.replace("\n", " ") or problem[:40] in text
        assert any("speeed" in p for p in app.problems)
        assert app.handle is None and set(multiprocessing.active_children()) == before
        await press(pilot, "q")
        await pilot.pause(0.1)
    assert app.return_code == 2


@pytest.mark.timing
async def test_engine_process_killed_banner_within_1s_and_recording_readable(tmp_path):
    from mcap.reader import make_reader

    rec = tmp_path / "session.mcap"
    app = create_app(DEMO, engine="process", record=rec)
    async with app.run_test(size=(100, 30)) as pilot:
        await started(pilot, timeout=15.0)
        await pilot.pause(0.5)
        pid = app.handle.process.pid
        os.kill(pid, signal.SIGKILL)
        took = await until(pilot, lambda: app.dashboard.query_one("#banner").display, 1.0,
                           "the engine-died banner")
        await pilot.pause(0.05)
        text = screen_text(app)
        assert "ENGINE STOPPED" in text and "signal 9" in text and "ENGINE DOWN" in text
        assert str(rec.name) in text
        print(f"engine killed -> banner in {took * 1e3:.0f} ms")
        await press(pilot, "q")
        await pilot.pause(0.2)
    assert app.return_code == 0
    # what the engine wrote before it died is still readable
    time.sleep(0.5)
    with open(rec, "rb") as f:
        count = sum(1 for _ in make_reader(f).iter_messages())
    assert count > 0


async def test_quit_while_recording_asks_then_closes_the_engine(tmp_path):
    app = create_app(DEMO, engine="process", record=tmp_path / "q.mcap")
    async with app.run_test(size=(100, 30)) as pilot:
        await started(pilot, timeout=15.0)
        proc = app.handle.process
        await press(pilot, "q")
        assert isinstance(app.screen, ConfirmScreen)
        await press(pilot, "n")
        await pilot.pause(0.1)
        assert proc.is_alive() and not isinstance(app.screen, ConfirmScreen)
        await press(pilot, "q", "y")
        await until(pilot, lambda: not proc.is_alive(), 5.0, "the engine process to end")
    assert app.return_code == 0 and proc.exitcode == 0


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs two cores")
async def test_the_console_keeps_its_threads_and_children_off_the_engines_core():
    before = os.sched_getaffinity(0)
    last = loop_core(before)
    gate = threading.Event()
    early = threading.Thread(target=gate.wait, daemon=True)  # started before the console
    early.start()
    from console.app.widgets.panels import LogPanel

    app = create_app(DEMO, engine="process")

    def claims() -> int:  # the session's whole log: a loaded host's stall lines scroll by
        lines = app.dashboard.query_one(LogPanel).lines
        return sum(line.text.startswith("engine: loop on core") for line in lines)

    try:
        async with app.run_test(size=(100, 30)) as pilot:
            for switch in (False, True):  # the first engine, then the one after a switch
                if switch:
                    old = app.handle
                    app.switch_to(DEMO)
                    await until(pilot, lambda old=old: app.handle not in (None, old), 10.0,
                                "the new engine")
                await until(pilot, lambda n=1 + switch: claims() >= n, 15.0,
                            "the engine's loop to claim its core")
                engine = app.handle.process.pid
                ours = _tasks(os.getpid(), spare=engine)
                assert early.native_id in ours and len(ours) > 2
                assert all(last not in cores for cores in ours.values()), ours
                theirs = _tasks(engine)
                assert theirs.pop(engine) == {last}, "the loop keeps loop_core's core"
                assert all(last not in cores for cores in theirs.values()), theirs
            await press(pilot, "q")
            await pilot.pause(0.2)
    finally:
        gate.set()
    assert app.return_code == 0
    # once it quit, this process's threads have their cores back (a later console in
    # this process would otherwise start its engine on one core)
    assert os.sched_getaffinity(0) == before


PEER_PLUGIN = '''
"""A source reading ``vx vy vz`` lines (m/s, B) from a TCP peer on 127.0.0.1 (UI tests)."""
from __future__ import annotations

import math
import socket

import numpy as np

from console import InputSource, ModeEvent, Option, Sample, SourceHealth, hookimpl


class TcpTwist(InputSource):
    name = "tcp-twist"
    description = "EEF velocity lines from a local TCP peer (UI test fixture)"
    kind = "eef"
    options = (Option("port", "int", 0, "peer port on 127.0.0.1", min=0, max=65535),)

    def open(self):
        self._sock, self._buf, self._n, self._last = None, b"", 0, None
        self._connected, self._error = False, ""
        try:
            self._sock = socket.create_connection(("127.0.0.1", self.opts["port"]), 0.5)
            self._sock.setblocking(False)
            self._connected = True
        except OSError as exc:
            self._error = str(exc)

    def close(self):
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def read(self, now_ns):
        if self._sock is None:
            return None
        try:
            chunk = self._sock.recv(65536)
            if not chunk:
                raise ConnectionResetError("peer closed the connection")
            self._buf += chunk
        except BlockingIOError:
            pass
        except OSError as exc:
            self._connected, self._error = False, str(exc)
            self.close()
            return None
        *lines, self._buf = self._buf.split(b"\\n")
        if not lines:
            return None
        twist = np.zeros(6)
        twist[3:] = [float(x) for x in lines[-1].split()]
        events = (ModeEvent.START,) if self._n == 0 else ()
        self._n += 1
        self._last = now_ns
        return Sample(now_ns, self.context.role, "eef", {"twist": twist}, events)

    def health(self, now_ns):
        age = math.inf if self._last is None else (now_ns - self._last) * 1e-9
        return SourceHealth(self.context.role, 100.0 if self._connected else 0.0, age, 0,
                            self._connected, self._error)


@hookimpl
def register_input_sources(register):
    register(TcpTwist)
'''


@pytest.mark.timing
async def test_disconnected_source_turns_red_and_mode_shows_stale_input(tmp_path):
    plugins = tmp_path / "plugins"
    plugins.mkdir()
    (plugins / "tcp_twist.py").write_text(PEER_PLUGIN)
    server = socket.create_server(("127.0.0.1", 0))
    port = server.getsockname()[1]
    stop = threading.Event()

    def peer():
        conn, _ = server.accept()
        with conn:
            while not stop.is_set():
                conn.sendall(b"0 0 0\n")
                time.sleep(0.01)

    thread = threading.Thread(target=peer, daemon=True)
    thread.start()
    path = tmp_path / "peer.toml"
    path.write_text(f"""[operator]
name = "peer"
[input.peer]
plugin = "tcp-twist"
port = {port}
[mapper]
plugin = "passthrough"
[backend]
plugin = "point"
[task]
plugin = "free"
""")
    profile = load_profile(path, plugins_dir=plugins)
    handle = InlineEngine(Session(profile, realtime=True, plugins_dir=plugins))
    app = create_app(profile, engine=handle)
    try:
        async with app.run_test(size=(100, 30)) as pilot:
            await started(pilot)
            await until(pilot, lambda: app.last.mode == "COARSE" and app.last.sources[0].age_s
                        < 0.1, 2.0, "a live peer")
            await pilot.pause(0.3)
            assert "STALE_INPUT" not in panel_text(app, "mode")
            row = next(s for s in panel_text(app, "status").splitlines() if "peer" in s)
            assert "ok" in row
            stop.set()  # the peer goes away
            thread.join(1.0)
            took = await until(pilot, lambda: "STALE_INPUT" in panel_text(app, "mode")
                               and "DISCONNECTED" in panel_text(app, "status"), 1.0,
                               "red row + STALE_INPUT")
            status = app.dashboard.query_one("#status")
            assert any(not s.connected for s in status.view.sources)
            # the row is drawn white on red
            strips = app.screen._compositor.render_strips()
            red_rows = ["".join(seg.text for seg in strip) for strip in strips
                        if any(seg.style and seg.style.bgcolor and "DISCONNECTED" in seg.text
                               and seg.style.bgcolor.name in ("red", "#ff0000")
                               or (seg.style and seg.style.bgcolor and "DISCONNECTED" in seg.text
                                   and seg.style.bgcolor.triplet
                                   and seg.style.bgcolor.triplet.red > 150
                                   and seg.style.bgcolor.triplet.green < 100)
                               for seg in strip)]
            assert red_rows, "the disconnected source's row is red"
            print(f"peer gone -> red row + STALE_INPUT in {took * 1e3:.0f} ms")
    finally:
        server.close()
        handle.close()
