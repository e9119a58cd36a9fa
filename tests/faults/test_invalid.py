"""INVALID_INPUT stops at once, holds, needs a re-engage, is one event and is counted
(issue 17, item 3).

``bad-source`` sends a +x twist of 0.05 m/s at every tick (500 Hz) and bad values from
0.2 s for 0.05 s: 25 rejected samples in one episode; the episode ends
``safety.valid_resume_s`` (0.2 s) of valid samples later, at 0.45 s, where the mapper
re-anchors before it maps.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from console import cli
from console.app.views import StatusView, render_status
from console.engine import Session
from console.report import main as report_main
from console.types import Status

from .conftest import bad_profile, profile_text, recorded_events, teleop_run

PERIOD = 0.002
REASONS = {"nan": r"twist\[3\] = nan: not finite",
           "huge": r"twist\[3\] = 1e\+30 outside \[-1, 1\]",
           "shape": r"twist has shape \(5,\), expected \(6,\)",
           "outside": r"twist\[3\] = 2 outside \[-1, 1\]",
           "marked": r"the sensor says no"}


def _run(session: Session, ticks: range, at_tick=None) -> list[tuple]:
    """Tick; per tick (t s, code, governed vx, mapper resets, position x)."""
    out = []
    for k in ticks:
        session.tick(k * session.period_ns)
        if at_tick:
            at_tick(k)
        out.append((k * PERIOD, session.safety.code, float(session.state.eef_twist[3]),
                    session.mapper.resets, float(session.state.position[0])))
    return out


@pytest.mark.parametrize("values", list(REASONS))
def test_invalid_input_stops_in_the_same_tick_holds_and_reanchors(values, bad_dir, tmp_path):
    path = tmp_path / "r.mcap"
    session = Session(bad_profile(bad_dir, source=f'values = "{values}"'), plugins_dir=bad_dir,
                      record=path)
    session.open()
    session.start_trial()
    try:
        rows = _run(session, range(400))
        snap = session.snapshot()
    finally:
        session.close()
    first_bad = 100  # t = 0.2 s
    before = rows[first_bad - 1]
    assert before[1] is Status.OK and before[2] == pytest.approx(0.05)
    bad = rows[first_bad]
    assert bad[1] is Status.INVALID_INPUT  # the same tick
    assert bad[2] == pytest.approx(0.05 - 2.5 * PERIOD)  # the stop ramp started
    assert re.search(r"INVALID_INPUT: input src: " + REASONS[values], " ".join(session.events))
    codes = [r[1] for r in rows]
    held = [k for k, c in enumerate(codes) if c is Status.INVALID_INPUT]
    # bad for 25 ticks, then valid_resume_s (0.2 s = 100 ticks) of valid samples
    assert held == list(range(first_bad, first_bad + 125)), (held[0], held[-1])
    assert all(r[2] == 0.0 for r in rows[first_bad + 10:first_bad + 125])  # stopped, held
    resets = [r[3] for r in rows]
    close = first_bad + 125
    assert resets[close] == resets[close - 1] + 1  # re-anchored as the episode closed
    assert resets[-1] == resets[close]
    assert rows[-1][2] == pytest.approx(0.05)  # and drives again on the operator's motion
    assert session.safety_events["INVALID_INPUT"] == 1
    assert dict(session.validity.rejected) == {"src": 25}
    assert snap.rejected == (("src", 25),)
    _, events, safety, _ = recorded_events(path)
    (ep,) = [e for e in events if e.get("event") == "invalid_input"]
    assert ep["source"] == "src" and re.fullmatch(REASONS[values], ep["reason"]), ep
    (back,) = [e for e in events if e.get("event") == "input_valid"]
    assert back["rejected"] == 25 and back["invalid_s"] == pytest.approx(0.25, abs=0.003)
    entered = [s for a, s in zip([{"active": []}, *safety], safety, strict=False)
               if "INVALID_INPUT" in s["active"] and "INVALID_INPUT" not in a["active"]]
    assert len(entered) == 1, safety  # one /safety record opens the episode, not one a tick


def test_a_flapping_source_is_one_episode_and_every_rejection_counts(bad_dir, tmp_path):
    """Every other sample bad for 0.3 s: one INVALID_INPUT event, 75 rejected samples."""
    session = Session(bad_profile(bad_dir), plugins_dir=bad_dir)
    session.open()
    session.start_trial()
    src = session.sources["src"]
    real_read = src.read

    def flapping(now_ns):
        sample = real_read(now_ns)
        k = now_ns // session.period_ns
        if 100 <= k < 250 and k % 2:
            values = {"twist": np.full(6, np.inf)}
            return type(sample)(sample.t_ns, sample.source, sample.kind, values)
        return sample

    src.read = flapping
    try:
        rows = _run(session, range(600))
    finally:
        session.close()
    assert session.safety_events["INVALID_INPUT"] == 1
    assert dict(session.validity.rejected) == {"src": 75}
    held = [k for k, r in enumerate(rows) if r[1] is Status.INVALID_INPUT]
    assert held == list(range(101, 350)), (held[0], held[-1])  # last bad 249, +100 valid
    assert sum(1 for e in session.events if e.startswith("INVALID_INPUT")) == 1


def test_valid_resume_s_is_the_profiles(bad_dir):
    session = Session(bad_profile(bad_dir, source='values = "nan"',
                                  safety="valid_resume_s = 0.0"), plugins_dir=bad_dir)
    session.open()
    session.start_trial()
    try:
        rows = _run(session, range(200))
    finally:
        session.close()
    held = [k for k, r in enumerate(rows) if r[1] is Status.INVALID_INPUT]
    assert held == list(range(100, 125))  # the first valid sample closes it


@pytest.mark.parametrize("realtime", [False, True])
def test_teleop_run_reports_and_records_rejected_samples(realtime, bad_dir, tmp_path, capsys):
    path = tmp_path / "r.mcap"
    extra = ("--realtime",) if realtime else ()
    # real time on a loaded machine may skip periods: a bad window no tick can miss
    source = 'values = "nan"' + ("\nat_s = 0.1\nfor_s = 0.3" if realtime else "")
    code, rep, err = teleop_run(bad_dir, profile_text(source=source), "--duration",
                                "0.6", "--record", str(path), *extra, capsys=capsys)
    assert code == 0 and rep["latched"] == [], (code, err)  # INVALID_INPUT does not latch
    assert rep["safety_events"]["INVALID_INPUT"] == 1, rep["safety_events"]
    n = rep["rejected_samples"]["src"]
    # real time: a sample per tick while the bad window's 0.3 s last on the wall clock
    assert (n == 25) if not realtime else (1 <= n <= 151), n
    assert report_main([str(path)]) == 0
    out = capsys.readouterr().out
    assert f"rejected samples (INVALID_INPUT): src {n} in 1 episode" in out, out
    assert code == cli.EXIT_OK


def test_the_status_panel_shows_the_rejected_count_beside_the_source(bad_dir):
    session = Session(bad_profile(bad_dir, source='values = "outside"'), plugins_dir=bad_dir)
    session.open()
    session.start_trial()
    try:
        _run(session, range(200))
        text = render_status(StatusView.from_snapshot(session.snapshot()), width=80).plain
    finally:
        session.close()
    (row,) = [line for line in text.splitlines() if line.startswith("src")]
    assert row.endswith("ok, 25 rejected"), row
