"""The console as an operator lives in it (issue 20): an 80×24 terminal, the log's origin
marks, the help screen and the palette, keyboard driving in the top view's directions, the
switching indicator and the quit summary. Pilot against the real inline engine
(``demo-point``), and one real console on a pseudo-terminal."""

from __future__ import annotations

import os
import pty
import select
import signal
import struct
import sys
import time
from pathlib import Path

import pytest
from test_ui_app import (  # the dashboard tests' helpers (and their affinity fixture)
    DEMO,
    INLINE,
    demo,
    panel_text,
    press,
    restore_affinity,  # noqa: F401 - autouse here too
    screen_text,
    started,
    until,
)

from console.app import create_app
from console.app.screens import HelpScreen, LogScreen
from console.profiles import load_profile
from console.types import Status

ROOT = Path(__file__).resolve().parent.parent


async def test_at_80x24_an_estop_shows_its_reason_the_mode_forces_and_the_scores():
    app = create_app(demo(), engine="inline")
    async with app.run_test(size=(80, 24)) as pilot:
        await started(pilot)
        await until(pilot, lambda: app.last.mode == "COARSE", what="COARSE")
        await press(pilot, "t")
        await until(pilot, lambda: app.last.trial_running, what="trial")
        await press(pilot, "t")
        await until(pilot, lambda: len(app.last.results) == 1, what="a result")
        await press(pilot, "space")
        await until(pilot, lambda: Status.ESTOP in app.last.safety.latched, what="ESTOP")
        await pilot.pause(0.2)
        safety = panel_text(app, "safety")
        assert "ESTOP" in safety and "operator e-stop" in safety, safety
        mode = panel_text(app, "mode")
        assert "held" in mode and "ESTOP" in mode, mode  # the stop is the state
        forces = panel_text(app, "forces")
        assert all(f in forces for f in ("Fx", "Fy", "Fz", "|F|", "peak")), forces
        board = panel_text(app, "scoreboard")
        assert "stopped" in board and "touch" in board, board  # the row of the `t` stop
        for pid in ("mode", "safety", "forces", "scoreboard", "gesture", "scales", "status"):
            region = app.dashboard.query_one(f"#{pid}").region
            assert region.height >= 3 and region.right <= 80 and region.bottom <= 23, pid
        footer = screen_text(app).splitlines()[-1]
        assert "E-STOP" in footer and "? help" in footer and "q quit" in footer, footer


async def test_below_the_minimum_the_screen_says_the_minimum():
    app = create_app(demo(), engine="inline")
    async with app.run_test(size=(70, 20)) as pilot:
        await started(pilot)
        text = screen_text(app)
        assert "needs at least 80×24" in text and "70×20" in text, text
        await press(pilot, "space")  # e-stop still acts
        await until(pilot, lambda: Status.ESTOP in app.last.safety.latched, what="ESTOP")


async def test_the_log_marks_each_line_with_its_origin_and_keeps_it_whole():
    app = create_app(demo(), engine="inline")
    async with app.run_test(size=(160, 48)) as pilot:
        await started(pilot)
        await until(pilot, lambda: app.last.mode == "COARSE", what="COARSE")
        await press(pilot, "c")  # a key, not a gesture
        await until(pilot, lambda: app.last.mode == "CLUTCH", what="CLUTCH")
        await press(pilot, "space")
        await until(pilot, lambda: Status.ESTOP in app.last.safety.latched, what="ESTOP")
        await pilot.pause(0.2)
        lines = {(line.origin, line.text) for line in app.dashboard.query_one("#log").lines}
        assert ("device", "START: STANDBY → COARSE") in lines, lines  # the script's START
        assert ("key", "CLUTCH: COARSE → CLUTCH") in lines, lines
        assert any(o == "governor" and t.startswith("ESTOP: operator e-stop")
                   for o, t in lines), lines
        log = panel_text(app, "log")
        row = next(r for r in log.splitlines() if "CLUTCH: COARSE → CLUTCH" in r)
        stamp, origin = row.strip("│ ").split()[:2]
        assert origin == "key" and stamp.count(":") == 1 and "." in stamp, row
        await press(pilot, "l")
        await until(pilot, lambda: isinstance(app.screen, LogScreen), what="the log screen")
        await pilot.pause(0.3)
        assert "CLUTCH: COARSE → CLUTCH" in screen_text(app)
        footer = screen_text(app).splitlines()[-1]
        assert "close" in footer and "clutch" not in footer, footer  # its own keys
        await press(pilot, "escape")
        await until(pilot, lambda: app.screen is app.dashboard, what="back")


