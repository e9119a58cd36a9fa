"""Replay: `ReplaySource` hands samples back at their recorded ticks; a replay with the
recorded profile reproduces the trial exactly (results and the whole robot trajectory);
another scale changes it."""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from console import ModeEvent, Sample
from console.engine import Session, run_headless
from console.interfaces import PluginContext
from console.profiles import load_profile
from console.recording import Recorder, open_reader
from console.replay import COMPARED, ReplaySource, compare, replay_plan
from console.replay import run as replay_run

PERIOD = 2_000_000


def _recording(path: Path) -> list[tuple[int, Sample]]:
    """Samples received at known ticks (some ticks without a sample)."""
    rec = Recorder(path, metadata={"seed": 5})
    got = []
    for k in range(40):
        now = k * PERIOD
        if k % 3 == 0:
            s = Sample(t_ns=now - 1_000_000, source="hand", kind="hands",
                       values={"palm": np.array([k, 0.5, np.nan])},
                       events=(ModeEvent.CLUTCH,) if k % 9 == 0 else ())
            rec.log_sample(s, now)
            got.append((now, s))
        rec.log("/command/raw", now, {"twist": np.zeros(6), "gripper": None})
    rec.close()
    return got


def test_replay_source_hands_samples_back_at_their_ticks(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    want = _recording(path)
    src = ReplaySource({"file": str(path)}, PluginContext(role="hand"))
    src.open()
    src.open()  # harmless
    out = []
    for k in range(45):
        s = src.read(k * PERIOD)
        if s is not None:
            out.append((k * PERIOD, s))
    assert [t for t, _ in out] == [t for t, _ in want]
    for (_, a), (_, b) in zip(out, want, strict=True):
        assert a.t_ns == b.t_ns and a.events == b.events
        assert a.values["palm"].tobytes() == b.values["palm"].tobytes()
    assert src.finished and src.health(45 * PERIOD).connected
    # a coarser period: the newest due sample, carrying every skipped event
    coarse = ReplaySource({"file": str(path), "role": "hand"}, PluginContext(role="arm"))
    coarse.open()
    got = [coarse.read(k * 10 * PERIOD) for k in range(5)]
    events = [e for s in got if s is not None for e in s.events]
    assert events == [e for _, s in want for e in s.events if s.t_ns < 40 * PERIOD]
    assert all(s is None or s.source == "arm" for s in got)
    src.close()
    src.close()


def test_replay_source_without_a_usable_file_is_disconnected(tmp_path: Path) -> None:
    src = ReplaySource()  # defaults only
    src.open()
    assert src.read(0) is None and not src.health(0).connected
    assert "no recording given" in src.health(0).error
    missing = ReplaySource({"file": str(tmp_path / "nope.mcap")}, PluginContext(role="hand"))
    missing.open()
    assert "cannot read recording" in missing.health(0).error and missing.read(10**9) is None
    path = tmp_path / "r.mcap"
    _recording(path)
    wrong = ReplaySource({"file": str(path)}, PluginContext(role="arm"))
    wrong.open()
    assert "recorded roles: hand" in wrong.health(0).error


def _joint_stream(path: Path) -> list:
    """(tick, joint positions, EEF pose) of every recorded tick."""
    rec = open_reader(path)
    eef = [m.payload["pose"] for m in rec.messages(["/robot/eef"])]
    joints = [(m.log_time_ns, m.payload["position"])
              for m in rec.messages(["/robot/joint_states"])]
    return [(*j, e) for j, e in zip(joints, eef, strict=True)]


def _replay(src: Path, out: Path, *sets: str, capsys) -> dict:
    args = argparse.Namespace(file=str(src), profile=None, set=list(sets), record=str(out),
                              json=True)
    assert replay_run(args) == 0
    return json.loads(capsys.readouterr().out)


CASES = [  # profile, seconds (None = the whole trial), another scale
    ("demo-point", None, "mapper.scale=2.0"),
    ("demo-leap", 1.2, "mapper.s_coarse=3.0"),  # START at 0.56 s, then motion
    pytest.param("demo-imu", 8.0, "mapper.eps_l=6.0",  # calibration first: START at 7.1 s
                 marks=pytest.mark.slow),
]


@pytest.mark.parametrize(("name", "seconds", "other"), CASES,
                         ids=["demo-point", "demo-leap", "demo-imu"])
def test_replay_reproduces_the_trial_exactly(tmp_path: Path, capsys, name: str,
                                             seconds: float | None, other: str) -> None:
    src = tmp_path / f"{name}.mcap"
    original = run_headless(load_profile(name), seed=4, record=src, duration_s=seconds)
    assert original["recording_error"] == "" and original["recording_dropped"] == 0
    same = _replay(src, tmp_path / "same.mcap", capsys=capsys)
    assert same["same"], same["differences"]
    for k in (*COMPARED, "max_force_n", "force_stops", "phases"):
        assert same["replay"][k] == original[k], k
    ref = _joint_stream(src)
    assert len(ref) > 100 and _joint_stream(tmp_path / "same.mcap") == ref  # bit-exact
    changed = _replay(src, tmp_path / "other.mcap", other, capsys=capsys)
    assert _joint_stream(tmp_path / "other.mcap") != ref
    if seconds is None:  # a whole trial: the score moves with the scale
        assert not changed["same"] and changed["differences"]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["demo-imu", "demo-leap"])
