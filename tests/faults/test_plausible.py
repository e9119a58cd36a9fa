"""Finite but absurd values are not motion (issue 17, item 2, the engine's and mappers' side).

A mapper command beyond ``safety.implausible_factor`` × the speed limits latches
PLUGIN_FAULT naming the mapper; a tracking jump (a Leap palm 5 m away for 0.5 s, a palm
0.3 m off, an IMU quaternion glitch) is INVALID_INPUT for its source and, on the MuJoCo arm,
never moves the TCP by the jump: the arm stops, and the mapper re-anchors before it moves
again.
"""

from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pytest

from console import cli
from console.engine import Session
from console.profiles import load_profile, parse_profile
from console.types import Status

from .conftest import HERE, profile_text, recorded_events, teleop_run

STOP_M = 0.25 ** 2 / (2 * 2.5) + 0.25 * 0.002
"""The farthest the TCP goes once a stop starts: v²/2a at the default limits, plus a tick."""


@pytest.mark.parametrize(("twist", "says"), [
    ("[0, 0, 0, 1e30, 0, 0]", "commanded 1e+30 m/s, above implausible_factor 10 × "
                              "max_linear_speed (2.5 m/s)"),
    ("[0, 0, -11, 0, 0, 0]", "commanded 11 rad/s, above implausible_factor 10 × "
                             "max_angular_speed (10 rad/s)"),
    ("[0, 0, 0, 0.3, 0.3, 0]", None)])  # 0.42 m/s, under 2.5: the governor clamps it
def test_an_implausible_mapper_command_latches_naming_the_mapper(
        twist, says, bad_dir, tmp_path, capsys):
    path = tmp_path / "r.mcap"
    text = profile_text(mapper=f"twist = {twist}\nfrom_call = 50")
    code, rep, err = teleop_run(bad_dir, text, "--duration", "0.3", "--record", str(path),
                                capsys=capsys)
    _, events, _, results = recorded_events(path)
    faults = [e["reason"] for e in events if e.get("event") == "plugin_fault"]
    if says is None:
        assert rep["latched"] == [] and faults == [] and code == 0, (rep, err)
        return
    assert rep["latched"] == ["PLUGIN_FAULT"] and rep["success"] is False, rep
    assert faults == [f"mapper bad-mapper: map() {says}"], faults
    assert results[-1]["success"] is False
    assert code == cli.EXIT_LATCHED


def test_implausible_factor_is_the_profiles(bad_dir, tmp_path, capsys):
    text = profile_text(mapper="twist = [0, 0, 0, 0.6, 0, 0]\nfrom_call = 50",
                        safety="implausible_factor = 2.0")
    code, rep, err = teleop_run(bad_dir, text, "--duration", "0.3", capsys=capsys)
    assert rep["latched"] == ["PLUGIN_FAULT"], (rep, err)


def test_the_huge_command_never_reaches_the_robot(bad_dir):
    """The tick that commands 1e30 m/s: the governor already sees a hold."""
    from .conftest import bad_profile

    session = Session(bad_profile(bad_dir, mapper="twist = [0, 0, 0, 1e30, 0, 0]\n"
                                                  "from_call = 50"), plugins_dir=bad_dir)
    session.open()
    session.start_trial()
    try:
        for k in range(300):
            session.tick(k * session.period_ns)
            assert abs(session.state.eef_twist[3]) <= 0.25 + 1e-9
        assert session.governor.latched == {Status.PLUGIN_FAULT}
        assert np.allclose(session.state.eef_twist, 0.0)
    finally:
        session.close()


def _jumpy(demo: str, role: str, tmp_path, **glitch) -> Session:
    """``demo``'s profile with its source wrapped in ``jumpy`` (the glitch's options)."""
    folder = tmp_path / "plugins"
    folder.mkdir(exist_ok=True)
    shutil.copy(HERE / "bad_plugins.py", folder / "bad_plugins.py")
    base = load_profile(f"profiles/{demo}.toml")
    spec = base.inputs[role]
    lines = "\n".join(f"{k} = {json.dumps(v)}" for k, v in glitch.items())
    section = (f'[input.{role}]\nplugin = "jumpy"\ninner = "{spec.plugin}"\n'
               f"inner_options = {json.dumps(json.dumps(dict(spec.options)))}\n{lines}\n")
    text = re.sub(rf"\[input\.{role}\]\n(?:[^\[\n].*\n)*", section, base.text, count=1)
    return Session(parse_profile(text, path=folder / f"{demo}.toml", plugins_dir=folder),
                   plugins_dir=folder, seed=1)


