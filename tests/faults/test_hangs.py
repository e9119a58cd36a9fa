"""Hangs in a real-time loop (issue 17, item 1), as a plugin's would come: a mapper, an
input source, a backend step and a task update each hang once (1 s) or on every call
(50 ms each), driving the real point and MuJoCo backends. The watchdog holds the robot
within 100 ms of the hang's start, nothing moves after, and the run ends within 1 s of the
latch with the fault recorded. Wall-clock bounds (the tests marked `timing`): under a loaded
machine rerun once (the
≥ 50-trial figures come from ``bench/hangs.py``)."""

from __future__ import annotations

from pathlib import Path

import pytest

from console.recording import open_reader
from console.types import Status

from .harness import STAGES, hang_trial, plugins_dir, profile_text

TRIALS = 3
HOLD_MS = 100.0
EXIT_MS = 1000.0
METHOD = {"mapper": "mapper hang-mapper: map() hung ≥ ",
          "input": "input src hang-source: read() hung ≥ ",
          "backend": "backend hang-{b}: step() hung ≥ ", "task": "task hang-task: update() hung ≥ "}
IN = {"mapper": "stage mapper", "input": "stage inputs", "backend": "stage backend",
      "task": "stage task"}


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return plugins_dir(tmp_path_factory.mktemp("hangs"))


def _check(row: dict, backend: str) -> None:
    assert row["latched"] == ["PLUGIN_FAULT"], row
    assert "to_hold" in row, row  # the watchdog held the backend (not the loop, late)
    lines = [e for e in row["events"] if "watchdog" in e]
    says = METHOD[row["stage"]].format(b=backend)
    assert any(says in e and IN[row["stage"]] in e for e in lines), row["events"]
    assert row["to_hold"] <= HOLD_MS and row["to_zero"] <= HOLD_MS, row
    assert row["moved_after_hold"] == 0.0, row  # the ramp never re-accelerates a held robot
    assert row["to_exit"] <= EXIT_MS and row["to_closed"] <= EXIT_MS, row


@pytest.mark.timing
@pytest.mark.parametrize("how", ["once", "every"])
@pytest.mark.parametrize("stage", list(STAGES))
def test_a_hang_is_held_within_100_ms_and_ends_the_run_on_the_point_backend(
        stage: str, how: str, folder: Path) -> None:
    for _ in range(TRIALS):
        _check(hang_trial(stage, how, folder, hang_s=1.0 if how == "once" else 0.05), "point")


@pytest.mark.timing
@pytest.mark.parametrize("how", ["once", "every"])
def test_a_hung_mujoco_step_is_held_within_100_ms(how: str, folder: Path) -> None:
    _check(hang_trial("backend", how, folder, backend="mujoco",
                      hang_s=1.0 if how == "once" else 0.05), "mujoco")


@pytest.mark.timing
def test_the_watchdog_latch_is_recorded_and_the_recording_closed_complete(
        folder: Path, tmp_path: Path) -> None:
    """The loop is still inside the hung call when the run ends: the caller's thread
    records the event and closes the file; every governed command after it is zero."""
    path = tmp_path / "hang.mcap"
    row = hang_trial("mapper", "once", folder, record=path)
    assert row["to_exit"] <= EXIT_MS, row
    rec = open_reader(path)
    assert rec.complete, rec.damage
    (event,) = [m for m in rec.messages(["/trial/events"])
                if m.payload.get("event") == "plugin_fault" and m.payload.get("watchdog")]
    assert "mapper hang-mapper: map() hung ≥ " in event.payload["reason"]
    assert event.payload["hold"] == "ok"
    after = [m.payload["twist"] for m in rec.messages(["/command/governed"])
             if m.log_time_ns > event.payload["at_ns"]]
    assert all(not any(t) for t in after), after
    (result,) = [m.payload for m in rec.messages(["/trial/result"])]
    assert result["success"] is not True


def test_after_recover_the_watchdog_latches_a_second_hang(folder: Path) -> None:
    """The operator recovers from a watchdog latch (the console's `r`); the next hang is
    seen again and the backend held a second time."""
    from console.engine import OperatorCommand, Session
    from console.profiles import parse_profile

    text = profile_text("mapper", "every", hang_s=0.05)
    profile = parse_profile(text, path=folder / "p.toml", plugins_dir=folder)
    session = Session(profile, plugins_dir=folder, realtime=True, own_process=True)
    session.open()
    try:
        session.start_trial()
        for round_ in (1, 2):
            session.run_realtime(until=lambda: session.watchdog.latched_at is not None)
            assert len(session.backend.holds) == round_
            session.apply(OperatorCommand("recover"))
            assert session.watchdog.latched_at is None and not session.governor.latched
    finally:
        session.close()


@pytest.mark.timing
def test_a_hold_that_raises_systemexit_neither_kills_the_watchdog_nor_keeps_the_run(
        folder: Path) -> None:
    """A plugin's SystemExit in ``hold()`` (called from the watchdog's thread) is recorded
    like any fault, and the run still returns ``EXIT_GRACE_S`` after the latch, not when
    the hung call (3 s) returns."""
    import time

    from console.engine import Session
    from console.profiles import parse_profile

    text = profile_text("mapper", "once", hang_s=3.0).replace(
        'plugin = "hang-point"\n', 'plugin = "hang-point"\nhold_exits = true\n')
    profile = parse_profile(text, path=folder / "p.toml", plugins_dir=folder)
    session = Session(profile, plugins_dir=folder, realtime=True, own_process=True)
    session.open()
    try:
        t0 = time.monotonic()
        session.run()
        run_s = time.monotonic() - t0
    finally:
        session.close()
    assert any("backend.hold() raised SystemExit: 3" in e for e in session.events), \
        session.events
    hang_from = 25 * 0.002  # the 25th call hangs, at 500 Hz
    assert run_s - hang_from <= EXIT_MS / 1e3, f"run returned {run_s:.2f} s after it began"


