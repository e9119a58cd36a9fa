"""Trial scoring shared by every task: contact-force statistics and the scoreboard.

``ForceStats`` keeps the force figures every ``TrialResult`` reports. The scoreboard
shows finished trials in the CWR paper's Table 6 layout (backend-agnostic).

One row per trial: the scale setting it ran with (the mapper's ``scale_label()``, e.g.
``"5:4"`` for eps_a:eps_l), the trial number within that setting, picking touch
violations, the boundary verdict ("In" / "Out"), and the total time as mm:ss.
Within each scale setting the best trial is marked ``*``: among trials with a time that
did not fail, the one with the fewest boundary violations, then the fewest touches, then
the shortest time (the first of equals). Trials that never finished or failed are never
best.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from console.types import SafetyStatus, Status, TrialResult


class ForceStats:
    """Max |F| (N), time with |F| ≥ ``threshold_n`` (s), FORCE_STOP latches (count)."""

    def __init__(self, threshold_n: float) -> None:
        self.threshold_n = threshold_n
        self.max_n = 0.0
        self.over_s = 0.0
        self.stops = 0
        self._stopped = False

    def update(self, force: np.ndarray, safety: SafetyStatus, dt: float) -> None:
        """Account one tick of ``dt`` seconds with contact force ``force`` (N, in B)."""
        f = math.hypot(*np.asarray(force).tolist())
        if math.isfinite(f):
            self.max_n = max(self.max_n, f)
            if f >= self.threshold_n:
                self.over_s += dt
        stopped = Status.FORCE_STOP in safety.latched
        self.stops += stopped and not self._stopped
        self._stopped = stopped


@dataclass(frozen=True, slots=True)
class ScoreRow:
    """One scoreboard line.

    Attributes:
        scale: the scale setting label. trial: 1-based number within that setting.
        touch: picking touch violations. boundary: object at rest outside the goal.
        time_s: total time (s), None when the trial never finished.
        success: the task's verdict. best: the best trial of its setting.
        result: the full result.
    """

    scale: str
    trial: int
    touch: int
    boundary: bool
    time_s: float | None
    success: bool | None
    best: bool
    result: TrialResult


def format_time(seconds: float | None) -> str:
    """``mm:ss`` (seconds rounded to the nearest whole second); ``--:--`` for None."""
    if seconds is None:
        return "--:--"
    total = int(round(seconds))
    return f"{total // 60:02d}:{total % 60:02d}"


def _eligible(r: TrialResult) -> bool:
    """A trial that may be best: it has a finite time and did not fail."""
    return r.success is not False and r.total_time_s is not None and math.isfinite(
        r.total_time_s)


def _rank(row: tuple[int, TrialResult]) -> tuple[int, int, float, int]:
    index, r = row
    return (int(r.boundary_violation), r.touch_violations, float(r.total_time_s or 0.0), index)


class Scoreboard:
    """Collects ``(scale label, TrialResult)`` pairs in order and ranks them per scale."""

    def __init__(self, results: Iterable[tuple[str, TrialResult]] = ()) -> None:
        self._results: list[tuple[str, TrialResult]] = []
        for scale, result in results:
            self.add(scale, result)

    def add(self, scale: str, result: TrialResult) -> ScoreRow:
        """Append a finished trial and return its row (with the current best flags)."""
        if not isinstance(result, TrialResult):
            raise TypeError(f"scoreboard rows are TrialResults, not {type(result).__name__}")
        self._results.append((str(scale), result))
        return self.rows()[-1]

    def __len__(self) -> int:
        return len(self._results)

    def rows(self) -> list[ScoreRow]:
        """Every trial in the order added, numbered per scale, best of each scale marked."""
        best: dict[str, int] = {}
        for scale in dict.fromkeys(s for s, _ in self._results):
            timed = [(i, r) for i, (s, r) in enumerate(self._results)
                     if s == scale and _eligible(r)]
            if timed:
                best[scale] = min(timed, key=_rank)[0]
        counts: dict[str, int] = {}
        rows = []
        for i, (scale, r) in enumerate(self._results):
            counts[scale] = counts.get(scale, 0) + 1
            rows.append(ScoreRow(scale, counts[scale], r.touch_violations, r.boundary_violation,
                                 r.total_time_s, r.success, best.get(scale) == i, r))
        return rows

    def best(self, scale: str | None = None) -> ScoreRow | None:
        """The best row of ``scale`` (or over all settings, by the same ranking)."""
        rows = [r for r in self.rows() if _eligible(r.result)
                and (scale is None or r.scale == scale)]
        if not rows:
            return None
        return min(rows, key=lambda r: (int(r.boundary), r.touch, float(r.time_s or 0.0)))

    def format_table(self, ratio_header: str = "Ratio") -> str:
        """The Table 6 layout as text: Ratio | Trial | Touch | Boundary | Time, ``*`` = best."""
        head = (ratio_header, "Trial", "Touch", "Boundary", "Time")
        body = []
        for r in self.rows():
            boundary = "Out" if r.boundary else ("In" if r.time_s is not None else "--")
            body.append((r.scale, str(r.trial), str(r.touch), boundary,
                         format_time(r.time_s) + (" *" if r.best else "")))
        widths = [max(len(h), *(len(row[i]) for row in body)) if body else len(h)
                  for i, h in enumerate(head)]

        def line(cells: tuple[str, ...]) -> str:
            return " | ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)).rstrip()

        sep = "-+-".join("-" * w for w in widths)
        return "\n".join([line(head), sep, *(line(row) for row in body)])
