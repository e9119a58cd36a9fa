"""The dashboard's pure view functions: scale steps, Table 6 rows, bars, the workspace map."""

from __future__ import annotations

import math

import pytest

from console.app import views
from console.types import (
    GestureReading,
    SafetyStatus,
    Snapshot,
    SourceHealth,
    Status,
    TrialResult,
)


def _specs(mapper: str) -> dict:
    """The scale declarations of a first-party mapper, by scale name."""
    from console.plugins import registry

    return {s.name: s for s in registry().get_mapper(mapper).scale_specs}


def test_scale_steps_follow_the_ladder_and_the_eps_rule():
    s, eps = _specs("incremental")["s"], _specs("cwr")
    # s walks the 1-2-5 ladder, which holds the paper's coarse 1.0 and fine 0.05.
    assert s.stepped(1.0, -1) == 0.5
    assert s.stepped(0.1, -1) == 0.05
    assert s.stepped(0.05, +1) == 0.1
    assert s.stepped(0.07, +1) == 0.1  # off-ladder values snap to the next one
    assert s.stepped(0.07, -1) == 0.05
    assert s.stepped(5.0, +1) == 5.0 and s.stepped(0.01, -1) == 0.01
    assert eps["eps_a"].stepped(5.0, +1) == 6.0
    assert eps["eps_l"].stepped(1.0, -1) == 1.0 and eps["eps_l"].stepped(10.0, 1) == 10
    with pytest.raises(ValueError):
        s.stepped(1.0, 2)


def _r(touch=0, out=False, t=60.0, success=True):
    return TrialResult("pick-place", success=success, touch_violations=touch,
                       boundary_violation=out, total_time_s=t)


def test_table6_rows_number_trials_per_ratio_and_mark_the_best():
    results = [("5:3", _r(1, False, 75.2)), ("5:3", _r(0, True, 63.0)),
               ("6:4", _r(0, False, 58.4)), ("6:4", _r(0, False, 50.0, success=False)),
               ("5:3", _r(0, False, 61.0))]
    rows = views.score_rows(results)
    assert [(r.ratio, r.trial) for r in rows] == [("5:3", 1), ("5:3", 2), ("6:4", 1),
                                                  ("6:4", 2), ("5:3", 3)]
    assert [r.boundary for r in rows] == ["In", "Out", "In", "In", "In"]
    assert [r.time for r in rows] == ["01:15", "01:03", "00:58", "00:50", "01:01"]
    # The best of each ratio: 5:3 -> the "In" trial without touches (01:01, not the faster
    # "Out"); 6:4 -> 00:58 (the faster 00:50 failed, so it is not eligible).
    assert [r.best for r in rows] == [False, False, True, False, True]
    assert not any(r.best for r in views.score_rows([("1", _r(t=None)),
                                                     ("1", _r(success=False))]))
    assert views.format_mmss(None) == "--:--" and views.format_mmss(59.6) == "01:00"


def test_force_bar_marks_gate_and_stop_and_colours_the_fill():
    cells = 24  # full scale 1.2 * 70 = 84 N, 3.5 N per cell
    bar = views.force_bar(0.0, 40.0, 70.0, cells)
    assert bar.plain[int(cells * 40 / 84)] == "╎" and bar.plain[int(cells * 70 / 84)] == "┃"
    assert bar.plain.count("█") == 0
    mid = views.force_bar(-45.0, 40.0, 70.0, cells)  # sign ignored: |F| drives the bar
    assert mid.plain.count("█") == round(cells * 45 / 84)
    assert any("yellow" in str(span.style) for span in mid.spans)
    over = views.force_bar(80.0, 40.0, 70.0, cells)
    assert "┃" not in over.plain and any("red" in str(s.style) for s in over.spans)
    assert views.force_bar(math.nan, 40.0, 70.0, cells).plain.count("█") == cells


def test_status_rows_turn_red_when_disconnected_or_stale():
    ok = SourceHealth("hand", 110.0, 0.004, 0, True)
    gone = SourceHealth("arm", 0.0, math.inf, 3, False, "no stream")
    stale = SourceHealth("imu", 100.0, 0.35, 0, True)
    assert not views.source_is_bad(ok)
    assert views.source_is_bad(gone) and views.source_is_bad(stale)
    view = views.StatusView((ok, gone, stale), 412.0, 5, 1000, "/tmp/x.mcap", 3 * 1024 ** 2)
    text = views.render_status(view, 60)
    lines = text.plain.splitlines()
    assert "DISCONNECTED" in lines[2] and "STALE" in lines[3]
    red = [text.plain[s.start:s.end] for s in text.spans if "red" in str(s.style)]
    assert any("arm" in r for r in red) and any("imu" in r for r in red)
    assert not any("hand" in r for r in red)
    assert "missed 5/1000 (0.50 %)" in text.plain and "3.0 MB" in text.plain


def test_a_healthy_sources_note_is_shown_and_survives_the_snapshot():
    note = "clock: newest sample 3.1 ms old, time correction +0.00 ms ±0.05 ms"
    ok = SourceHealth("arm", 100.0, 0.003, 0, True, "", note)
    failing = SourceHealth("leg", 100.0, 0.003, 0, True, "stamps are +4355.0 s off", note)
    view = views.StatusView.from_snapshot(Snapshot(sources=(ok, failing)))
    assert view.sources[0].note == note
    lines = views.render_status(view, 120).plain.splitlines()
    assert lines[1].endswith(f"ok · {note}")
    assert lines[2].endswith("ok: stamps are +4355.0 s off")   # the error, not the note