async def test_help_lists_every_key_of_the_profile_remapped_ones_included(tmp_path):
    path = tmp_path / "remapped.toml"
    path.write_text(DEMO.read_text() + '\n[ui.keys]\nestop = "e"\nlog = "o"\n')
    app = create_app(load_profile(path, overrides=INLINE), engine="inline")
    async with app.run_test(size=(100, 40)) as pilot:
        await started(pilot)
        await press(pilot, "question_mark")
        await until(pilot, lambda: isinstance(app.screen, HelpScreen), what="help")
        await pilot.pause(0.2)
        rows = {key: what for _, key, what in app.key_help()}
        assert rows["e"].startswith("e-stop") and rows["o"].startswith("the session's full log")
        assert "space" not in rows and "l" not in rows
        assert rows["→"].startswith("TCP +x") and rows["↑"].startswith("TCP +y")
        text = screen_text(app)
        for needle in ("e-stop", "recover", "clutch", "keyboard driving", "command palette",
                       "best per ratio (violations, time)"):
            assert needle in text, needle
        await press(pilot, "e")  # e-stop acts on the help screen too
        await until(pilot, lambda: Status.ESTOP in app.last.safety.latched, what="ESTOP")
        await press(pilot, "escape")
        await until(pilot, lambda: app.screen is app.dashboard, what="back")


async def test_the_command_palette_offers_every_action_and_runs_them():
    app = create_app(demo(), engine="inline")
    async with app.run_test(size=(100, 30)) as pilot:
        await started(pilot)
        titles = [c.title for c in app.get_system_commands(app.dashboard)]
        for title in ("E-stop", "Recover", "Trial: start / stop", "Profile: switch", "Clutch",
                      "Keyboard driving", "Log", "Help: keys", "Recordings folder", "Quit",
                      "Scale scale up"):
            assert title in titles, (title, titles)
        await press(pilot, "ctrl+p")
        await pilot.pause(0.3)
        for ch in "E-stop":
            await press(pilot, ch)
        await pilot.pause(0.3)
        await press(pilot, "enter")
        await until(pilot, lambda: Status.ESTOP in app.last.safety.latched, what="ESTOP")


