"""Files a user names (a profile, a recording): a regular file is read; anything else is
named, never waited on (opening a FIFO does not wait for a writer)."""

from __future__ import annotations

import os
import stat


def file_kind(mode: int) -> str:
    """What a file of ``st_mode`` ``mode`` is, when not a regular file ("" when it is)."""
    if stat.S_ISREG(mode):
        return ""
    return ("a directory" if stat.S_ISDIR(mode) else "a FIFO" if stat.S_ISFIFO(mode)
            else "a socket" if stat.S_ISSOCK(mode) else "a device")


def open_regular(path: str | os.PathLike) -> tuple[int, str]:
    """Open ``path`` to read, without blocking: (its descriptor, "") for a regular file,
    else (-1, what it is, as ``file_kind`` says) with nothing left open.

    Raises:
        OSError: as ``os.open`` (missing, unreadable, a symbolic link loop).
    """
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    what = file_kind(os.fstat(fd).st_mode)
    if what:
        os.close(fd)
        return -1, what
    return fd, ""