def test_mode_view_shows_latches_most_severe_first_and_stale_input():
    snap = Snapshot(mode="FINE", safety=SafetyStatus(
        Status.STALE_INPUT, frozenset({Status.STALE_INPUT}),
        frozenset({Status.ESTOP, Status.FORCE_STOP})))
    view = views.ModeView.from_snapshot(snap)
    assert view.latched == ("ESTOP", "FORCE_STOP") and view.stale
    plain = views.render_mode(view).plain
    assert plain.index("FINE") < plain.index("ESTOP") < plain.index("FORCE_STOP")
    assert "STALE_INPUT" in plain
    assert "ENGINE DOWN" in views.render_mode(view, "died").plain


def test_gesture_text_rejected_and_debounce():
    rejected = views.render_gesture(views.GestureView(GestureReading(0, "", -31.0, -12.0, 0, 5)))
    assert "rejected" in rejected.plain and "-31.0 < p0 -12.0" in rejected.plain
    acting = views.render_gesture(views.GestureView(GestureReading(3, "Clutch", -4.0, -12.0,
                                                                   5, 5)))
    assert "3 Clutch" in acting.plain and "5/5" in acting.plain and "acts" in acting.plain


def test_scales_write_the_order_out():
    cwr = tuple(_specs("cwr").values())
    # the paper's order, linear first (eps_l = 5, eps_a = 3 is "5:3"), whatever order the
    # values come in
    for scales in ((("eps_l", 5.0), ("eps_a", 3.0)), (("eps_a", 3.0), ("eps_l", 5.0))):
        text = views.render_scales(views.ScalesView(scales, cwr)).plain
        assert "ε_l : ε_a = 5 : 3" in text and "(linear : angular)" in text, text
        assert "[ ] ε_a" in text and "{ } ε_l" in text
    s = (_specs("incremental")["s"],)
    assert "s = 0.05" in views.render_scales(views.ScalesView((("s", 0.05),), s)).plain
    assert "- = s" in views.render_scales(views.ScalesView((("s", 0.05),), s)).plain
    # a scale without a declaration is shown, with no keys
    assert views.render_scales(views.ScalesView((("gain", 2.0),))).plain == "gain = 2"


def _find(lines, ch):
    return [(c, r) for r, line in enumerate(lines) for c, x in enumerate(line.plain) if x == ch]


def test_workspace_plane_puts_points_where_the_scale_says():
    view = views.WorkspaceView(eef=(0.5, 0.1, 0.2), target=(0.3, -0.1, 0.1),
                               objects=(("cyl", (0.6, 0.0, 0.02)),),
                               goals=(("goal", (0.4, 0.2, 0.0, 0.05)),))
    extent = views.Extent()
    extent.include(view)
    cols, rows = 40, 10
    lines = views.render_plane(view, extent, (0, 1), cols, rows, "")
    # Independent placement: metres per column m fits both spans, rows are 2 m tall.
    lo, hi = extent.lo, extent.hi
    m = max((hi[0] - lo[0]) / cols, (hi[1] - lo[1]) / (2 * rows))
    h0 = (lo[0] + hi[0]) / 2 - m * cols / 2
    v0 = (lo[1] + hi[1]) / 2 - 2 * m * rows / 2

    def expect(p):
        return int((p[0] - h0) / m), rows - 1 - int((p[1] - v0) / (2 * m))

    assert _find(lines, "◆") == [expect(view.eef)]
    assert _find(lines, "×") == [expect(view.target)]
    assert _find(lines, "●") == [expect((0.6, 0.0))]
    ring = _find(lines, "○")
    assert ring, "goal circle drawn"
    for c, r in ring:  # every ring cell lies about one radius from the goal centre
        x, y = h0 + (c + 0.5) * m, v0 + (rows - 1 - r + 0.5) * 2 * m
        assert abs(math.hypot(x - 0.4, y - 0.2) - 0.05) <= 1.5 * m
    side = views.render_plane(view, extent, (0, 2), cols, rows, "")
    assert _find(side, "◆")  # and the side view draws the goal at its height as a bar
    assert _find(side, "═")


def test_extent_only_grows():
    extent = views.Extent()
    extent.include(views.WorkspaceView(eef=(0.4, 0.0, 0.3)))
    first = (list(extent.lo), list(extent.hi))
    extent.include(views.WorkspaceView(eef=(0.41, 0.0, 0.3)))
    assert (extent.lo, extent.hi) == first
    extent.include(views.WorkspaceView(eef=(1.5, 0.0, 0.3)))
    assert extent.hi[0] >= 1.5 and extent.lo == first[0]


def test_scoreboard_keeps_the_best_when_trimming():
    rows = views.score_rows([("5:3", _r(0, False, 40.0))] + [("6:4", _r(2, True, 90.0))] * 9)
    view = views.ScoreboardView(rows, running=0)
    from rich.console import Console

    console = Console(width=60, record=True)
    console.print(views.render_scoreboard(view, lines=5))
    out = console.export_text()
    assert out.count("\n") == 5 and "00:40" in out and "*" in out


def test_status_rows_name_a_source_by_its_declared_display_name():
    from console.plugins import registry

    leap = registry().get_input_source("leap-ws")
    assert leap.display_name  # the live device says what it is
    snap = Snapshot(sources=(SourceHealth("hands", 100.0, 0.01), SourceHealth("imu", 60, 0.01)),
                    source_names=(("hands", leap.display_name),))
    rows = views.render_status(views.StatusView.from_snapshot(snap), width=80).plain.splitlines()
    hands = next(r for r in rows if r.startswith("hands"))
    imu = next(r for r in rows if r.startswith("imu"))
    assert hands.endswith(f"ok · {leap.display_name}") and imu.endswith("ok")
