"""Every call into plugin code goes through one guard (issue 17, item 4).

A plugin that raises (``SystemExit`` and its own ``KeyboardInterrupt`` included) or returns
the wrong type inside a run latches PLUGIN_FAULT naming plugin and method; the robot holds,
the recording is closed complete with the fault in it, the trial's result says it failed,
and ``teleop run`` exits 3. Before the loop (constructors, ``open``, ``home``) the same
faults are one line naming plugin and method, exit 1.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from console import cli
from console.engine import Session
from console.types import Status

from .conftest import bad_profile, profile_text, recorded_events, teleop_run

WHO = {"source": "input src bad-source", "mapper": "mapper bad-mapper",
       "backend": "backend bad-point", "task": "task bad-task", "sink": "feedback vib bad-sink"}
SAYS = {"raise": "raised RuntimeError: boom in {m}", "exit": "raised SystemExit: 7",
        "interrupt": "raised KeyboardInterrupt"}
TYPES = {("source", "read"): "Sample or NoneType", ("mapper", "map"): None,
         ("backend", "state"): "RobotState", ("task", "update"): "TaskStatus",
         ("task", "result"): "TrialResult", ("task", "view"): "TaskView",
         ("sink", "feed"): "Feedback", ("mapper", "scales"): "dict"}

IN_THE_LOOP = [
    *[("source", m, h) for m in ("read", "wants_view", "observe") for h in SAYS],
    ("source", "read", "type"),
    *[("mapper", m, h) for m in ("map", "reset", "scales") for h in SAYS],
    ("mapper", "map", "type"), ("mapper", "scales", "type"),
    *[("backend", m, h) for m in ("send", "step", "state") for h in SAYS],
    ("backend", "state", "type"),
    *[("task", m, h) for m in ("update", "result", "view") for h in SAYS],
    ("task", "update", "type"), ("task", "result", "type"), ("task", "view", "type"),
    *[("sink", "feed", h) for h in SAYS], ("sink", "feed", "type"),
]
"""(plugin, method, how): each one fault case a run must latch."""


def _reason(plugin: str, method: str, how: str) -> str:
    if how == "type":
        if (plugin, method) == ("mapper", "map"):
            return f"{WHO[plugin]}: map() returned garbage: 'not what you asked for'"
        return f"{WHO[plugin]}: {method}() returned str, not a {TYPES[plugin, method]}"
    return f"{WHO[plugin]}: {method}() {SAYS[how].format(m=method)}"


def _text(plugin: str, method: str, how: str, at: int = 20) -> str:
    """A profile whose ``plugin`` misbehaves (``sink``: with a feedback sink)."""
    return profile_text(**{plugin: f'method = "{method}"\nhow = "{how}"\nat = {at}'})


def _assert_latched_run(code: int, rep: dict, err: str, reason: str, path: Path) -> None:
    assert rep is not None, err
    assert rep["latched"] == ["PLUGIN_FAULT"], rep
    assert rep["success"] is False, rep  # the trial failed
    assert code == cli.EXIT_LATCHED, (code, err)
    rec, events, safety, results = recorded_events(path)
    assert rec.complete, rec.damage
    faults = [e["reason"] for e in events if e.get("event") == "plugin_fault"]
    assert faults and faults[0] == reason, faults
    if "result()" not in reason:  # (result: no tick after it)
        assert any("PLUGIN_FAULT" in s["latched"] for s in safety), safety[-3:]
    assert results and results[-1]["success"] is False, results


@pytest.mark.parametrize(("plugin", "method", "how"), IN_THE_LOOP)
def test_a_plugin_fault_in_a_run_latches_names_it_and_is_recorded(
        plugin, method, how, bad_dir, tmp_path, capsys):
    # reset: the first call is the session's opening, the second the trial's start
    # result: called once, when the trial stops
    at = {("mapper", "reset"): 2, ("task", "result"): 1}.get((plugin, method), 20)
    text = _text(plugin, method, how, at=at)
    path = tmp_path / "r.mcap"
    code, rep, err = teleop_run(bad_dir, text, "--duration", "0.2", "--record", str(path),
                                capsys=capsys)
    _assert_latched_run(code, rep, err, _reason(plugin, method, how), path)


@pytest.mark.parametrize(("plugin", "method", "how"), [
    ("mapper", "map", "exit"), ("mapper", "map", "interrupt"), ("task", "update", "type"),
    ("sink", "feed", "type"), ("task", "result", "raise"), ("backend", "step", "raise")])
def test_a_plugin_fault_in_a_real_time_run_latches_and_is_recorded(
        plugin, method, how, bad_dir, tmp_path, capsys):
    text = _text(plugin, method, how, at=1 if method == "result" else 20)
    path = tmp_path / "r.mcap"
    code, rep, err = teleop_run(bad_dir, text, "--realtime", "--duration", "0.3", "--record",
                                str(path), capsys=capsys)
    _assert_latched_run(code, rep, err, _reason(plugin, method, how), path)


def test_a_latched_fault_holds_the_robot(bad_dir):
    """The mapper raises at its 20th call: from then on the governed command ramps to zero
    within the stop budget and the point stays where it stopped."""
    session = Session(bad_profile(bad_dir, mapper='method = "map"\nhow = "exit"'),
                      plugins_dir=bad_dir)
    session.open()
    session.start_trial()
    try:
        for k in range(19):
            session.tick(k * session.period_ns)
        assert not session.governor.latched and session.state.eef_twist[3] > 0.04
        for k in range(19, 19 + 100):  # 0.2 s: the stop budget
            session.tick(k * session.period_ns)
        assert session.governor.latched == {Status.PLUGIN_FAULT}
        assert np.allclose(session.state.eef_twist, 0.0)
        held = session.state.position.copy()
        for k in range(119, 200):
            session.tick(k * session.period_ns)
        assert np.array_equal(session.state.position, held)
    finally:
        session.close()


BEFORE_THE_LOOP = [
    *[(p, "init", h) for p in WHO for h in ("raise", "exit", "interrupt")],
    ("backend", "open", "raise"), ("backend", "open", "exit"), ("backend", "limits", "type"),
    ("backend", "home", "raise"), ("backend", "home", "type"), ("source", "open", "exit"),
    ("sink", "open", "interrupt"), ("task", "reset", "raise"), ("mapper", "reset", "exit"),
]


@pytest.mark.parametrize(("plugin", "method", "how"), BEFORE_THE_LOOP)
def test_a_plugin_that_fails_before_the_loop_is_one_line_and_exit_1(
        plugin, method, how, bad_dir, tmp_path, capsys):
    text = _text(plugin, method, how, at=1)
    code, rep, err = teleop_run(bad_dir, text, "--duration", "0.1", capsys=capsys)
    assert code == 1 and rep is None, (code, err)
    if method == "init":
        says = {"raise": "raised RuntimeError: boom in init", "exit": "raised SystemExit: 7",
                "interrupt": "raised KeyboardInterrupt"}[how]
        want = f"teleop: {WHO[plugin]}: constructor {says}"
    elif how == "type":
        want = {"limits": f"teleop: {WHO[plugin]}: limits() returned str, not a Limits",
                "home": f"teleop: {WHO[plugin]}: home() returned str, not a RobotState"}[method]
    else:
        want = f"teleop: {_reason(plugin, method, how)}"
    assert err.strip() == want, err
    assert "Traceback" not in err


def test_a_plugin_that_fails_after_the_recording_opened_records_why(bad_dir, tmp_path, capsys):
    path = tmp_path / "r.mcap"
    text = profile_text(backend='method = "home"\nhow = "raise"\nat = 1')
    code, _, err = teleop_run(bad_dir, text, "--record", str(path), capsys=capsys)
    assert code == 1, err
    rec, events, _, _ = recorded_events(path)
    assert rec.complete, rec.damage
    assert [e["reason"] for e in events if e.get("event") == "plugin_fault"] == [
        "backend bad-point: home() raised RuntimeError: boom in home"]


@pytest.mark.parametrize(("name", "reason"), [
    ("observer-raises-at-start", "session_started() raised RuntimeError: an observer that fails"),
    ("observer-exits-at-finish", "session_finished() raised SystemExit: 9")])
def test_an_observer_that_fails_is_a_plugin_fault(name, reason, bad_dir, tmp_path, capsys):
    path = tmp_path / "r.mcap"
    code, rep, err = teleop_run(bad_dir, profile_text(name=name), "--duration", "0.1",
                                "--record", str(path), capsys=capsys)
    assert rep is not None and rep["latched"] == ["PLUGIN_FAULT"], (rep, err)
    assert code == cli.EXIT_LATCHED
    rec, events, _, results = recorded_events(path)
    assert rec.complete
    if name.endswith("start"):  # still open: in the recording, and the trial failed
        (fault,) = [e["reason"] for e in events if e.get("event") == "plugin_fault"]
        assert fault == f"observer {bad_dir / 'bad_plugins.py'}: {reason}", fault
        assert results[-1]["success"] is False


def test_a_close_that_fails_is_an_event_and_the_others_still_close(bad_dir, tmp_path, capsys):
    path = tmp_path / "r.mcap"
    text = profile_text(source='method = "close"\nhow = "exit"\nat = 1',
                        sink='method = "close"\nhow = "raise"\nat = 1')
    code, rep, err = teleop_run(bad_dir, text, "--duration", "0.1", "--record", str(path),
                                capsys=capsys)
    assert code == 0 and rep["latched"] == [], (code, err)
    rec, events, _, _ = recorded_events(path)
    assert rec.complete
    assert [e["reason"] for e in events if e.get("event") == "close_failed"] == [
        "input src bad-source: close() raised SystemExit: 7",
        "feedback vib bad-sink: close() raised RuntimeError: boom in close"]



@pytest.mark.parametrize("how", ["raise", "exit"])
def test_a_cli_hook_that_fails_skips_its_package_with_a_warning(how, tmp_path, capsys):
    body = "raise RuntimeError('no commands')" if how == "raise" else "raise SystemExit(4)"
    (tmp_path / "hooks.py").write_text("from console import hookimpl\n\n@hookimpl\n"
                                       f"def register_cli_commands(register):\n    {body}\n")
    code = cli.main(["plugins", "--plugins-dir", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 0
    says = "RuntimeError: no commands" if how == "raise" else "SystemExit: 4"
    assert re.search(rf"warning: plugin package '.*hooks.py' skipped: .*hooks.py: "
                     rf"register_cli_commands raised {says}", err), err


def test_a_real_ctrl_c_during_a_plugin_call_is_not_a_plugin_fault(bad_dir):
    """SIGINT while a plugin runs is the user's: the KeyboardInterrupt passes the guard
    (the run stops) instead of latching a fault that blames the plugin."""
    import os
    import signal

    session = Session(bad_profile(bad_dir), plugins_dir=bad_dir)
    session.open()
    session.start_trial()
    session.mapper.map = lambda *a: os.kill(os.getpid(), signal.SIGINT) or sum(range(10**6))
    try:
        with pytest.raises(KeyboardInterrupt):
            session.tick(0)
        assert Status.PLUGIN_FAULT not in session.governor.latched
    finally:
        session.close()
