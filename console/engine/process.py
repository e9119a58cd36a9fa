"""The engine's own OS process: ``python -m console.engine.process COMMANDS_FD SNAPSHOTS_FD``.

Started by ``ProcessEngine``. The first frame on the command pipe says what to run; the
frames after it are ``OperatorCommand``s. Snapshots (and, on failure, one ``("error",
text)``) go out on the snapshot pipe. The end of the command pipe, or a new parent, means
the console is gone: the loop stops, the robot is held, the recording closed.
"""

from __future__ import annotations

import collections
import os
import select
import signal
import sys
import time
import traceback
from typing import Any

from console.engine.commands import OperatorCommand
from console.engine.session import Session
from console.engine.transport import _FrameReader, _FrameWriter, _serve
from console.errors import ConsoleError, EngineError
from console.types import Snapshot

START_TIMEOUT_S = 60.0
"""How long the process waits for its first frame (what to run)."""


def main(argv: list[str]) -> int:
    """Run the engine the first command frame describes; the exit status (1: it failed)."""
    commands, snapshots = _FrameReader(int(argv[0])), _FrameWriter(int(argv[1]))
    parent = os.getppid()
    pending: collections.deque[Any] = collections.deque()
    last_check = [0.0]

    def parent_alive() -> bool:
        now = time.monotonic()
        if now - last_check[0] < 0.1:
            return True
        last_check[0] = now
        return not commands.eof and os.getppid() == parent

    def next_command() -> OperatorCommand | None:
        if not pending:
            pending.extend(commands.items())
        return pending.popleft() if pending else None

    def publish(snap: Snapshot) -> None:
        snapshots.put(("snapshot", snap))  # dropped while the UI is behind: it wants the newest

    signal.signal(signal.SIGTERM, _terminated)
    try:
        start = _first_frame(commands, pending)
        sys.path[:] = start["sys_path"]  # the console's plugins import as they do there
        session = Session(start["profile"], seed=start["seed"], record=start["record"],
                          realtime=True, own_process=True, core=start["core"],
                          foxglove=tuple(start["foxglove"]) if start.get("foxglove") else None)
        _serve(session, next_command, publish, parent_alive, start["viewer"], own_core=True)
    except BaseException as exc:
        text = str(exc) if isinstance(exc, ConsoleError) else "".join(
            traceback.format_exception_only(type(exc), exc)).strip()
        snapshots.put_final(("error", text), timeout_s=0.5)
        return 1
    return 0


def _first_frame(commands: _FrameReader, pending: collections.deque[Any]) -> dict[str, Any]:
    """The start frame; frames that came with it go to ``pending``.

    Raises:
        EngineError: none within ``START_TIMEOUT_S``, or the console closed the pipe first.
    """
    end = time.monotonic() + START_TIMEOUT_S
    while not pending:
        pending.extend(commands.items())
        if not pending and (commands.eof or time.monotonic() > end):
            raise EngineError("engine process: the console sent nothing to run")
        if not pending:
            select.select([commands.fileno()], [], [], 0.1)
    return pending.popleft()


def _terminated(signum: int, frame: Any) -> None:
    """SIGTERM in the engine process unwinds the loop, so the session still closes (robot
    held, recording finished, the core's idle states given back)."""
    raise SystemExit(f"engine process terminated (signal {signum})")


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
