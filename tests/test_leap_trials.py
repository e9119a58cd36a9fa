"""Whole simulated trials with the Leap gesture scheme (leap-sim -> incremental -> governor).

Default suite: a short reach trial on the kinematic arm (gestures, coarse, fine, single
axis). Slow studies (``-m slow``): 20 seeds of pick-place and of peg-in-hole on the MuJoCo
arm, with phase times and the fine-mode step-size histogram printed (paper Figs. 11, 16).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from teleop_leap.pipeline import EVENT_GESTURES

from console.engine import Session, run_headless
from console.profiles import load_profile, parse_profile

REACH = """
[operator]
name = "leap-reach"
[engine]
max_trial_s = 40.0
[input.hand]
plugin = "leap-sim"
[mapper]
plugin = "incremental"
[backend]
plugin = "kinematic"
[task]
plugin = "reach"
target = [0.45, 0.12, 0.18]
tolerance = 0.002
hold_s = 0.3
"""


def _trial(profile, seed: int) -> tuple[dict, Session]:
    s = Session(profile, seed=seed)
    try:
        s.open()
        s.run()
    finally:
        s.close()
    return s.report(1.0), s


def test_reach_trial_with_gestures_coarse_fine_and_single_axis():
    report, s = _trial(parse_profile(REACH, name="leap-reach"), seed=4)
    assert report["success"] is True, report
    assert report["latched"] == [] and report["total_time_s"] < 30.0
    transitions = [e for e in s.events if "→" in e]
    assert any(e.startswith("START") for e in transitions)
    assert any(e.startswith("FINE") for e in transitions)  # fine near the target
    steps = np.array([x for _, x in s.mapper.steps])
    assert len(steps) and np.all(steps < 0.001)  # fine steps are sub-millimetre
    # every mode event came from a gesture the operator meant (transitions were rejected)
    src = s.sources["hand"]
    intended = src.operator.intended
    for t_ns, ev in src.pipeline.event_log:
        if ev.value == "SINGLE_AXIS_RELEASED":
            continue
        label = EVENT_GESTURES[ev]
        t = t_ns * 1e-9
        assert any(g == label and t - 2.0 <= t0 <= t for t0, g in intended), (t, ev)
    assert len(src.pipeline.event_log) >= 3  # START, FINE, SINGLE_AXIS_HELD at least


def test_fine_mode_moves_the_robot_s_fine_times_the_hand_measured_at_the_robot():
    """Fig. 16 measured where it happens: in each FINE episode of the reach trial the
    robot's TCP moves ``s_fine · R_BL · ΔP`` of the palm's displacement (eq. 3, within
    0.3 mm + 15 %), read from the robot state and the source's samples, not the mapper's own
    bookkeeping; and most of the TCP's per-frame steps are under 1 mm. Mutation tried: the
    mapper keeping s_coarse in FINE fails the first check (20× the displacement)."""
    from teleop_leap.mapper import R_BL_PAPER

    prof = parse_profile(REACH, name="leap-reach")
    s = Session(prof, seed=4)
    rows: list[tuple[str, object, np.ndarray]] = []

    def watch() -> bool:
        rows.append((s.fsm.mode.value, s.latest.get("hand"), s.state.position.copy()))
        return False

    try:
        s.open()
        s.run(stop=watch)
    finally:
        s.close()
    r_bl = np.array(R_BL_PAPER).reshape(3, 3)
    s_fine = float(s.mapper.opts["s_fine"])
    episodes, cur = [], []
    for mode, sample, eef in rows:
        if mode == "FINE" and sample is not None and sample.values.get("right_palm") is not None:
            cur.append((sample, eef))
        elif cur:
            episodes.append(cur)
            cur = []
    if cur:
        episodes.append(cur)
    checked, steps = 0, []
    for ep in episodes:
        if len(ep) < 100:
            continue
        palm0 = np.asarray(ep[5][0].values["right_palm"], float)
        palm1 = np.asarray(ep[-1][0].values["right_palm"], float)
        want = s_fine * r_bl @ (palm1 - palm0)
        got = ep[-1][1] - ep[5][1]
        assert np.linalg.norm(got - want) < 0.0003 + 0.15 * np.linalg.norm(want), (got, want)
        checked += 1
        frames = [e for k, (smp, e) in enumerate(ep) if k == 0 or smp is not ep[k - 1][0]]
        steps += list(np.linalg.norm(np.diff(np.array(frames), axis=0), axis=1))
    assert checked >= 1
    steps_mm = np.array(steps) * 1e3
    assert np.mean(steps_mm < 1.0) > 0.5 and steps_mm.max() > 0.0


def _study(task: str, seeds: range) -> list[tuple[dict, np.ndarray]]:
    out = []
    for seed in seeds:
        report, s = _trial(load_profile("profiles/demo-leap.toml").with_task(task), seed)
        steps = np.array([x for mode, x in s.mapper.steps if x > 0])
        out.append((report, steps))
    return out


def _failures(rows: list[tuple[dict, np.ndarray]]) -> str:
    bad = [r for r, _ in rows if r["success"] is not True]
    return "\n".join(f"  seed {r['seed']}: success={r['success']} latched={r['latched']} "
                     f"safety={r['safety_events']} phases={r['phases']}" for r in bad)


def _phase_table(rows: list[tuple[dict, np.ndarray]], names: tuple[str, ...]) -> str:
    lines = []
    for name in names:
        vals = np.array([r["phases"][name] for r, _ in rows if name in r["phases"]])
        if len(vals):
            lines.append(f"  {name:8s} {vals.mean():6.2f} ± {vals.std():5.2f} s  (n={len(vals)})")
    return "\n".join(lines)


def _step_histogram(rows: list[tuple[dict, np.ndarray]]) -> tuple[str, float]:
    steps = np.concatenate([s for _, s in rows]) * 1e3  # mm
    edges = [0, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, np.inf]
    counts, _ = np.histogram(steps, edges)
    lines = [f"  [{a:g}, {b:g}) mm: {c:6d}  ({100 * c / len(steps):5.1f} %)"
             for a, b, c in zip(edges[:-1], edges[1:], counts, strict=True)]
    return "\n".join(lines), float(np.mean(steps < 1.0))


@pytest.mark.slow
def test_pick_place_20_seeds():
    rows = _study("pick-place", range(20))
    ok = [r["success"] is True for r, _ in rows]
    print(f"\npick-place with leap-sim: {sum(ok)}/20 succeeded; touch violations "
          f"{sum(r['touch_violations'] for r, _ in rows)}, out "
          f"{sum(bool(r['boundary_violation']) for r, _ in rows)}, FORCE_STOPs "
          f"{sum(r['force_stops'] for r, _ in rows)}")
    times = [r["total_time_s"] for r, _ in rows if r["total_time_s"]]
    print(f"  total time {np.mean(times):.1f} ± {np.std(times):.1f} s")
    print(_phase_table(rows, ("grab", "carry", "release")))
    print(_failures(rows))
    assert sum(ok) >= 18


PAPER_FIG_11 = {"grab": (62.72, 10.51), "move": (36.19, 8.41), "insert": (39.74, 9.48)}
"""The Leap gesture paper, Fig. 11: phase times, mean ± SD over ten sets by two operators (s)."""


@pytest.fixture(scope="module")
def peg_rows():
    return _study("peg-in-hole", range(20))


@pytest.mark.slow
def test_peg_in_hole_20_seeds_phase_times_and_fine_steps(peg_rows):
    rows = peg_rows
    ok = [r["success"] is True for r, _ in rows]
    no_stop = [r["force_stops"] == 0 for r, _ in rows]
    hist, under_1mm = _step_histogram(rows)
    print(f"\npeg-in-hole with leap-sim: {sum(ok)}/20 inserted, {sum(no_stop)}/20 without "
          f"FORCE_STOP; max force {max(r['max_force_n'] for r, _ in rows):.1f} N")
    print("phase times (ours; paper Fig. 11: grab 62.72 ± 10.51, move 36.19 ± 8.41, insert "
          "39.74 ± 9.48 s):")
    print(_phase_table(rows, ("grab", "move", "insert")))
    print("fine-mode step sizes per tracking frame (paper Fig. 16: most under 1 mm):")
    print(hist)
    print(f"  under 1 mm: {100 * under_1mm:.1f} %")
    print(_failures(rows))
    assert sum(ok) >= 16
    assert sum(no_stop) >= 18
    assert under_1mm > 0.5


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=(
    "Fig. 11: the simulated Leap operator grabs and moves 5-9x faster than the paper's "
    "operators (seeds 1-2: grab 6.6 / 6.4 s, move 10.9 / 10.5 s against 62.7 and 36.2 s) and "
    "its longest phase is the insert (47.9 / 49.6 s against 39.7 s: the search for the "
    "hole), not the grab: it has no reaction time, no Fitts'-law movement time and no "
    "visual search for the peg; the human operator model (issue 18, item 4) is not built "
    "yet. Strict: it fails the day it matches."))
def test_fig_11_phase_times_match_the_paper_within_one_sd(peg_rows):
    """Each phase's mean over the successful seeds within the paper's ± 1 SD, and the
    grab phase the longest, as in Fig. 11."""
    ok = [r for r, _ in peg_rows if r["success"] is True]
    means = {k: float(np.mean([r["phases"][k] for r in ok])) for k in PAPER_FIG_11}
    for k, (mean, sd) in PAPER_FIG_11.items():
        assert abs(means[k] - mean) <= sd, (k, means[k], mean, sd)
    assert max(means, key=means.get) == "grab", means


@pytest.mark.slow
def test_teleop_run_headless_json_on_demo_leap(capsys):
    from console.cli import main

    rc = main(["run", "--headless", "--profile", "profiles/demo-leap.toml", "--seed", "3",
               "--json"])
    report = json.loads(capsys.readouterr().out)
    assert rc == 0 and report["success"] is True and report["profile"] == "demo-leap"


def test_run_headless_api_accepts_the_demo_profile_short():
    """The demo profile validates and starts a trial (a few simulated seconds)."""
    report = run_headless(load_profile("profiles/demo-leap.toml"), seed=0, duration_s=1.0)
    assert report["profile"] == "demo-leap" and report["latched"] == []
    assert report["scale"] == "1/0.05"


def test_hybrid_profile_runs_with_the_leap_commander_absent():
    """IMU-CWR positions; the Leap commander (no service here) never stalls the arm."""
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    prof = load_profile("profiles/hybrid.toml",
                        overrides=[f'input.hand.url="ws://127.0.0.1:{port}"'])
    s = Session(prof, seed=1)
    try:
        s.open()
        s.start_trial()
        for k in range(int(10.0 / 0.002)):  # stand-stoop prelude, ready posture, START
            s.tick(k * 2_000_000)
        health = {h.name: h for h in s.snapshot().sources}
        assert not health["hand"].connected and "127.0.0.1" in health["hand"].error
        # stale only until the first samples arrived, never because the Leap is absent
        assert s.safety_events.get("STALE_INPUT", 0) <= 1
        assert s.latest["hand"].motion is False
        assert not s.governor.latched
        assert s.fsm.mode.value != "STANDBY"  # the IMU operator's button engaged it
    finally:
        s.close()


@pytest.mark.slow
def test_reproduction_of_a_pick_place_demonstration_on_mujoco():
    """The operator demonstrates pick-place; REPRODUCE replays it by GMR on the MuJoCo arm."""
    from console.engine import OperatorCommand

    s = Session(load_profile("profiles/demo-leap.toml"), seed=2)
    try:
        s.open()
        s.run()
        assert s.results[-1][1].success is True
        demo = s.mapper.demonstration()
        codes = []
        govern = s.governor.govern

        def spy(twist, state, dt, **kw):
            out, status = govern(twist, state, dt, **kw)
            codes.append(status.code)
            return out, status

        s.governor.govern = spy
        # the scene as it was: the cylinder back in its start circle, the arm at home
        s.state = s.backend.home(s.task.reset(np.random.default_rng([s.seed, s.trial - 1])))
        s.mapper.reset(s.state)
        s.apply(OperatorCommand("mode_event", "REPRODUCE"))
        k0 = s.ticks
        for k in range(k0, k0 + int((demo[-1, 0] + 15.0) / 0.002)):
            s.tick(k * 2_000_000)
        replay = s.mapper.replayed()
        assert replay[-1, 0] == pytest.approx(demo[-1, 0])
        ref = np.column_stack([np.interp(replay[:, 0], demo[:, 0], demo[:, i])
                               for i in (1, 2, 3)])
        rms = float(np.sqrt(np.mean(np.sum((replay[:, 1:] - ref) ** 2, axis=1))))
        print(f"\nreproduction on MuJoCo: {len(demo)} demo samples over {demo[-1, 0]:.1f} s, "
              f"replay RMS {rms * 1e3:.2f} mm; governor codes {sorted({c.name for c in codes})}")
        assert rms < 0.005
        assert not s.governor.latched
    finally:
        s.close()


def test_tracking_loss_mid_trial_stales_stops_and_needs_reengaging_without_a_jump():
    """The right hand is lost for 0.4 s: STALE_INPUT, STOP, re-engage (START), no jump."""
    text = REACH.replace('plugin = "leap-sim"',
                         'plugin = "leap-sim"\ndropouts_per_min = 6.0\ndropout_s = 0.4')
    s = Session(parse_profile(text, name="leap-reach-loss"), seed=1)
    try:
        s.open()
        s.start_trial()
        prev, max_step = s.state.position.copy(), 0.0
        for k in range(int(40.0 / 0.002)):
            s.tick(k * 2_000_000)
            max_step = max(max_step, float(np.linalg.norm(s.state.position - prev)))
            prev = s.state.position.copy()
            if s.task_done:
                break
        s.stop_trial()
        report = s.report(1.0)
        src = s.sources["hand"]
        assert src.dropouts >= 1 and report["safety_events"].get("STALE_INPUT", 0) >= 1
        events = [e.value for _, e in src.pipeline.event_log]
        stop = events.index("STOP")
        assert "START" in events[stop:]  # engaged again after reacquiring
        assert report["success"] is True, report
        assert max_step <= 0.25 * 0.002 + 1e-6  # never faster than the speed limit: no jump
    finally:
        s.close()
