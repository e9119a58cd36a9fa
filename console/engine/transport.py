"""The engine's two transports (same API, ``EngineHandle``; DESIGN.md §3).

``inline`` runs the session in a thread of this process (tests, embedding); ``process``
runs it in its own OS process (the UI), ``python -m console.engine.process``, sending
immutable ``Snapshot``s out and taking ``OperatorCommand``s in, each pickled in a
``console.framing`` frame on a pipe of its own. A process engine whose parent dies stops
the robot, closes its recording and exits within 1 s.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import queue
import select
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from console.engine.commands import CommandKind, OperatorCommand
from console.engine.realtime import loop_core
from console.engine.session import Session
from console.errors import ConsoleError, EngineError
from console.framing import FrameReader, FrameWriter, child_env
from console.profiles import Profile
from console.types import Snapshot


class EngineHandle:
    """The UI's side of an engine: newest snapshot out, operator commands in."""

    def latest(self) -> Snapshot | None:
        """The newest snapshot (non-blocking), or None before the first."""
        raise NotImplementedError

    def send(self, command: OperatorCommand) -> None:
        """Queue an operator command (non-blocking)."""
        raise NotImplementedError

    def alive(self) -> bool:
        """True while the engine runs."""
        raise NotImplementedError

    def error(self) -> str:
        """Why the engine stopped ("" while alive or after a clean stop)."""
        raise NotImplementedError

    def close(self, timeout_s: float = 2.0) -> None:
        """Stop the engine (robot held, recording closed) and wait for it."""
        raise NotImplementedError


def _serve(session: Session, commands: Callable[[], OperatorCommand | None],
           publish: Callable[[Snapshot], None], keep_going: Callable[[], bool],
           viewer_wanted: bool = False, own_core: bool = False) -> None:
    """The engine side of both transports: real-time ticks, commands, snapshots, and the
    backend's viewer (synced at the snapshot rate) when asked for.

    With ``own_core`` the loop's thread claims real-time scheduling
    (``Session.claim_loop_thread(alone=True)``: ``loop_core``'s core to itself, ``SCHED_FIFO``
    where permitted) once every helper has started — the recording's writer process, the
    viewer's thread — because new threads and processes inherit their creator's core and
    policy, and those belong elsewhere (the claim moves them there).
    """
    every = max(1, int(round(1.0 / (session.profile.engine["snapshot_hz"] * session.period_s))))
    quit_flag = [False]
    urgent = [False]  # a command was applied: publish right after the next tick shows it
    viewer = None

    def between() -> None:
        if urgent[0] or session.ticks % every == 0:
            publish(session.snapshot())
            urgent[0] = False
            if viewer is not None:
                viewer.sync()
        pending = []
        while (cmd := commands()) is not None:
            if cmd.kind == CommandKind.QUIT:
                quit_flag[0] = True
                break
            pending.append(cmd)
        urgent[0] = session.between_ticks(pending) or urgent[0]

    session.open()
    try:
        if viewer_wanted:
            try:
                viewer = session.backend.open_viewer()
            except ConsoleError as exc:
                session.events.append(f"viewer: {exc}")
        publish(session.snapshot())
        if own_core:
            session.claim_loop_thread(alone=True)
        session.run_realtime(until=lambda: quit_flag[0] or not keep_going(), between=between)
        publish(session.snapshot())
    finally:
        if viewer is not None:
            viewer.close()
        session.close()


class InlineEngine(EngineHandle):
    """The engine in a thread of this process (tests and embedding)."""

    def __init__(self, session: Session, viewer: bool = False) -> None:
        self._commands: queue.SimpleQueue[OperatorCommand] = queue.SimpleQueue()
        self._latest: Snapshot | None = None
        self._stop = threading.Event()
        self._error = ""
        self.session = session

        def target() -> None:
            try:
                _serve(session, self._next, self._publish, lambda: not self._stop.is_set(),
                       viewer)
            except Exception as exc:
                self._error = f"engine stopped: {type(exc).__name__}: {exc}"

        self._thread = threading.Thread(target=target, name="teleop-engine", daemon=True)
        self._thread.start()

    def _next(self) -> OperatorCommand | None:
        try:
            return self._commands.get_nowait()
        except queue.Empty:
            return None

    def _publish(self, snap: Snapshot) -> None:
        self._latest = snap

    def latest(self) -> Snapshot | None:
        return self._latest

    def send(self, command: OperatorCommand) -> None:
        self._commands.put(command)

    def alive(self) -> bool:
        return self._thread.is_alive()

    def error(self) -> str:
        return self._error

    def close(self, timeout_s: float = 2.0) -> None:
        self._stop.set()
        self._thread.join(timeout_s)