def _drive(session: Session, seconds: float) -> list[tuple[float, np.ndarray, Status]]:
    """Tick; per tick (t s, TCP position, status code)."""
    session.open()
    session.start_trial()
    rows = []
    try:
        for k in range(int(round(seconds / session.period_s))):
            session.tick(k * session.period_ns)
            rows.append((k * session.period_s, session.state.position.copy(),
                         session.safety.code))
    finally:
        session.close()
    return rows


def _assert_not_moved_by_the_jump(rows, at_s: float, jump_m: float) -> tuple[int, int]:
    """The TCP moves at most a stop's distance from where the first glitched tick found it
    until the episode closes (and the mapper re-anchored); (first, close) tick indices."""
    first = next(k for k, r in enumerate(rows) if r[0] >= at_s and r[2] is Status.INVALID_INPUT)
    close = next(k for k in range(first, len(rows)) if rows[k][2] is not Status.INVALID_INPUT)
    start = rows[first - 1][1]
    moved = max(float(np.linalg.norm(r[1] - start)) for r in rows[first:close + 50])
    print(f"jump {jump_m} m: moved {moved * 1e3:.1f} mm from {rows[first][0]:.3f} s to "
          f"{rows[close][0]:.3f} s (+0.1 s)")
    assert moved <= STOP_M + 0.003, (moved, jump_m)
    return first, close


@pytest.mark.parametrize(("offset", "why"), [([5.0, 0.0, 0.0], "outside [-1.2, 1.2]"),
                                             ([0.0, 0.3, 0.0], "above 10/s")])
def test_a_leap_palm_jump_never_moves_the_arm_by_the_jump(offset, why, tmp_path):
    """leap-sim on the MuJoCo arm in COARSE (s = 1), moving; the palm is reported
    ``offset`` away for 0.5 s from 1.3 s, then back."""
    session = _jumpy("demo-leap", "hand", tmp_path, key="right_palm", offset=offset,
                     at_s=1.3, for_s=0.5)
    rows = _drive(session, 2.6)
    src = session.sources["hand"]
    assert src.glitched, "the glitch never happened"
    first, close = _assert_not_moved_by_the_jump(rows, 1.3, float(np.linalg.norm(offset)))
    assert rows[first][0] == pytest.approx(src.glitched[0] * 1e-9, abs=0.01)  # same tick
    assert session.validity.rejected["hand"] >= 1
    assert any(why in e for e in session.events if e.startswith("INVALID_INPUT")), \
        list(session.events)
    assert not session.governor.latched
    # the arm drives again after the episode (the operator's own motion, re-anchored)
    later = [float(np.linalg.norm(r[1] - rows[close][1])) for r in rows[close:]]
    assert max(later) > 0.005 or rows[-1][2] is Status.OK


def test_an_imu_quaternion_glitch_stops_the_arm_at_once_and_reanchors(tmp_path):
    """imu-sim on the MuJoCo arm in COARSE, moving; the forearm's quaternion is scaled by
    1.5 (not unit) for 0.5 s from 7.3 s: 50 samples at 100 Hz."""
    session = _jumpy("demo-imu", "arm", tmp_path, key="quat", row=2, scale=1.5,
                     at_s=7.3, for_s=0.5)
    rows = _drive(session, 8.4)
    src = session.sources["arm"]
    assert len(src.glitched) >= 45
    first, close = _assert_not_moved_by_the_jump(rows, 7.3, 0.0)
    assert rows[first][0] == pytest.approx(src.glitched[0] * 1e-9, abs=0.003)  # same tick
    assert session.validity.rejected["arm"] == len(src.glitched)
    assert session.safety_events["INVALID_INPUT"] == 1
    # held through the glitch and valid_resume_s of valid samples after it
    assert rows[close][0] - rows[first][0] == pytest.approx(0.5 + 0.2, abs=0.02)
    assert any("not a unit quaternion" in e for e in session.events)
