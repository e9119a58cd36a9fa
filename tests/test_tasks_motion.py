"""peg-in-hole (MuJoCo), circle and heading (kinematic backend) with the oracle."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from teleop_mujoco.tasks import CLEARANCE_M, CircleTask, HeadingTask, planar_extents, size_shape  # noqa: E402

from console import PluginContext, RobotState, SafetyStatus, Status  # noqa: E402
from console.engine import run_headless  # noqa: E402
from console.profiles import PluginSpec, load_profile  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def profile():
    return load_profile(str(ROOT / "profiles" / "demo-mujoco.toml"))


@pytest.fixture(scope="module")
def kinematic(profile):
    return replace(profile, backend=PluginSpec("kinematic", {}))


def test_planar_extents_of_an_ellipse_are_its_axes():
    t = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    rot = np.array([[np.cos(0.4), -np.sin(0.4), 0], [np.sin(0.4), np.cos(0.4), 0], [0, 0, 1]])
    pts = (np.stack([0.06 * np.cos(t), 0.02 * np.sin(t), np.zeros_like(t)], 1) @ rot.T) + 1.0
    major, minor, axes = planar_extents(pts)
    assert major == pytest.approx(0.12, rel=1e-4) and minor == pytest.approx(0.04, rel=1e-4)
    assert abs(axes[0] @ rot[:, 0]) == pytest.approx(1.0, abs=1e-6)
    size, shape = size_shape(pts)
    assert size == pytest.approx(math.sqrt(0.12 * 0.04), rel=1e-4)
    assert shape == pytest.approx(3.0, rel=1e-3)


def test_oracle_draws_the_circle(kinematic):
    r = run_headless(kinematic, seed=1, task="circle", operator="oracle")
    m = r["metrics"]
    assert r["success"] is True and m["turns"] >= 1.0
    assert m["size_ratio"] == pytest.approx(1.0, abs=0.02)
    assert m["shape"] == pytest.approx(1.0, abs=0.03)


def test_oracle_cross_directions_follow_the_axes(kinematic):
    r = run_headless(kinematic, seed=1, task="heading", operator="oracle")
    m = r["metrics"]
    assert r["success"] is True and m["waypoints"] == 8
    assert abs(m["direction_u_deg"]) < 1.0 and abs(m["direction_v_deg"]) < 1.0
    assert m["orthogonality_deg"] < 1.0
    assert m["length_u_m"] == pytest.approx(0.16, abs=0.01)


def _state(p: np.ndarray, t_ns: int) -> RobotState:
    eef = np.eye(4)
    eef[:3, 3] = p
    return RobotState(t_ns, np.zeros(6), np.zeros(6), eef, np.zeros(6), None, np.zeros(3),
                      np.zeros(3), 0.085)


def test_heading_metrics_see_a_rotated_cross():
    """Strokes turned by 5° show up as 5° directions (the metric can fail); the turned
    arm ends are still within the 10 mm waypoint tolerance (2 a sin 2.5° = 7 mm)."""
    task = HeadingTask(None, PluginContext(role="task", period_s=0.002))
    task.reset(np.random.default_rng(0))
    c, a = task.center, task.opts["arm"]
    rot = np.radians(5.0)
    u = np.array([math.cos(rot), math.sin(rot), 0.0])
    v = np.array([-math.sin(rot), math.cos(rot), 0.0])
    t = 0
    p = c.copy()
    task.update(_state(p, t), SafetyStatus(), [])
    for w in (u, -u, v, -v):  # out along w and back, in 1 mm steps
        for s in [*np.arange(0, a + 1e-9, 0.001), *np.arange(a, -1e-9, -0.001)]:
            t += 2_000_000
            task.update(_state(c + s * w, t), SafetyStatus(), [])
    res = task.result()
    assert res.success is True
    assert res.metrics["direction_u_deg"] == pytest.approx(5.0, abs=0.1)
    assert res.metrics["direction_v_deg"] == pytest.approx(5.0, abs=0.1)
    assert res.metrics["orthogonality_deg"] == pytest.approx(0.0, abs=0.1)


def _draw(a: float, b: float, **opts):
    """A CircleTask (``opts``) fed one turn (+0.2 rad) of the ellipse with semi-axes ``a``
    (along u, through the start point's direction) and ``b`` (v) about the shown centre."""
    task = CircleTask(opts, PluginContext(role="task", period_s=0.002))
    task.reset(np.random.default_rng(0))
    c = task.center
    t = 0
    task.update(_state(c + [0.0, 0.0, 0.05], t), SafetyStatus(), [])  # away: first motion
    for th in np.linspace(0, 2 * np.pi + 0.2, 3000):
        t += 2_000_000
        task.update(_state(c + [a * math.cos(th), b * math.sin(th), 0.0], t),
                    SafetyStatus(), [])
    return task, task.result()


def test_circle_task_scores_an_ellipse_as_such_and_fails_it():
    """An ellipse (shape 2) and a circle of half the size, each drawn all the way round,
    fail; the shown circle succeeds. Before, any full turn succeeded."""
    r = 0.06   # the task's default radius
    task, res = _draw(r, 0.5 * r)
    assert task.opts["radius"] == r
    assert task.done and res.success is False
    assert res.metrics["shape"] == pytest.approx(2.0, rel=0.01)
    assert res.metrics["size_ratio"] == pytest.approx(math.sqrt(2 * r * r) / (2 * r), rel=0.01)
    task, res = _draw(0.5 * r, 0.5 * r, start_tolerance=0.05)
    assert task.done and res.success is False
    assert res.metrics["size_ratio"] == pytest.approx(0.5, rel=0.02)
    task, res = _draw(r, r)
    assert task.done and res.success is True
    assert res.metrics["shape"] == pytest.approx(1.0, abs=0.01)


def test_oracle_inserts_the_peg(profile):
    r = run_headless(profile, seed=4, task="peg-in-hole", operator="oracle")
    assert r["success"] is True, r
    assert set(r["phases"]) == {"grab", "move", "insert"}
    assert r["metrics"]["clearance_mm"] == pytest.approx(CLEARANCE_M * 1e3) == pytest.approx(1.0)
    assert r["force_stops"] == 0 and r["touch_violations"] == 0
    assert r["time_over_threshold_s"] == 0.0


@pytest.mark.slow
def test_oracle_inserts_the_peg_on_most_seeds(profile):
    ok = [run_headless(profile, seed=s, task="peg-in-hole", operator="oracle")["success"]
          for s in range(10)]
    assert sum(bool(x) for x in ok) >= 9, ok


def test_peg_task_counts_force_stops_and_time_over_the_gate():
    from teleop_mujoco.tasks import PegInHoleTask

    task = PegInHoleTask(None, PluginContext(role="task", period_s=0.002,
                                             profile={"safety": {"f_threshold_n": 40.0}}))
    task.reset(np.random.default_rng(0))
    st = _state(np.array([0.4, 0.0, 0.25]), 0)
    stop = SafetyStatus(Status.FORCE_STOP, frozenset({Status.FORCE_STOP}),
                        frozenset({Status.FORCE_STOP}))
    for k, (f, s) in enumerate([(10, SafetyStatus()), (45, SafetyStatus()), (75, stop),
                                (75, stop), (20, SafetyStatus()), (80, stop)]):
        st2 = replace(st, t_ns=(k + 1) * 2_000_000, force=np.array([0.0, 0.0, float(f)]))
        task.update(st2, s, [])
    res = task.result()
    assert res.force_stops == 2 and res.max_force_n == 80.0
    assert res.time_over_threshold_s == pytest.approx(4 * 0.002)
