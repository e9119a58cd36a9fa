"""Peak hold: the largest magnitude of each force channel over a sliding window."""

from __future__ import annotations

import collections
import math
from typing import Any

PEAK_WINDOW_S = 2.0
"""How long a peak is held (s)."""


class PeakHold:
    """Max of |Fx|, |Fy|, |Fz| and |F| over the last ``window_s`` of engine time.

    A monotonic queue per channel: each tick costs O(1) amortised.
    """

    def __init__(self, window_s: float = PEAK_WINDOW_S) -> None:
        self.window_ns = int(window_s * 1e9)
        self._queues: tuple[collections.deque[tuple[int, float]], ...] = tuple(
            collections.deque() for _ in range(4))

    def add(self, t_ns: int, force: Any) -> None:
        """Take the force (N, in B; a (3,) array or sequence) measured at engine time
        ``t_ns``."""
        fx, fy, fz = force.tolist() if hasattr(force, "tolist") else force
        old = t_ns - self.window_ns
        for q, v in zip(self._queues, (abs(fx), abs(fy), abs(fz), math.hypot(fx, fy, fz)),
                        strict=True):
            if v != v:  # NaN: held as the largest force there is
                v = math.inf
            while q and q[-1][1] <= v:
                q.pop()
            q.append((t_ns, v))
            while q[0][0] <= old:
                q.popleft()

    def peaks(self) -> tuple[float, float, float, float]:
        """The held peaks (N): |Fx|, |Fy|, |Fz|, |F| (0 before any force)."""
        a, b, c, d = (q[0][1] if q else 0.0 for q in self._queues)
        return (a, b, c, d)
