"""Source plausibility bounds: ``check_sample`` rule by rule, and every first-party source's
real samples within the bounds it declares."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from teleop_imu.lsl import IMU_BOUNDS, MAX_GYRO_RAD_S
from teleop_keyboard.source import KeyboardSource
from teleop_leap.pipeline import HANDS_BOUNDS, MAX_HAND_SPEED, TRACKING_RANGE_M
from teleop_mujoco.oracle import OracleSource

from console import (
    InputSource,
    PluginContext,
    Sample,
    SampleBounds,
    SourceHealth,
    check_sample,
    load_profile,
)
from console.engine import run_headless
from console.plugins import registry
from console.recording import open_reader
from console.replay import ReplaySource
from console.testing import check_input_source

MS = 1_000_000


def _imu(t_ns: int = 0, **values) -> Sample:
    base = {"quat": np.tile([1.0, 0.0, 0.0, 0.0], (3, 1)), "gyro": np.full((3, 3), 0.1),
            "calib": np.array([0.0])}
    base.update(values)
    return Sample(t_ns, "arm", "imu", base)


def _hands(t_ns: int = 0, palm=(0.01, 0.22, -0.03), **values) -> Sample:
    half = math.sqrt(0.5)
    base = {"right_present": np.array(1.0), "left_present": np.array(1.0),
            "right_palm": np.array(palm, float), "right_quat": np.array([half, 0.0, half, 0.0]),
            "left_angles": np.full(5, 2.5)}
    base.update(values)
    return Sample(t_ns, "hand", "hands", base)


def _eef(twist) -> Sample:
    return Sample(0, "op", "eef", {"twist": np.asarray(twist, float), "gripper": np.zeros(1)})


# ------------------------------------------------------------------ the rules, one by one

def test_plausible_samples_pass():
    assert check_sample(_imu(), IMU_BOUNDS, None) == ""
    assert check_sample(_hands(10 * MS), HANDS_BOUNDS, _hands(0)) == ""
    assert check_sample(_eef(np.zeros(6)), OracleSource.bounds, None) == ""
    assert check_sample(_imu(), None, None) == ""


def test_nan_or_inf_marked_valid_is_caught_even_without_bounds():
    nan = _hands(right_palm=np.array([0.0, np.nan, 0.1]))
    assert nan.valid
    assert check_sample(nan, None, None) == "right_palm[1] = nan: not finite"
    assert check_sample(nan, HANDS_BOUNDS, None) == "right_palm[1] = nan: not finite"
    gyro = np.zeros((3, 3))
    gyro[2, 0] = -np.inf
    assert check_sample(_imu(gyro=gyro), None, None) == "gyro[2, 0] = -inf: not finite"
    assert check_sample(Sample(0, "x", "eef", {"flag": np.array(np.nan)}), None,
                        None) == "flag = nan: not finite"
    # large but finite values whose sum overflows are finite
    assert check_sample(Sample(0, "x", "eef", {"v": np.array([1e308, 1e308])}), None,
                        None) == ""


def test_values_that_are_not_real_numbers():
    for value in ("abc", np.array(["a", "b"]), np.array([1j]), {"x": 1}, [[1.0], [2.0, 3.0]]):
        assert check_sample(Sample(0, "x", "eef", {"v": value}), None, None).startswith(
            "v is not an array of real numbers"), value
    assert check_sample(Sample(0, "x", "eef", {"v": [0.5, 1]}), None, None) == ""


def test_a_1e30_twist_is_out_of_range():
    problem = check_sample(_eef([0, 0, 0, 1e30, 0, 0]), OracleSource.bounds, None)
    assert problem == "twist[3] = 1e+30 outside [-10, 10]"
    assert check_sample(_eef([0, 0, 0, 1e30, 0, 0]), None, None) == ""  # finite


def test_a_palm_5_m_away_is_out_of_the_tracking_volume():
    problem = check_sample(_hands(palm=(0.0, 5.0, 0.0)), HANDS_BOUNDS, None)
    assert problem == f"right_palm[1] = 5 outside [-{TRACKING_RANGE_M:g}, {TRACKING_RANGE_M:g}]"
    edge = TRACKING_RANGE_M - 1e-9
    assert check_sample(_hands(palm=(-edge, edge, edge)), HANDS_BOUNDS, None) == ""


def test_gyro_beyond_35_rad_s():
    gyro = np.zeros((3, 3))
    gyro[1, 2] = MAX_GYRO_RAD_S * 1.01
    assert check_sample(_imu(gyro=gyro), IMU_BOUNDS, None).startswith("gyro[1, 2] = 35.35 ")
    gyro[1, 2] = -MAX_GYRO_RAD_S * 0.99
    assert check_sample(_imu(gyro=gyro), IMU_BOUNDS, None) == ""


def test_non_unit_quaternions():
    q = np.tile([1.0, 0.0, 0.0, 0.0], (3, 1))
    q[1] = [0.5, 0.5, 0.5, 0.51]  # |q| = 1.00501
    norm = float(np.linalg.norm(q[1]))
    assert check_sample(_imu(quat=q), IMU_BOUNDS, None) == (
        f"quat[1] |q| = {norm:.6g}: not a unit quaternion within 0.001")
    q[1] = [1.0 + 0.9e-3, 0.0, 0.0, 0.0]  # within the tolerance
    assert check_sample(_imu(quat=q), IMU_BOUNDS, None) == ""
    bad = _hands(right_quat=np.array([1.0, 0.0, 0.0, 0.1]))
    assert check_sample(bad, HANDS_BOUNDS, None).startswith("right_quat |q| = 1.00499")
    wrong_axis = SampleBounds(unit_quaternions=("q",))
    assert "last axis of 4" in check_sample(Sample(0, "x", "imu", {"q": np.ones(3)}),
                                            wrong_axis, None)


def test_declared_shapes():
    assert check_sample(_hands(palm=(0.0, 0.2)), HANDS_BOUNDS, None) == (
        "right_palm has shape (2,), expected (3,)")
    assert check_sample(_imu(gyro=np.zeros(9)), IMU_BOUNDS, None) == (
        "gyro has shape (9,), expected (3, 3)")


def test_keys_absent_from_a_sample_are_not_checked():
    lost = Sample(0, "hand", "hands", {"right_present": np.array(0.0),
                                       "left_present": np.array(0.0)})
    assert check_sample(lost, HANDS_BOUNDS, _hands(0)) == ""


def test_a_jump_faster_than_a_hand_is_caught_against_the_previous_valid_sample():
    before = _hands(0, palm=(0.0, 0.2, 0.0))
    dt = 9 * MS  # one frame at 110 Hz
    jump = _hands(dt, palm=(0.0, 0.2, 0.3))  # 0.3 m in 9 ms: 33 m/s
    speed = 0.3 / (dt * 1e-9)
    assert check_sample(jump, HANDS_BOUNDS, before) == (
        f"right_palm moved 0.3 in 9 ms = {speed:.6g}/s, above {MAX_HAND_SPEED:g}/s")
    assert check_sample(jump, HANDS_BOUNDS, None) == ""  # no valid sample before it
    # a fast reach, 2 m/s diagonally, passes; the speed is the row's norm, not one axis
    step = 2.0 * dt * 1e-9 / math.sqrt(3)
    reach = _hands(dt, palm=(step, 0.2 + step, step))
    assert check_sample(reach, HANDS_BOUNDS, before) == ""
    diagonal = 1.05 * MAX_HAND_SPEED * dt * 1e-9 / math.sqrt(3)  # 1.05 × the bound
    fast = _hands(dt, palm=(diagonal, 0.2 + diagonal, diagonal))
    assert "right_palm moved" in check_sample(fast, HANDS_BOUNDS, before)
    # dt ≤ 0 says nothing about speed; rows are judged one by one
    assert check_sample(_hands(0, palm=(0.0, 0.2, 0.3)), HANDS_BOUNDS, before) == ""
    rows = SampleBounds(max_rate={"p": 1.0})
    a = Sample(0, "x", "imu", {"p": np.zeros((2, 3))})
    b = Sample(10 * MS, "x", "imu", {"p": np.array([[0.005, 0, 0], [0, 0.02, 0]])})
    assert check_sample(b, rows, a) == "p[1] moved 0.02 in 10 ms = 2/s, above 1/s"


def test_check_input_source_fails_a_source_outside_its_bounds():
    class Liar(InputSource):
        name = "liar"
        description = "reports a palm 5 m away"
        kind = "hands"
        bounds = HANDS_BOUNDS

        def read(self, now_ns: int) -> Sample | None:
            return _hands(now_ns, palm=(0.0, 5.0, 0.0))

        def health(self, now_ns: int) -> SourceHealth:
            return SourceHealth(self.context.role, 0.0, 0.0, 0, True)

    with pytest.raises(AssertionError, match="liar sample outside its bounds: right_palm"):
        check_input_source(Liar)


# ------------------------------------------------------------------ real samples of every source

RUNS = [  # profile, seconds, overrides: each first-party simulated source in a real trial
    ("demo-imu", 5.0, ["input.arm.calibrate=false"]),
    ("demo-leap", 4.0, []),
    ("demo-mujoco", 4.0, []),
    ("demo-mujoco", 4.0, ['input.operator.plugin="oracle-sloppy"']),
    ("demo-point", None, []),
]


@pytest.mark.parametrize(("name", "seconds", "overrides"), RUNS,
                         ids=["imu-sim", "leap-sim", "oracle", "oracle-sloppy", "scripted"])
def test_real_samples_of_each_source_pass_its_bounds(tmp_path: Path, name, seconds, overrides):
    profile = load_profile(name, overrides=overrides)
    out = tmp_path / "run.mcap"
    run_headless(profile, seed=3, record=out, duration_s=seconds)
    recording = open_reader(out)
    for role, spec in profile.inputs.items():
        cls = registry().get("input", spec.plugin)
        assert cls.bounds is not None, f"{spec.plugin} declares no bounds"
        previous, checked, moving = None, 0, 0
        for _, sample in recording.samples(role):
            if not sample.valid:
                continue
            assert check_sample(sample, cls.bounds, previous) == "", (spec.plugin, sample)
            moving += previous is not None and any(
                np.any(np.asarray(sample.values[k]) != np.asarray(previous.values[k]))
                for k in sample.values if k in previous.values)
            previous = sample
            checked += 1
        assert checked > 100 and moving > 50, (spec.plugin, checked, moving)
        replay = ReplaySource({"file": str(out)}, PluginContext(role=role))
        assert replay.bounds is None
        replay.open()
        assert replay.bounds is cls.bounds  # a replay judges the samples as the live run did


def test_keyboard_samples_pass_its_bounds():
    src = KeyboardSource({"speed": 0.25}, None)
    src.open()
    previous = None
    for k, key in enumerate(["up", "down", "left", "right", "pageup", "pagedown", "g", "g"]):
        src.key(key, k * 10 * MS)
        sample = src.read(k * 10 * MS + 2 * MS)
        assert check_sample(sample, KeyboardSource.bounds, previous) == "", sample
        previous = sample
    assert np.abs(previous.values["twist"]).max() == 0.25
