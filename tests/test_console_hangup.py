"""The console's terminal hangs up while a parent that takes the SIGHUP keeps it running
(``make console`` over an SSH link that drops): the robot is e-stopped, the recording is
closed complete, and the console exits 129. Driven through a real pseudo-terminal."""

from __future__ import annotations

import contextlib
import fcntl
import os
import pty
import select
import signal
import struct
import sys
import termios
import threading
import time
from pathlib import Path

import pytest

from console.recording import open_reader

ROOT = Path(__file__).resolve().parents[1]
# The session leader catches SIGHUP and waits for its child, as GNU make does.
WRAPPER = """
import signal, subprocess, sys
signal.signal(signal.SIGHUP, lambda *_: None)
sys.exit(subprocess.call(sys.argv[1:]))
"""


class _Terminal:
    """The pty's master side, read all the time by a thread (as a terminal emulator
    does), so the console never blocks writing a frame, until ``hang_up`` closes it."""

    def __init__(self, master: int) -> None:
        self.master, self.seen = master, b""
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._drain, daemon=True)
        self._thread.start()

    def _drain(self) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([self.master], [], [], 0.05)
            if ready:
                try:
                    self.seen += os.read(self.master, 65536)
                except OSError:
                    return

    def wait_for(self, needle: bytes, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while needle not in self.seen and time.monotonic() < deadline:
            time.sleep(0.05)
        return needle in self.seen

    def hang_up(self) -> None:
        self._stop.set()
        self._thread.join()
        os.close(self.master)


def _console_on_a_pty(tmp_path: Path) -> tuple[int, int]:
    """(pid of the session leader, the pty's master fd) of a console on demo-point."""
    env = {**os.environ, "TELEOP_USER_DIR": str(tmp_path), "TERM": "xterm-256color"}
    pid, master = pty.fork()
    if pid == 0:  # the child: session leader on the pty's slave side
        os.chdir(ROOT)
        os.execve(sys.executable, [sys.executable, "-c", WRAPPER, sys.executable, "-m",
                                   "console.cli", "console", "--profile",
                                   "profiles/demo-point.toml"], env)
    fcntl.ioctl(master, termios.TIOCSWINSZ, struct.pack("HHHH", 30, 100, 0, 0))
    return pid, master


def _exit_after_hangup(pid: int, terminal: _Terminal) -> tuple[int | None, float]:
    """Close the terminal; (exit code or None, seconds until the exit)."""
    t_hup = time.monotonic()
    terminal.hang_up()
    while time.monotonic() < t_hup + 20:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return os.waitstatus_to_exitcode(status), time.monotonic() - t_hup
        time.sleep(0.05)
    return None, time.monotonic() - t_hup


def _kill_group(pid: int) -> None:
    """Leave nothing behind: the leader's process group (console, engine, the recording's
    writer, which finishes the file after the console has gone) gets 10 s to end."""
    deadline = time.monotonic() + 10
    with contextlib.suppress(ProcessLookupError):
        while time.monotonic() < deadline:
            os.killpg(pid, 0)  # ProcessLookupError once every one of them has ended
            time.sleep(0.05)
        os.killpg(pid, signal.SIGKILL)
    with contextlib.suppress(ChildProcessError):
        os.waitpid(pid, 0)


pytestmark = pytest.mark.skipif(sys.platform != "linux",
                                reason="pseudo-terminal hang-up is Linux's here")


@pytest.mark.timing
def test_a_terminal_hangup_estops_closes_the_recording_and_exits_129(tmp_path: Path) -> None:
    pid, master = _console_on_a_pty(tmp_path)
    terminal = _Terminal(master)
    try:
        recordings = tmp_path / "recordings"
        deadline = time.monotonic() + 120
        while not (recordings.is_dir() and any(p.stat().st_size > 2000
                                               for p in recordings.glob("*.mcap"))):
            assert time.monotonic() < deadline, "the console never started recording"
            time.sleep(0.1)
        time.sleep(1.0)
        code, exit_s = _exit_after_hangup(pid, terminal)
    finally:
        _kill_group(pid)
    assert code == 129, f"exit {code} {exit_s:.1f} s after the hang-up"
    assert exit_s < 5.0, f"exited {exit_s:.1f} s after the hang-up"
    [path] = recordings.glob("*.mcap")
    rec = open_reader(path)
    assert rec.complete and rec.damage == [], rec.damage
    commands = [m.payload.get("command") for m in rec.messages(["/trial/events"])
                if m.payload.get("event") == "operator"]
    assert commands == ["estop"], commands  # the engine latched ESTOP before it closed


def test_a_terminal_that_hangs_up_while_the_console_starts_ends_it(tmp_path: Path) -> None:
    pid, master = _console_on_a_pty(tmp_path)
    terminal = _Terminal(master)
    try:
        assert terminal.wait_for(b"\x1b[", 60)  # the first output: it has a terminal
        code, exit_s = _exit_after_hangup(pid, terminal)
    finally:
        _kill_group(pid)
    assert code == 129, f"exit {code} {exit_s:.1f} s after the hang-up"