def test_replay_reproduces_whole_scheme_trials(tmp_path: Path, capsys, name: str) -> None:
    src = tmp_path / f"{name}.mcap"
    original = run_headless(load_profile(name), seed=1, record=src)
    same = _replay(src, tmp_path / "same.mcap", capsys=capsys)
    assert same["same"], same["differences"]
    assert {k: same["replay"][k] for k in COMPARED} == {k: original[k] for k in COMPARED}
    other = "mapper.eps_l=6.0" if name == "demo-imu" else "mapper.s_coarse=3.0"
    changed = _replay(src, tmp_path / "other.mcap", other, capsys=capsys)
    assert not changed["same"]


def test_replay_runs_on_the_stored_calibration_the_recording_carries(
        tmp_path: Path, capsys, teleop_user_dir: Path) -> None:
    """An IMU session on a stored calibration: the recording attaches it (its sha256 in the
    session record), and a replay runs on that one, not on the operator's file as it is by
    then (changed here, so a replay on the file would move the arm otherwise)."""
    from teleop_imu import store
    from teleop_imu.mapper import CALIBRATION_ATTACHMENT

    session = Session(load_profile("demo-imu"), seed=4)
    session.open()
    k = 0
    while session.mapper.calibration is None:  # the simulated operator's stand-stoop
        session.tick(k * session.period_ns)
        k += 1
    cal = session.mapper.calibration
    session.close()
    stored = store.save(store.calibration_path(teleop_user_dir, "demo-imu"), cal)
    src = tmp_path / "stored.mcap"
    run_headless(load_profile("demo-imu", overrides=["input.arm.calibrate=false",
                                                     "mapper.calibration=stored"]),
                 seed=4, record=src, duration_s=5.0)
    rec = open_reader(src)
    media, data = rec.attachments[CALIBRATION_ATTACHMENT]
    assert media == "application/json" and json.loads(data) == json.loads(stored.read_text())
    assert json.loads(rec.session["attachment_sha256"]) == {
        CALIBRATION_ATTACHMENT: hashlib.sha256(data).hexdigest()}
    ref = _joint_stream(src)
    assert ref[-1][1] != ref[0][1]  # the arm moved on that calibration
    store.save(stored, dataclasses.replace(cal, gyro_bias=cal.gyro_bias + 0.02))
    _replay(src, tmp_path / "same.mcap", capsys=capsys)
    assert _joint_stream(tmp_path / "same.mcap") == ref  # bit-exact