def _eef_row_col(app) -> tuple[int, int]:
    """Where the ◆ is in the top view, the left half (row, column of the panel's text)."""
    lines = [line[:len(line) // 2] for line in panel_text(app, "workspace").splitlines()]
    return next((r, line.index("◆")) for r, line in enumerate(lines) if "◆" in line)


@pytest.mark.parametrize("key,axis,sign,screen", [
    ("right", 0, +1, (0, +1)), ("left", 0, -1, (0, -1)),
    ("up", 1, +1, (-1, 0)), ("down", 1, -1, (+1, 0))])
async def test_arrows_move_the_tcp_in_the_top_views_screen_directions(key, axis, sign,
                                                                      screen):
    app = create_app(demo("input.script.waypoints=[0.4, 0.0, 0.3]", "input.script.speed=0"),
                     engine="inline")
    async with app.run_test(size=(160, 48)) as pilot:
        await started(pilot)
        await press(pilot, "k")
        await until(pilot, lambda: app.last.keyboard, what="keyboard on")
        await pilot.pause(0.2)
        footer = screen_text(app).splitlines()[-1]
        assert "←→ x" in footer and "↓↑ y" in footer and "clutch" not in footer, footer
        p0, at0 = app.last.eef, _eef_row_col(app)
        t0 = time.monotonic()
        while _eef_row_col(app) == at0 or sign * (app.last.eef[axis] - p0[axis]) < 0.02:
            assert time.monotonic() - t0 < 10.0, (key, p0, app.last.eef)  # a held key
            await press(pilot, key)
            await pilot.pause(0.03)
        other = 1 - axis
        assert abs(app.last.eef[other] - p0[other]) < 0.005
        at = _eef_row_col(app)
        moved = (at[0] - at0[0], at[1] - at0[1])  # on screen: rows grow downwards
        assert [(d > 0) - (d < 0) for d in moved] == list(screen), (at0, at)


async def test_a_profile_switch_says_switching_until_the_new_engine_is_live(
        teleop_user_dir):
    other = Path(teleop_user_dir) / "profiles" / "point-b.toml"
    other.parent.mkdir(parents=True, exist_ok=True)
    other.write_text(DEMO.read_text().replace('name = "demo-point"', 'name = "point-b"'))
    app = create_app(demo(), engine="inline")
    seen: list[tuple[str, str]] = []  # (switching, the mode panel) at each change
    async with app.run_test(size=(100, 30)) as pilot:
        await started(pilot)
        mode = app.dashboard.query_one("#mode")
        app.dashboard.watch(mode, "switching", lambda v: seen.append(
            (v, panel_text(app, "mode"))), init=False)
        app.switch_to(other)
        await until(pilot, lambda: app.last is not None and app.last.profile == "point-b",
                    5.0, "the new engine")
        await pilot.pause(0.2)
        assert seen and seen[0][0] == "point-b" and seen[-1][0] == "", seen
        assert "switching to point-b…" not in panel_text(app, "mode")
        assert "point-b" in panel_text(app, "mode")


def test_views_cap_the_debounce_and_name_the_active_modes_scale():
    from console.app import views
    from console.plugins import registry
    from console.types import GestureReading

    reading = GestureReading(3, "Clutch", -4.0, -12.0, 49, 15)
    assert "15/15" in views.render_gesture(views.GestureView(reading)).plain
    assert "49/15" not in views.render_gesture(views.GestureView(reading), lines=1).plain
    specs = tuple(registry().get_mapper("incremental").scale_specs)
    view = views.ScalesView((("s", 0.05),), specs, "FINE")
    assert views.render_scales(view).plain.startswith("fine s = 0.05")
    cwr = tuple(registry().get_mapper("cwr").scale_specs)
    a, b = cwr[0], next(x for x in cwr if x.name == cwr[0].ratio_with)
    assert views.scale_header(cwr) == f"ratio {a.label}:{b.label}"  # the declared order
    assert views.scale_header(specs) == "ratio"
    switching = views.render_mode(views.ModeView(), "starting", 2, "demo-imu").plain
    assert switching.splitlines()[1] == "switching to demo-imu…"  # the narrow panel's line


def test_a_disconnected_source_is_named_with_its_reason_in_the_gesture_panel():
    from console.app import views
    from console.types import Snapshot, SourceHealth

    why = "ws://127.0.0.1:6437/v6.json: connection refused — is the tracking service running?"
    snap = Snapshot(sources=(SourceHealth("hands", 0.0, float("inf"), 0, False, why),))
    text = views.render_gesture(views.GestureView.from_snapshot(snap), 36).plain
    assert "hands disconnected" in text and why in text
    status = views.render_status(views.StatusView.from_snapshot(snap), 36, compact=True)
    assert why in status.plain.replace("\n", "")  # in full after the row it cut


def test_quit_prints_one_line_per_recording_on_the_terminal(tmp_path):
    """A real console on a pseudo-terminal: q, y; the terminal then shows the recording's
    path, duration, trials and the report command."""
    env = {**os.environ, "TELEOP_USER_DIR": str(tmp_path), "TERM": "xterm-256color"}
    pid, master = pty.fork()
    if pid == 0:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        os.chdir(ROOT)
        os.execve(sys.executable, [sys.executable, "-m", "console.cli", "console",
                                   "--profile", "profiles/demo-point.toml"], env)
    fcntl_winsize(master, 24, 80)
    seen = b""

    def read_until(needle: bytes, timeout_s: float) -> bool:
        nonlocal seen
        deadline = time.monotonic() + timeout_s
        while needle not in seen and time.monotonic() < deadline:
            ready, _, _ = select.select([master], [], [], 0.05)
            if ready:
                try:
                    seen += os.read(master, 65536)
                except OSError:
                    break
        return needle in seen

    try:
        assert read_until(b".mcap", 30.0), seen[-2000:]  # the engine records
        time.sleep(1.0)
        os.write(master, b"t")
        time.sleep(0.5)
        os.write(master, b"q")
        assert read_until(b"Quit?", 10.0), seen.decode(errors="replace")[-300:]
        os.write(master, b"y")
        assert read_until(b"teleop report", 20.0), seen[-3000:]
        read_until(b"\x00never", 1.0)
        _, status = os.waitpid(pid, 0)
        pid = 0
        assert os.waitstatus_to_exitcode(status) == 0
    finally:
        if pid:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
        os.close(master)
    tail = seen.decode(errors="replace").split("teleop console: recorded ")[-1]
    files = list((tmp_path / "recordings").glob("*.mcap"))
    assert len(files) == 1 and str(files[0]) in tail, (files, tail)
    assert "1 trial" in tail and f"teleop report {files[0]}" in tail, tail


def fcntl_winsize(fd: int, rows: int, cols: int) -> None:
    """Set the pty's window size."""
    import fcntl
    import termios

    fcntl.ioctl(fd, termios.TIOCSWINSZ, struct.pack("HHHH", rows, cols, 0, 0))


def test_a_refused_leap_connection_says_where_and_what_to_check(tmp_path):
    """leap-ws on a port nobody listens on: the status row's reason, the gesture panel
    and a headless run's STALE_INPUT all say the connection was refused and why."""
    import socket

    from console.app import views
    from console.engine import run_headless
    from console.interfaces import PluginContext
    from console.plugins import registry
    from console.types import Snapshot

    if "leap-ws" not in registry().names("input"):
        pytest.skip("leap-ws is not installed")
    with socket.socket() as s:  # a free port, closed again: connections are refused
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    url = f"ws://127.0.0.1:{port}/v6.json"
    want = f"connection refused on 127.0.0.1:{port} — is the tracking service running"
    src = registry().get_input_source("leap-ws")({"url": url, "reconnect_s": 0.1},
                                                 PluginContext(role="hands"))
    src.open()
    try:
        t_end = time.monotonic() + 5.0
        while want not in src.health(time.monotonic_ns()).error:
            assert time.monotonic() < t_end, src.health(time.monotonic_ns())
            time.sleep(0.02)
        health = src.health(time.monotonic_ns())
    finally:
        src.close()
    snap = Snapshot(sources=(health,))
    for width in (36, 60, 120):  # the reason whole at every width
        status = views.render_status(views.StatusView.from_snapshot(snap), width, True).plain
        assert want in status.replace("\n", "") or want in status, (width, status)
    assert want in views.render_gesture(views.GestureView.from_snapshot(snap), 36).plain
    profile = load_profile("demo-leap", overrides=[
        'input.hand.plugin="leap-ws"', f'input.hand.url="{url}"', "input.hand.reconnect_s=0.1",
        'backend.plugin="point"', 'task.plugin="free"'])
    report = run_headless(profile, seed=0, duration_s=1.0)
    assert report["safety_events"].get("STALE_INPUT") and want in report[
        "stale_input_reason"], report


async def test_footer_keys_are_clickable_and_modals_show_their_own_keys():
    from textual.widgets._footer import FooterKey

    app = create_app(demo(), engine="inline")
    async with app.run_test(size=(80, 24)) as pilot:
        await started(pilot)
        await press(pilot, "r")
        await until(pilot, lambda: app.screen is not app.dashboard, what="the confirm modal")
        await pilot.pause(0.2)
        footer = screen_text(app).splitlines()[-1]
        assert "y Yes" in footer and "n No" in footer and "trial" not in footer, footer
        await press(pilot, "n")
        await until(pilot, lambda: app.screen is app.dashboard, what="back")
        await pilot.pause(0.2)
        key = next(k for k in app.dashboard.query(FooterKey) if k.action == "estop")
        await pilot.click(key)
        await until(pilot, lambda: Status.ESTOP in app.last.safety.latched, what="ESTOP click")
