"""The session's event log: short text events, each stamped with session time and origin.

Iterating it yields the texts (``Snapshot.events``); :meth:`EventLog.lines` gives the
stamped ``LogLine``s (``Snapshot.log``) the dashboard's log panel keeps.
"""

from __future__ import annotations

import collections
from collections.abc import Callable, Iterator

from console.types import LOG_ORIGINS, LogLine


class EventLog:
    """The newest ``maxlen`` events; ``clock()`` is the session time (s) of an append."""

    def __init__(self, clock: Callable[[], float], maxlen: int = 12) -> None:
        self.clock = clock
        self._lines: collections.deque[LogLine] = collections.deque(maxlen=maxlen)
        self._seq = 0

    def append(self, text: str, origin: str = "engine") -> None:
        """Add ``text`` from ``origin`` (one of ``LOG_ORIGINS``)."""
        if origin not in LOG_ORIGINS:
            raise ValueError(f"log origin {origin!r} is not one of {LOG_ORIGINS}")
        self._seq += 1
        self._lines.append(LogLine(self._seq, self.clock(), origin, text))

    def __setitem__(self, index: int, text: str) -> None:
        """Rewrite one line's text in place (same number and origin, new time)."""
        old = self._lines[index]
        self._lines[index] = LogLine(old.seq, self.clock(), old.origin, text)

    def __getitem__(self, index: int) -> str:
        return self._lines[index].text

    def __iter__(self) -> Iterator[str]:
        return (line.text for line in self._lines)

    def __len__(self) -> int:
        return len(self._lines)

    def __bool__(self) -> bool:
        return bool(self._lines)

    def __repr__(self) -> str:
        return f"EventLog({list(self)!r})"

    def lines(self) -> tuple[LogLine, ...]:
        """The stamped lines, oldest first."""
        return tuple(self._lines)