def test_replay_of_a_run_with_overrides_uses_the_profile_as_it_ran(tmp_path: Path,
                                                                    capsys) -> None:
    """A study trial (--set mapper.scale=2): the recorded effective profile, not the
    file's text, is what the replay runs."""
    src = tmp_path / "scaled.mcap"
    original = run_headless(load_profile("demo-point", overrides=["mapper.scale=2.0"]),
                            seed=2, record=src)
    same = _replay(src, tmp_path / "same.mcap", capsys=capsys)
    assert same["same"] and same["replay"]["scale"] == original["scale"] == "2"
    assert _joint_stream(tmp_path / "same.mcap") == _joint_stream(src)


def test_default_output_sits_beside_the_recording() -> None:
    from console.replay import default_output

    assert default_output("/d/t1.mcap", None, []) == Path("/d/t1.replay.mcap")
    assert default_output("/d/t1.mcap", None, ["mapper.eps_l=6", "mapper.eps_a=5"]) == Path(
        "/d/t1.replay-eps_l=6_eps_a=5.mcap")
    assert default_output("t1.mcap", "profiles/demo-imu.toml", []).name == \
        "t1.replay-demo-imu.mcap"


def test_plan_errors_are_clear(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    _recording(path)  # no profile text recorded
    with pytest.raises(Exception, match="holds no profile text"):
        replay_plan(path)
    assert compare(None, {})["same"] is False


def serve_script(session: Session, script: dict) -> None:
    """Run ``session`` as the console's engine does, giving ``script[k]`` (an operator
    command) after tick ``k``, once each."""
    from console.engine.transport import _serve

    given: set[int] = set()

    def commands():
        k = session.ticks
        if k in given or k not in script:
            return None
        given.add(k)
        return script[k]

    _serve(session, commands, lambda snap: None, lambda: True)


def test_replay_of_a_console_session_reproduces_each_trial(tmp_path: Path, capsys) -> None:
    """A console session as the console's engine runs it (real-time ticks with their
    jitter, keyboard driving before the first trial, a trial its task ends, a scale set, a
    trial with an e-stop and a recovery that the operator stops) is replayed at its recorded
    ticks with its operator's commands: every trial's result is reproduced; another scale
    changes them."""
    from console.engine import OperatorCommand, Session

    src = tmp_path / "console.mcap"
    script = {20: OperatorCommand("keyboard", True), 30: OperatorCommand("key", "up"),
              60: OperatorCommand("key", "left"), 120: OperatorCommand("keyboard", False),
              150: OperatorCommand("trial"),  # done by itself ≈ 820 ticks later
              1100: OperatorCommand("set_scale", ("scale", 0.5)),
              1200: OperatorCommand("trial"), 1400: OperatorCommand("estop"),
              1450: OperatorCommand("recover"), 1700: OperatorCommand("trial"),
              1800: OperatorCommand("quit")}
    session = Session(load_profile("demo-point"), seed=3, record=src, realtime=True)
    serve_script(session, script)
    originals = open_reader(src).results()
    assert [(r["scale"], r["success"]) for r in originals] == [("1", True), ("0.5", False)]
    same = _replay(src, tmp_path / "same.mcap", capsys=capsys)
    assert same["console_session"] and same["same"], same["trials"]
    assert [t["replay"]["total_time_s"] for t in same["trials"]] == [
        r["total_time_s"] for r in originals]
    ref = _joint_stream(src)
    assert len(ref) > 1500 and _joint_stream(tmp_path / "same.mcap") == ref  # bit-exact
    changed = _replay(src, tmp_path / "other.mcap", "mapper.scale=2.0", capsys=capsys)
    assert not changed["same"] and "total_time_s" in changed["trials"][0]["differences"]
    assert _joint_stream(tmp_path / "other.mcap") != ref
    slow = _replay(src, tmp_path / "slow.mcap", "mapper.scale=0.2", capsys=capsys)
    # trial 1 is not done where the operator started trial 2: it ends there, unfinished,
    # and trial 2 still starts where it did
    assert [t["replay"]["success"] for t in slow["trials"]] == [False, False]
    assert [e["trial"] for e in _trial_starts(tmp_path / "slow.mcap")] == [1, 2]
    assert [e["t"] for e in _trial_starts(tmp_path / "slow.mcap")] == [
        e["t"] for e in _trial_starts(src)]


def _trial_starts(path: Path) -> list[dict]:
    return [{"trial": m.payload["trial"], "t": m.log_time_ns}
            for m in open_reader(path).messages(["/trial/events"])
            if m.payload.get("event") == "trial_start"]


BOUNDED = '''
from console import SampleBounds, hookimpl
from teleop_basic.scripted import ScriptedSource


class Bounded(ScriptedSource):
    name = "bounded-scripted"
    description = "the scripted operator, with bounds of its own"
    bounds = SampleBounds(ranges={"twist": (-7.0, 7.0)})


@hookimpl
def register_input_sources(register):
    register(Bounded)
'''


def test_a_replayed_source_is_judged_by_the_bounds_of_the_plugin_that_recorded_it(
        tmp_path: Path) -> None:
    """The recorded source comes from a plugin folder: the replay finds it in the plugins
    it was given (that folder), not among the installed ones only."""
    from console.plugins import registry

    folder = tmp_path / "plugins"
    folder.mkdir()
    (folder / "bounded.py").write_text(BOUNDED)
    plugins = registry(folder)
    bounds = plugins.get("input", "bounded-scripted").bounds
    path = tmp_path / "b.mcap"
    profile = load_profile("demo-point", overrides=['input.script.plugin="bounded-scripted"'],
                           registry=plugins)
    run_headless(profile, duration_s=0.2, record=path, registry=plugins)
    plan = replay_plan(path, registry=plugins)
    session = Session(plan["profile"], seed=plan["seed"], registry=plugins)
    session.open()
    try:
        assert session.sources["script"].bounds == bounds
    finally:
        session.close()


def test_a_replay_source_reads_the_file_its_validate_found(tmp_path: Path,
                                                          monkeypatch) -> None:
    """``~`` in ``file``: validate and open both expand it; a FIFO is named as one."""
    monkeypatch.setenv("HOME", str(tmp_path))
    path = tmp_path / "r.mcap"
    recorded = _recording(path)
    options = {"file": "~/r.mcap", "role": "", "plugins_dir": ""}
    assert ReplaySource.validate(options) == []
    src = ReplaySource(options, PluginContext(role="hand"))
    src.open()
    assert src.health(0).error == "" and src.health(0).connected
    got = src.read(recorded[0][0])
    assert got.t_ns == recorded[0][1].t_ns
    np.testing.assert_array_equal(got.values["palm"], recorded[0][1].values["palm"])
    import os

    os.mkfifo(tmp_path / "fifo.mcap")
    assert ReplaySource.validate({**options, "file": "~/fifo.mcap"}) == [
        "file: '~/fifo.mcap': a FIFO, not a recording"]


def test_a_real_time_run_replays_from_its_first_tick(tmp_path: Path, capsys) -> None:
    """A `teleop run --realtime` recording's ticks are on the monotonic clock (hours into
    the machine's uptime): the replay starts at its first tick, ends where it ended, and
    the scripted trial succeeds again, in about its own number of ticks (the live ticks
    had jitter, so not bit for bit)."""
    src = tmp_path / "rt.mcap"
    original = run_headless(load_profile("demo-point"), realtime=True, record=src)
    assert original["success"] and open_reader(src).log_times("/command/raw")[0] > 10**9
    replayed = _replay(src, tmp_path / "again.mcap", capsys=capsys)["replay"]
    assert replayed["success"], replayed
    assert abs(replayed["ticks"] - original["ticks"]) <= 0.05 * original["ticks"], (
        replayed["ticks"], original["ticks"])
