"""The session's stamped event log and the force peak hold, against plain references."""

from __future__ import annotations

import numpy as np
import pytest

from console.app import views
from console.engine.eventlog import EventLog
from console.engine.peaks import PeakHold
from console.types import LogLine


def test_event_log_stamps_time_and_origin_and_reads_as_texts():
    now = [0.0]
    log = EventLog(lambda: now[0], maxlen=3)
    log.append("START: STANDBY → COARSE", "device")
    now[0] = 1.25
    log.append("stall: mapper")
    log[-1] = "stall ×2: mapper"  # rewritten in place: same number, new time
    assert list(log) == ["START: STANDBY → COARSE", "stall ×2: mapper"]
    assert log.lines() == (LogLine(1, 0.0, "device", "START: STANDBY → COARSE"),
                           LogLine(2, 1.25, "engine", "stall ×2: mapper"))
    for k in range(3):
        log.append(f"e{k}", "key")
    assert [x.seq for x in log.lines()] == [3, 4, 5] and len(log) == 3
    with pytest.raises(ValueError, match="origin 'robot'"):
        log.append("x", "robot")


def test_peak_hold_is_the_max_of_the_last_two_seconds():
    rng = np.random.default_rng(4)
    hold = PeakHold(2.0)
    times = np.cumsum(rng.integers(1_000_000, 12_000_000, 3000))  # late ticks too (ns)
    forces = rng.normal(0.0, 10.0, (3000, 3))
    forces[1234] = (0.0, 0.0, 95.9)  # one tick's spike
    for k, (t, f) in enumerate(zip(times, forces, strict=True)):
        hold.add(int(t), f if k % 2 else tuple(f))  # an array or a tuple
        window = forces[(times > t - 2_000_000_000) & (times <= t)]
        want = (*np.abs(window).max(axis=0), np.linalg.norm(window, axis=1).max())
        assert hold.peaks() == pytest.approx(want, rel=1e-12), k
    assert PeakHold().peaks() == (0.0, 0.0, 0.0, 0.0)


def test_force_bar_marks_the_held_peak_beyond_the_fill():
    bar = views.force_bar(10.0, 40.0, 70.0, 42, peak=80.0).plain
    assert bar.count("▌") == 1 and bar.index("▌") == round(42 * 80.0 / 84.0) - 1
    assert "▌" not in views.force_bar(80.0, 40.0, 70.0, 42, peak=80.0).plain  # covered
    text = views.render_forces(views.ForcesView((0.0, 0.0, 10.0), peak=(0, 0, 95.9, 95.9)))
    assert "peak 95.9 N" in text.plain


def test_log_lines_wrap_whole_and_keep_the_newest():
    lines = [LogLine(k, 1.5 * k, "key", f"message {k} " + "word " * 8) for k in range(1, 6)]
    rows = views.render_log(lines, width=36, height=7).plain.splitlines()
    assert len(rows) <= 7
    assert rows[0].split()[:2] == [views.format_session_time(rows_time := 1.5 * int(
        rows[0].split()[3])), "key"], rows  # the top row begins a line: never a tail
    newest = " ".join(r[views.LOG_INDENT:].strip() for r in rows[-4:])
    assert "message 5 " + "word " * 7 + "word" in newest, rows  # whole, never cut with …
    assert rows_time == 7.5 and views.format_session_time(75.04) == "1:15.0"
