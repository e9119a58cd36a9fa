"""``teleop replay``'s verdicts (issue 20): every result field is compared, ``identical``
only when all are equal; a ``--set`` scale holds over the operator's recorded key presses
unless ``--keep-commands``; "recorded beside it" only when it went there."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from console.engine import OperatorCommand, Session, run_headless
from console.profiles import load_profile
from console.replay import run as replay_run

WALL = ["input.script.waypoints=[0.4, 0.0, 0.0]", "input.script.speed=0.25",
        "safety.f_max_n=400.0", "safety.f_threshold_n=300.0"]
"""Straight down into the point backend's wall (5000 N/m): no stop at a 400 N limit."""


def _replay(src: Path, out: Path | None, *sets: str, capsys, as_json: bool = False,
            keep: bool = False) -> str:
    args = argparse.Namespace(file=str(src), profile=None, set=list(sets),
                              record=str(out) if out else None, json=as_json,
                              keep_commands=keep)
    assert replay_run(args) == 0
    return capsys.readouterr().out


def test_a_set_that_changes_only_the_force_stops_is_not_identical(tmp_path, capsys):
    src = tmp_path / "wall.mcap"
    original = run_headless(load_profile("demo-point", overrides=WALL), seed=2, record=src,
                            duration_s=2.0)
    assert original["force_stops"] == 0 and original["max_force_n"] > 60.0, original
    same = _replay(src, tmp_path / "same.mcap", capsys=capsys)
    assert "  identical" in same and "differs" not in same, same
    stopped = _replay(src, tmp_path / "stopped.mcap", "safety.f_max_n=60.0",
                      "safety.f_threshold_n=40.0", capsys=capsys)
    assert "identical" not in stopped and "force_stops" in stopped.split("differs in")[1]
    verdict = json.loads(_replay(src, tmp_path / "stopped2.mcap", "safety.f_max_n=60.0",
                                 "safety.f_threshold_n=40.0", capsys=capsys, as_json=True))
    assert not verdict["same"] and verdict["replay"]["force_stops"] >= 1
    assert verdict["differences"]["force_stops"]["original"] == 0
    row = next(line for line in stopped.splitlines() if "max_force_n" in line).split()
    assert all(len(v.partition(".")[2]) <= 3 for v in row[1:]), row  # rounded to 0.001


def _console_session(path: Path) -> None:
    """A console's engine on demo-point: the operator sets the scale to 0.5, then runs a
    trial the task ends."""
    from test_replay import serve_script

    script = {20: OperatorCommand("set_scale", ("scale", 0.5)), 40: OperatorCommand("trial"),
              1400: OperatorCommand("quit")}
    serve_script(Session(load_profile("demo-point"), seed=3, record=path, realtime=True), script)


def test_a_set_scale_holds_over_the_recorded_key_presses_unless_kept(tmp_path, capsys):
    src = tmp_path / "console.mcap"
    _console_session(src)
    same = json.loads(_replay(src, tmp_path / "same.mcap", capsys=capsys, as_json=True))
    assert same["same"] and same["trials"][0]["replay"]["scale"] == "0.5", same["trials"]
    held = _replay(src, None, "mapper.scale=2.0", capsys=capsys)
    assert "skipped 1 recorded scale key press" in held and "scale = 0.5" in held, held
    assert "recorded beside it:" in held
    (tmp_path / "elsewhere").mkdir()
    report = json.loads(_replay(src, tmp_path / "elsewhere" / "held.mcap", "mapper.scale=2.0",
                                capsys=capsys, as_json=True))
    assert report["trials"][0]["replay"]["scale"] == "2", report["trials"]  # what it ran at
    assert len(report["skipped_commands"]) == 1
    kept = json.loads(_replay(src, tmp_path / "kept.mcap", "mapper.scale=2.0", capsys=capsys,
                              as_json=True, keep=True))
    assert kept["skipped_commands"] == [] and kept["trials"][0]["replay"]["scale"] == "0.5"
    text = _replay(src, tmp_path / "elsewhere" / "again.mcap", capsys=capsys)
    assert "recorded to:" in text and "beside" not in text, text


def test_a_long_replay_draws_a_progress_bar_and_clears_it(tmp_path, monkeypatch):
    import io

    from console.replay import ProgressBar, replay_plan, replay_session

    src = tmp_path / "console.mcap"
    _console_session(src)
    seen: list[float] = []
    replay_session(replay_plan(src), tmp_path / "again.mcap", progress=seen.append)
    assert len(seen) >= 100 and seen == sorted(seen) and 0 <= seen[0] and seen[-1] < 1
    out = io.StringIO()
    bar = ProgressBar(out)
    bar(0.5)
    assert out.getvalue() == ""  # nothing in a replay's first 2 s
    monkeypatch.setattr(ProgressBar, "AFTER_S", 0.0)
    bar(0.5)
    bar.done()
    assert "replaying" in out.getvalue() and " 50 %" in out.getvalue()
    assert out.getvalue().endswith("\r")  # the line is cleared


def test_a_trials_max_force_matches_its_stream_and_the_report_says_which_is_which(
        tmp_path):
    """Contact before the trial (the operator drove into the wall, then pressed t): the
    whole recording's max |F| is not the trial's; within the trial both agree."""
    from console.report import _text, analyse, scoreboard

    path = tmp_path / "wall.mcap"
    session = Session(load_profile("demo-point", overrides=WALL), seed=2, record=path)
    session.open()
    try:
        for k in range(1000):  # 2 s into the wall, no trial yet
            session.tick(k * session.period_ns)
        before = max(f for f in session.peaks.peaks())
        session.apply(OperatorCommand("set_scale", ("scale", 0.0)))  # hold still
        session.start_trial()
        for k in range(1000, 1500):
            session.tick(k * session.period_ns)
        session.stop_trial()
    finally:
        session.close()
    f = analyse(path)
    trial = f["trials"][0]
    assert before > 60.0 and f["streams"]["max_force_n"] >= before - 1e-6
    assert trial["max_force_n"] == trial["stream_max_force_n"], trial
    assert trial["max_force_n"] < f["streams"]["max_force_n"]  # what read as a mismatch
    text = _text([f], scoreboard([f]))
    assert "the whole recording, trials or not" in text
    assert f"(the stream within the trial: {trial['stream_max_force_n']:.1f} N)" in text
