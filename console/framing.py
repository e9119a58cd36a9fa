"""Length-prefixed frames over a pipe: the recorder's hand-over to its writer process.

A frame is an 8-byte header ``HEADER`` (``<II``: n, m), then n bytes of a value in
``marshal`` format (builtins only: no pickle, nothing a peer could make run), then m
bytes of raw data (e.g. float64 arrays), which travel without being copied into the
value. One writer and one reader per pipe; neither needs a thread.

Writing (``FrameWriter``): ``put`` queues a frame, ``write`` hands what the pipe takes to
the kernel in one ``writev`` and never blocks (the fd is made non-blocking): the caller
keeps its deadlines, and decides what to do while the pipe is full (``wait_writable``).

Reading (``FrameReader``): ``next(timeout)`` returns the next whole frame. With ``poll_s``
(default ``POLL_S``) it reads what has arrived every ``poll_s`` seconds instead of
sleeping in ``select``: then the writer's writes wake nobody (a wake-up is an interrupt
to the other core, ≈40 µs of a tick in a VM). With ``poll_s=None`` it waits in ``select``
(lowest latency, for a peer that must answer at once).

Example::

    r, w = os.pipe()
    out = FrameWriter(w)
    out.put(("batch", 3), b"\\0" * 24, weight=3)
    while out.pending:
        out.write()                 # BlockingIOError: the pipe is full, try later
    value, data = FrameReader(r).next(timeout=1.0)   # ("batch", 3), 24 bytes
"""

from __future__ import annotations

import contextlib
import marshal
import os
import select
import struct
import time
from collections import deque
from itertools import islice
from typing import Any

HEADER = struct.Struct("<II")
"""A frame's header: bytes of its marshalled value, then bytes of its raw data."""
POLL_S = 0.01
"""``FrameReader`` looks for new frames this often (s) unless told to wait in select."""
_PARTS = 16
"""Queue items per ``writev`` (a frame is two or three)."""


class FrameWriter:
    """Frames queued for a pipe fd and written as the pipe takes them.

    Args:
        fd: the pipe's write end (set non-blocking here; the caller keeps it open).
        pipe_bytes: grow the pipe's buffer to this many bytes (Linux ``F_SETPIPE_SZ``;
            elsewhere, or when refused, the buffer stays as it is).
    """

    def __init__(self, fd: int, pipe_bytes: int | None = None) -> None:
        if pipe_bytes is not None:
            with contextlib.suppress(OSError, ImportError, AttributeError):
                import fcntl

                fcntl.fcntl(fd, 1031, pipe_bytes)  # F_SETPIPE_SZ
        os.set_blocking(fd, False)
        self.fd = fd
        self._queue: deque = deque()  # [memoryview, weight, offset written]

    @property
    def pending(self) -> bool:
        """Some queued bytes are not yet in the pipe."""
        return bool(self._queue)

    def put(self, value: Any, data: bytes | bytearray | memoryview = b"",
            weight: int = 0) -> None:
        """Queue one frame: ``value`` (builtins; marshalled now) and ``data`` (not copied:
        do not change it until written). ``weight`` (e.g. messages in the frame) is
        returned by the ``write`` call that finishes the frame."""
        blob = marshal.dumps(value)  # version 4: an object met again is a reference
        q = self._queue
        q.append([memoryview(HEADER.pack(len(blob), len(data))), 0, 0])
        if len(data):  # (an empty item would stay at the queue's head)
            q.append([memoryview(blob), 0, 0])
            q.append([memoryview(data), weight, 0])
        else:
            q.append([memoryview(blob), weight, 0])

    def discard(self) -> None:
        """Drop every queued byte (the reader is gone: nothing will take them)."""
        self._queue.clear()

    def write(self) -> int:
        """One ``writev`` of what is queued; the weight of the frames it finished.

        Raises:
            BlockingIOError: the pipe is full (nothing written).
            OSError: the reader is gone (``BrokenPipeError``) or the fd is bad.
        """
        q = self._queue
        k = os.writev(self.fd, [view[off:] for view, _, off in islice(q, _PARTS)])
        done = 0
        while k:
            item = q[0]
            view, weight, off = item
            if k < len(view) - off:
                item[2] = off + k
                break
            k -= len(view) - off
            q.popleft()
            done += weight
        return done

    def wait_writable(self, timeout: float, readable: list[int] | tuple = ()) -> list[int]:
        """Wait up to ``timeout`` (s) until the pipe takes bytes or one of the
        ``readable`` fds has input (e.g. the peer's replies, which it may block on
        until read); returns those of ``readable`` that have."""
        r, _, _ = select.select(list(readable), [self.fd], [], timeout)
        return r


class FrameReader:
    """Whole frames from a pipe fd, with a timeout.

    Args:
        fd: the pipe's read end (set non-blocking here).
        poll_s: read what has arrived this often (s); None: wait in ``select``.

    Attributes:
        eof: the writer closed its end and every whole frame has been returned by now
            or is buffered (``next`` returns None once they are all taken).
    """

    def __init__(self, fd: int, poll_s: float | None = POLL_S) -> None:
        os.set_blocking(fd, False)
        self.fd = fd
        self.poll_s = poll_s
        self.eof = False
        self._buf = b""
        self._pos = 0

    def next(self, timeout: float) -> tuple[Any, memoryview] | None:
        """The next frame's (value, raw data); None after ``timeout`` (s) or at the end
        of input. A partial frame at the end of input is dropped.

        Raises:
            ValueError: the bytes are not a frame (the value does not unmarshal).
        """
        deadline = time.monotonic() + timeout
        head = HEADER.size
        while True:
            buf, pos = self._buf, self._pos
            if len(buf) - pos >= head:
                n, m = HEADER.unpack_from(buf, pos)
                end = pos + head + n
                if len(buf) - end >= m:
                    self._pos = end + m
                    return marshal.loads(buf[pos + head:end]), memoryview(buf)[end:end + m]
            if self.eof:
                return None
            try:
                chunk = os.read(self.fd, 1 << 20)
            except BlockingIOError:
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                if self.poll_s is None:
                    select.select([self.fd], [], [], left)
                else:
                    time.sleep(min(self.poll_s, left))
                continue
            if not chunk:
                self.eof = True
            self._buf = buf[pos:] + chunk
            self._pos = 0


def child_env() -> dict[str, str]:
    """The environment for a ``python -P -m console...`` child (the engine process, the
    recording's writer): this process's, with this console's folder first on
    ``PYTHONPATH`` (and no empty entry, which Python would read as the working folder)."""
    env = dict(os.environ)
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
    return env
