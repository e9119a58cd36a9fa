"""Snapshot tests of the dashboard (pytest-textual-snapshot) at 80×24, 100×30 and 160×48.

The picture must not depend on the machine's speed, so the engine runs headless in
simulated time (the real ``Session`` on ``profiles/demo-point.toml``, seed 0): three reach
trials at two scales, then a fourth under way. The app shows that session's snapshot
through a handle that serves it; only the two wall-clock figures (tick p99, misses) are
pinned. Update with ``pytest tests/test_ui_snapshots.py --snapshot-update`` and look at
the SVGs under ``tests/__snapshots__/`` before committing them.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from console.app import create_app
from console.engine import OperatorCommand, Session
from console.profiles import load_profile
from console.types import Snapshot

DEMO = Path(__file__).resolve().parent.parent / "profiles" / "demo-point.toml"


def scripted_session_snapshot() -> Snapshot:
    """The snapshot after three finished trials (scales 1, 0.5, 0.5) and 0.4 s of a fourth."""
    session = Session(load_profile(DEMO, overrides=["input.script.speed=0.25"]), seed=0)
    session.open()
    tick = 0

    def run(seconds: float, stop_when_done: bool = True) -> None:
        nonlocal tick
        for _ in range(int(round(seconds / session.period_s))):
            session.tick(tick * session.period_ns)
            tick += 1
            if stop_when_done and session.task_done and session.trial_running:
                session.stop_trial()
                return

    try:
        run(0.2)
        for scale in (1.0, 0.5, 0.5):
            session.apply(OperatorCommand("set_scale", ("scale", scale)))
            session.start_trial()
            session.apply(OperatorCommand("mode_event", "START"))
            run(8.0)
            if session.trial_running:
                session.stop_trial()
        session.start_trial()
        session.apply(OperatorCommand("mode_event", "START"))
        run(0.4, stop_when_done=False)
        snap = session.snapshot()
    finally:
        session.close()
    return replace(snap, tick_p99_us=420.0, deadline_misses=3)


class SnapshotHandle:
    """An engine handle that serves one snapshot (commands are kept, not acted on)."""

    def __init__(self, snapshot: Snapshot) -> None:
        self.snapshot = snapshot
        self.sent: list[OperatorCommand] = []

    def latest(self) -> Snapshot:
        return self.snapshot

    def send(self, command: OperatorCommand) -> None:
        self.sent.append(command)

    def alive(self) -> bool:
        return True

    def error(self) -> str:
        return ""

    def close(self, timeout_s: float = 2.0) -> None:
        pass


@pytest.fixture(scope="module")
def session_snapshot() -> Snapshot:
    snap = scripted_session_snapshot()
    assert snap.mode == "COARSE" and snap.trial == 4 and snap.trial_running
    assert [label for label, _ in snap.results] == ["1", "0.5", "0.5"]
    assert all(r.success for _, r in snap.results)
    return snap


async def _settle(pilot) -> None:
    await pilot.pause(0.3)


@pytest.mark.parametrize("size", [(80, 24), (100, 30), (160, 48)],
                         ids=["80x24", "100x30", "160x48"])
def test_dashboard_snapshot(snap_compare, session_snapshot, size):
    app = create_app(load_profile(DEMO), engine=SnapshotHandle(session_snapshot))
    assert snap_compare(app, terminal_size=size, run_before=_settle)