_PICKLED = "pickle"
"""The ``console.framing`` value of the engine's frames: the item is pickled in the data."""


class _FrameWriter:
    """A pipe's writing end, one pickled item a ``console.framing`` frame: the engine's
    snapshots (written from the loop thread, never blocking) and the UI's commands
    (``send``: never dropped). Both processes are this console's own, so pickle is safe
    here (the recorder's writer, a peer of another kind, gets marshal only).

    ``multiprocessing.Queue`` pickles and writes in a feeder thread; when the OS preempts
    that thread while it holds the GIL, the real-time loop waits for the GIL (a priority
    inversion: with the dashboard up it cost 5× the headless missed deadlines). Here the
    loop pickles (≈10 µs) and writes what the non-blocking pipe takes; while a frame waits
    for room, newer snapshots are dropped (the UI only wants the newest).
    """

    def __init__(self, conn: Any) -> None:
        """``conn``: a file descriptor (closed by ``close``) or an object with ``fileno()``."""
        self._conn = conn  # keeps the descriptor open
        self._fd = conn if isinstance(conn, int) else conn.fileno()
        self._out = FrameWriter(self._fd, pipe_bytes=1 << 20)  # non-blocking, 1 MiB of slack

    def put(self, item: Any) -> bool:
        """Send ``item`` unless an earlier frame still waits for room (then drop it)."""
        if self._out.pending and not self._flush():
            return False
        self._out.put(_PICKLED, pickle.dumps(item, protocol=pickle.HIGHEST_PROTOCOL))
        self._flush()
        return True

    def send(self, item: Any) -> None:
        """Send ``item`` after anything pending, never dropping it: what the pipe does not
        take now waits for the next ``send`` or ``flush``."""
        self._out.put(_PICKLED, pickle.dumps(item, protocol=pickle.HIGHEST_PROTOCOL))
        self._flush()

    def flush(self) -> None:
        """Write what the pipe takes of the pending frames (non-blocking)."""
        if self._out.pending:
            self._flush()

    def close(self) -> None:
        """Close the descriptor given as an int (the reader sees the end)."""
        if isinstance(self._conn, int):
            with contextlib.suppress(OSError):
                os.close(self._conn)

    def put_final(self, item: Any, timeout_s: float) -> None:
        """Send ``item`` after anything pending, waiting up to ``timeout_s`` for room."""
        end = time.monotonic() + timeout_s
        while not self.put(item):  # False while an earlier frame still waits for room
            if time.monotonic() > end:
                return
            self._out.wait_writable(0.05)
        while self._out.pending and not self._flush() and time.monotonic() < end:
            self._out.wait_writable(0.05)

    def _flush(self) -> bool:
        """Write what the pipe takes; True when nothing is left pending."""
        try:
            while self._out.pending:
                self._out.write()
        except BlockingIOError:
            return False
        except OSError:  # the UI is gone; the parent check ends the loop
            self._out.discard()
        return True


class _FrameReader:
    """A pipe's reading end (the UI's snapshots, the engine's commands): every whole
    ``console.framing`` frame read so far, unpickled, without blocking. ``eof``: the
    writing end is closed."""

    def __init__(self, conn: Any) -> None:
        """``conn``: a file descriptor or an object with ``fileno()``."""
        self._conn = conn
        self._fd = conn if isinstance(conn, int) else conn.fileno()
        self._in = FrameReader(self._fd)  # non-blocking

    @property
    def eof(self) -> bool:
        """The writer closed its end (frames read before may still be taken)."""
        return self._in.eof

    def fileno(self) -> int:
        """The descriptor read (-1 once closed)."""
        return self._fd

    def close(self) -> None:
        """Close the descriptor given as an int; ``items`` finds nothing from then on."""
        if isinstance(self._conn, int) and self._fd >= 0:
            with contextlib.suppress(OSError):
                os.close(self._fd)
        self._fd = -1

    def items(self) -> list[Any]:
        """The frames that arrived since the last call (oldest first)."""
        out = []
        while self._fd >= 0:
            try:
                frame = self._in.next(0.0)
            except OSError:
                break
            if frame is None:
                break
            out.append(pickle.loads(frame[1]))
        return out


class _EngineProcess(subprocess.Popen):
    """The engine's OS process, answering as ``multiprocessing.Process`` does."""

    def is_alive(self) -> bool:
        return self.poll() is None

    @property
    def exitcode(self) -> int | None:
        """None while it runs; the exit status, or -N after signal N."""
        return self.poll()

    def join(self, timeout: float | None = None) -> None:
        """Wait up to ``timeout`` (s) for the process to end, returning as soon as it has
        (``Popen.wait`` polls with sleeps of up to 50 ms)."""
        if self.poll() is not None:
            return
        try:
            fd = os.pidfd_open(self.pid)  # readable once the process has ended (Linux ≥ 5.3)
        except (OSError, AttributeError):
            fd = -1
        if fd >= 0:
            try:
                select.select([fd], [], [], timeout)
            finally:
                os.close(fd)
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.wait(0 if fd >= 0 else timeout)