def test_a_raising_hold_is_recorded_and_the_governor_still_stops(folder: Path) -> None:
    from console.engine import Session
    from console.profiles import parse_profile

    text = profile_text("mapper", "once", hang_s=0.2).replace(
        'plugin = "hang-point"\n', 'plugin = "hang-point"\nhold_raises = true\n')
    profile = parse_profile(text, path=folder / "p.toml", plugins_dir=folder)
    session = Session(profile, plugins_dir=folder, realtime=True, own_process=True)
    session.open()
    try:
        session.run()
    finally:
        session.close()
    assert any("watchdog); backend.hold() raised RuntimeError: controller unreachable" in e
               for e in session.events), session.events
    hold = session.backend.holds[0]
    after = [v for t, v in session.backend.sends if t > hold]
    assert after and max(after) == 0.0  # the governed output is zero all the same


def _faults(session, path: Path) -> tuple[list[str], list[dict]]:
    """The session's PLUGIN_FAULT event lines and the recording's ``plugin_fault`` events."""
    lines = [e for e in session.events if "PLUGIN_FAULT" in e]
    rec = open_reader(path)
    return lines, [m.payload for m in rec.messages(["/trial/events"])
                   if m.payload.get("event") == "plugin_fault"]


def test_a_hang_the_watchdog_latched_on_is_one_line_and_one_recorded_event(
        folder: Path, tmp_path: Path) -> None:
    """The mapper sleeps 0.2 s once, the watchdog latches, the call returns inside the
    run: one event line and one recorded ``plugin_fault`` (the watchdog's, with what the
    call told when it returned), and the safety message says both."""
    from console.engine import Session
    from console.profiles import parse_profile

    text = profile_text("mapper", "once", hang_s=0.2)
    profile = parse_profile(text, path=folder / "p.toml", plugins_dir=folder)
    session = Session(profile, plugins_dir=folder, realtime=True, own_process=True,
                      record=tmp_path / "one.mcap")
    session.open()
    try:
        session.run()
    finally:
        session.close()
    lines, recorded = _faults(session, tmp_path / "one.mcap")
    assert len(lines) == 1 and "watchdog" in lines[0], list(session.events)
    (event,) = recorded
    assert event["watchdog"] is True and "mapper hang-mapper: map() hung ≥ " in event["reason"]
    assert event["returned"].startswith("the call returned after "), event
    assert lines[0].endswith("; " + event["returned"]), lines
    assert session.governor.reasons[Status.PLUGIN_FAULT] == \
        f"{event['reason']}; {event['returned']}"


def test_an_abandoned_loop_records_nothing_when_its_call_returns(folder: Path,
                                                                 tmp_path: Path) -> None:
    """The run ends 0.5 s after the latch while the mapper's call (1.5 s) still hangs; the
    session is closed, and when the call returns the loop ends there: nothing of the
    session changes after close (no event, no tick, no reason) and the file stays as it
    was closed."""
    import threading
    import time

    from console.engine import Session
    from console.profiles import parse_profile

    text = profile_text("mapper", "once", hang_s=1.5)
    profile = parse_profile(text, path=folder / "p.toml", plugins_dir=folder)
    path = tmp_path / "left.mcap"
    session = Session(profile, plugins_dir=folder, realtime=True, own_process=True,
                      record=path)
    session.open()
    before = set(threading.enumerate())  # an earlier test's abandoned loop may still hang
    try:
        session.run()
    finally:
        session.close()
    assert session.abandoned
    (loop,) = [t for t in set(threading.enumerate()) - before if t.name == "teleop-loop"]
    closed = (list(session.events), session.ticks, dict(session.governor.reasons),
              path.read_bytes())
    loop.join(5.0)
    assert not loop.is_alive()
    time.sleep(0.05)
    assert (list(session.events), session.ticks, dict(session.governor.reasons),
            path.read_bytes()) == closed
    assert open_reader(path).complete


@pytest.mark.parametrize("pacing", [True, False], ids=["pacing-sleep", "hung"])
def test_a_loop_late_out_of_its_own_pacing_sleep_is_not_a_hang(pacing: bool) -> None:
    """A loop thread still in its sleep to the next deadline 100 ms later (on a virtual
    machine whose host took its CPU: the sleep's timer could not fire, and no run-queue
    delay is accounted) is not hung; the same 100 ms outside that sleep is."""
    import threading
    import time

    from console.engine.watchdog import Watchdog

    hangs: list[str] = []
    wd = Watchdog(0.024, hangs.append)
    wd.start()

    def loop() -> None:
        wd.arm()
        wd.pacing = pacing
        time.sleep(0.1)
        wd.done = time.perf_counter()
        wd.pacing = False
        time.sleep(0.01)
        wd.disarm()

    thread = threading.Thread(target=loop)
    thread.start()
    thread.join()
    wd.stop()
    assert bool(hangs) is not pacing, hangs