class ProcessEngine(EngineHandle):
    """The engine in its own OS process, ``python -m console.engine.process``, for the UI.

    The child imports only its own module, never this process's ``__main__``: a script
    without a ``__main__`` guard, or read from stdin, starts one too. What it runs (the
    profile, seed, recording, viewer, core, and this process's ``sys.path``) is the first
    frame on its command pipe; ``core``: the loop's CPU core (None: ``loop_core``'s choice
    here).

    Raises:
        EngineError: the process cannot be started.
    """

    def __init__(self, profile: Profile, *, seed: int | None = None,
                 record: str | Path | None = None, viewer: bool = False,
                 core: int | None = None, foxglove: tuple[str, int] | None = None) -> None:
        if core is None and hasattr(os, "sched_getaffinity"):
            core = loop_core(os.sched_getaffinity(0))
        self._latest: Snapshot | None = None
        self._error = ""
        self._closing = False
        command_in, command_out = os.pipe()
        snapshot_in, snapshot_out = os.pipe()
        try:
            # -P: the working folder stays off sys.path until the parent's path is set
            self.process = _EngineProcess(
                [sys.executable, "-P", "-m", "console.engine.process", str(command_in),
                 str(snapshot_out)], pass_fds=(command_in, snapshot_out),
                stdin=subprocess.DEVNULL, env=child_env())
        except OSError as exc:
            os.close(command_out)
            os.close(snapshot_in)
            raise EngineError(f"cannot start the engine process: {exc}") from exc
        finally:
            os.close(command_in)  # the child has its copies; EOF when either side exits
            os.close(snapshot_out)
        self._commands = _FrameWriter(command_out)
        self._snapshots = _FrameReader(snapshot_in)
        self._commands.send({"profile": profile, "seed": seed,
                             "record": str(record) if record else None, "viewer": viewer,
                             "core": core, "sys_path": list(sys.path),
                             "foxglove": list(foxglove) if foxglove else None})

    def _drain(self) -> None:
        for kind, item in self._snapshots.items():
            if kind == "snapshot":
                self._latest = item
            else:
                self._error = str(item)

    def latest(self) -> Snapshot | None:
        self._commands.flush()
        self._drain()
        return self._latest

    def send(self, command: OperatorCommand) -> None:
        self._commands.send(command)

    def alive(self) -> bool:
        return self.process.is_alive()

    def error(self) -> str:
        self._drain()
        if self._error:
            return self._error
        code = self.process.exitcode
        if code is None or self._closing or code == 0:
            return ""
        return (f"engine process died (signal {-code})" if code < 0
                else f"engine process exited with code {code}")

    def close(self, timeout_s: float = 2.0) -> None:
        self._closing = True
        if self.process.is_alive():
            self._commands.send(OperatorCommand(CommandKind.QUIT))
            self.process.join(timeout_s)
        if self.process.is_alive():
            self.process.terminate()
            self.process.join(1.0)
        if self.process.is_alive():  # stuck where SIGTERM's handler cannot run
            self.process.kill()
            self.process.join(1.0)
        self._commands.close()
        self._drain()
        self._snapshots.close()


def start_engine(profile: Profile, *, transport: str = "process", seed: int | None = None,
                 record: str | Path | None = None, viewer: bool = False,
                 core: int | None = None,
                 foxglove: tuple[str, int] | None = None) -> EngineHandle:
    """Start a real-time engine for the UI.

    Args:
        profile: the validated profile.
        transport: ``"process"`` (its own OS process) or ``"inline"`` (a thread here).
        seed: session seed. record: MCAP path (None = no recording).
        viewer: also open the backend's viewer (MuJoCo's passive viewer) in the engine.
        core: the CPU core the loop takes (None: ``loop_core``'s choice).
        foxglove: (host, port) to stream to Foxglove live (``Session``'s); None: off.
    """
    if transport == "process":
        return ProcessEngine(profile, seed=seed, record=record, viewer=viewer, core=core,
                             foxglove=foxglove)
    if transport == "inline":
        return InlineEngine(Session(profile, seed=seed, record=record, realtime=True,
                                    core=core, foxglove=foxglove), viewer)
    raise EngineError(f"unknown engine transport {transport!r}; transports: process, inline")
