"""The cwr mapper: the twist it commands, its modes, scales, calibration sources, contracts."""

from __future__ import annotations

import json

import numpy as np
import pytest
from teleop_imu import body, frames, skeleton, store
from teleop_imu.calibration import Calibration
from teleop_imu.lsl import ImuLslSource
from teleop_imu.mapper import CALIBRATION_ATTACHMENT, CwrMapper
from teleop_imu.sim import ImuSimSource

from console import Mode, PluginContext, RobotState, Sample
from console.testing import check_input_source, check_mapper, dummy_state

THETA = np.array([0.2, -0.5, -0.1, -1.2, 0.3])
THETA_DOT = np.array([0.3, -0.2, 0.4, 0.6, -0.5])


def _state(p=(0.45, -0.1, 0.3)) -> RobotState:
    s = dummy_state()
    eef = s.eef.copy()
    eef[:3, 3] = p
    return RobotState(0, s.q, s.qd, eef, s.eef_twist, s.jacobian, s.force, s.torque, s.gripper)


def _stored_mapper(user_dir, mount, **opts) -> CwrMapper:
    cal = Calibration(np.eye(3), mount, 40.0, 0.5, 0.0, "2026-01-01T00:00:00+00:00")
    store.save(store.calibration_path(user_dir, "p"), cal)
    m = CwrMapper({"calibration": "stored", **opts},
                  PluginContext(role="mapper", user_dir=user_dir, profile_name="p"))
    m.reset(_state())
    assert m.calibration is not None and "calibrated from p.imu-calibration.json" in m.status
    return m


def _imu(psi=0.6, psi_dot=0.4, theta=THETA, theta_dot=THETA_DOT, mount=body.NOMINAL_MOUNT):
    q, g = body.imu_readings(theta, theta_dot, psi, psi_dot, mount)
    return {"arm": Sample(0, "arm", "imu", {"quat": q, "gyro": g})}


def test_spatial_twist_reaches_the_tcp_as_v_plus_w_cross_p(teleop_user_dir):
    m = _stored_mapper(teleop_user_dir, body.NOMINAL_MOUNT, twist_frame="spatial")
    state = _state()
    cmd = m.map(_imu(), Mode.COARSE, state, 0.002)
    v_s = skeleton.spatial_twist(THETA, THETA_DOT)
    g = m.opts["gain"]
    w = g * 4.0 * v_s[:3]   # the default 5:4 is eps_l = 5, eps_a = 4 (linear first)
    v = g * 5.0 * v_s[3:] + np.cross(w, state.position)
    np.testing.assert_allclose(cmd.twist, np.r_[w, v], atol=1e-12)
    assert cmd.reanchor   # first tick in a new mode re-anchors
    assert not m.map(_imu(), Mode.COARSE, state, 0.002).reanchor


def test_eq15_default_moves_the_tcp_as_the_rescaled_twist_moves_the_hand(teleop_user_dir):
    """Eq. 15 as written: V' = diag(eps_a I, eps_l I) V_s, and the TCP moves as V' moves
    the model hand point q (the paper's lever), so eps_a changes the translation."""
    m = _stored_mapper(teleop_user_dir, body.NOMINAL_MOUNT)
    assert m.opts["twist_frame"] == "eq15"
    v_s = skeleton.spatial_twist(THETA, THETA_DOT)
    q = skeleton.fk(THETA)[:3, 3]
    g = m.opts["gain"]
    for el, ea in ((5.0, 4.0), (5.0, 2.0)):
        m.set_scale("eps_l", el)
        m.set_scale("eps_a", ea)
        cmd = m.map(_imu(), Mode.COARSE, _state(), 0.002)
        v_rescaled = skeleton.cwr(v_s, ea, el)     # eq. 15
        np.testing.assert_allclose(cmd.twist[:3], g * v_rescaled[:3], atol=1e-12)
        np.testing.assert_allclose(cmd.twist[3:], g * (v_rescaled[3:] + np.cross(
            v_rescaled[:3], q)), atol=1e-12)
    translation = {}
    for ea in (4.0, 2.0):   # eps_a alone changes where the TCP goes
        m.set_scale("eps_a", ea)
        translation[ea] = m.map(_imu(), Mode.COARSE, _state(), 0.002).twist[3:]
    assert np.linalg.norm(translation[4.0] - translation[2.0]) > 1e-3


def test_hand_point_frame_moves_the_tcp_like_the_model_hand(teleop_user_dir):
    m = _stored_mapper(teleop_user_dir, body.NOMINAL_MOUNT, twist_frame="hand_point")
    cmd = m.map(_imu(), Mode.COARSE, _state(), 0.002)
    v_s = skeleton.spatial_twist(THETA, THETA_DOT)
    q = skeleton.fk(THETA)[:3, 3]
    g = m.opts["gain"]
    np.testing.assert_allclose(cmd.twist[:3], g * 4.0 * v_s[:3], atol=1e-12)
    np.testing.assert_allclose(cmd.twist[3:], g * 5.0 * skeleton.point_velocity(v_s, q),
                               atol=1e-12)


def test_body_turn_alone_commands_nothing(teleop_user_dir):
    m = _stored_mapper(teleop_user_dir, body.NOMINAL_MOUNT)
    cmd = m.map(_imu(psi=1.2, psi_dot=0.8, theta_dot=np.zeros(5)), Mode.COARSE, _state(), 0.002)
    np.testing.assert_allclose(cmd.twist, 0.0, atol=1e-12)


def test_modes_presets_and_scales(teleop_user_dir):
    m = _stored_mapper(teleop_user_dir, body.NOMINAL_MOUNT)
    st = _state()
    coarse = m.map(_imu(), Mode.COARSE, st, 0.002).twist
    # linear first, as the paper's tables write a pair: 5:4 is eps_l = 5, eps_a = 4
    assert m.scales() == {"eps_l": 5.0, "eps_a": 4.0} and m.scale_label() == "5:4"
    assert list(m.scales()) == ["eps_l", "eps_a"]
    fine = m.map(_imu(), Mode.FINE, st, 0.002)
    assert fine.reanchor and m.scales() == {"eps_l": 1.0, "eps_a": 2.0}
    np.testing.assert_allclose(fine.twist[:3], coarse[:3] * 2.0 / 4.0, atol=1e-12)
    assert m.scale_label() == "5:4"   # the trial's ratio is the COARSE preset
    single = m.map(_imu(), Mode.SINGLE_AXIS, st, 0.002).twist
    assert np.count_nonzero(single) == 1 and np.count_nonzero(single[:3]) == 0
    rot = m.map(_imu(), Mode.ROTATION, st, 0.002).twist
    np.testing.assert_allclose(rot[3:], 0.0)
    np.testing.assert_allclose(rot[:3], coarse[:3])
    for mode in (Mode.STANDBY, Mode.CLUTCH, Mode.REPRODUCTION):
        held = m.map(_imu(), mode, st, 0.002)
        np.testing.assert_array_equal(held.twist, 0.0)
    m.set_scale("eps_a", 3.0)
    assert m.scale_label() == "5:3"
    m.set_scale("eps_l", 6.0)
    assert m.scale_label() == "6:3"
    with pytest.raises(ValueError, match="scales: eps_l, eps_a, fine_eps_l, fine_eps_a"):
        m.set_scale("s", 1.0)
    with pytest.raises(ValueError, match="outside"):
        m.set_scale("eps_a", float("nan"))


def test_bad_readings_hold(teleop_user_dir):
    m = _stored_mapper(teleop_user_dir, body.NOMINAL_MOUNT)
    st = _state()
    good = _imu()["arm"]
    q = np.array(good.values["quat"])
    q[2] *= 1.01
    for values in ({"quat": q, "gyro": good.values["gyro"]},
                   {"quat": good.values["quat"]},
                   {"quat": good.values["quat"], "gyro": np.full((3, 3), np.inf)},
                   {"quat": np.zeros((2, 4)), "gyro": np.zeros((3, 3))}):
        cmd = m.map({"arm": Sample(0, "arm", "imu", values)}, Mode.COARSE, st, 0.002)
        np.testing.assert_array_equal(cmd.twist, 0.0)


def test_stream_prelude_calibrates_and_then_drives(teleop_user_dir):
    rng = np.random.default_rng(5)
    mount = body.perturbed_mount(rng, 12.0)
    rec = body.stand_stoop(mount, 0.9, rng=rng, gyro_noise=0.005)
    m = CwrMapper({"twist_frame": "spatial"},
                  PluginContext(role="mapper", user_dir=teleop_user_dir))
    m.reset(_state())
    assert m.calibration is None and "waiting" in m.status
    st = _state()
    for key, phase in (("stand", 1.0), ("stoop", 2.0)):
        for q, g in zip(rec[f"{key}_quat"], rec[f"{key}_gyro"], strict=True):
            s = Sample(0, "arm", "imu", {"quat": q, "gyro": g, "calib": np.array([phase])})
            np.testing.assert_array_equal(m.map({"arm": s}, Mode.COARSE, st, 0.002).twist, 0)
    assert m.calibration is None and "stoop" in m.status
    cmd = m.map(_imu(psi=0.9, mount=mount), Mode.COARSE, st, 0.002)
    assert m.calibration is not None and m.calibration_source == "stream", m.status
    v_s = skeleton.spatial_twist(THETA, THETA_DOT)
    g = m.opts["gain"]
    w = g * 4.0 * v_s[:3]
    expected = np.r_[w, g * 5.0 * v_s[3:] + np.cross(w, st.position)]
    assert np.linalg.norm(cmd.twist - expected) < 0.03 * np.linalg.norm(expected)


def test_failed_stream_calibration_says_why(teleop_user_dir):
    rec = body.stand_stoop(body.NOMINAL_MOUNT, 0.0, stoop_deg=6.0)
    m = CwrMapper(None, PluginContext(role="mapper", user_dir=teleop_user_dir))
    m.reset(_state())
    st = _state()
    for key, phase in (("stand", 1.0), ("stoop", 2.0)):
        for q, g in zip(rec[f"{key}_quat"], rec[f"{key}_gyro"], strict=True):
            m.map({"arm": Sample(0, "arm", "imu", {"quat": q, "gyro": g,
                                                   "calib": np.array([phase])})},
                  Mode.COARSE, st, 0.002)
    cmd = m.map(_imu(), Mode.COARSE, st, 0.002)
    np.testing.assert_array_equal(cmd.twist, 0.0)
    assert m.status.startswith("calibration failed: stoop too shallow")


def test_missing_stored_calibration_is_explained(teleop_user_dir):
    m = CwrMapper({"calibration": "stored"},
                  PluginContext(role="mapper", user_dir=teleop_user_dir, profile_name="nobody"))
    m.reset(_state())
    assert m.calibration is None and "run `teleop calibrate`" in m.status
    np.testing.assert_array_equal(m.map(_imu(), Mode.COARSE, _state(), 0.002).twist, 0.0)


def test_a_replay_calibrates_from_the_recording_only(teleop_user_dir):
    """The stored calibration goes into the recording; a replay takes that one, says why
    it holds when the recording has none, even with a file here, and names a bad one."""
    live = _stored_mapper(teleop_user_dir, body.NOMINAL_MOUNT)
    attached = live.attachments()
    media, data = attached[CALIBRATION_ATTACHMENT]
    assert media == "application/json"
    np.testing.assert_array_equal(
        Calibration.from_dict(json.loads(data)).mount, live.calibration.mount)

    def replaying(recorded: dict) -> CwrMapper:
        m = CwrMapper({"calibration": "stored"}, PluginContext(
            role="mapper", user_dir=teleop_user_dir, profile_name="p", recorded=recorded))
        m.reset(_state())
        return m

    m = replaying({CALIBRATION_ATTACHMENT: data})
    assert m.status.startswith("calibrated from the recording's imu-calibration.json")
    np.testing.assert_array_equal(m.map(_imu(), Mode.COARSE, _state(), 0.002).twist,
                                  live.map(_imu(), Mode.COARSE, _state(), 0.002).twist)
    m = replaying({})  # p.imu-calibration.json is here, but the session did not use it
    assert m.calibration is None and m.status == "the recording carries no imu-calibration.json"
    m = replaying({CALIBRATION_ATTACHMENT: b"{not json"})
    assert m.calibration is None and "the recording's imu-calibration.json: unreadable" in m.status
    assert CwrMapper({"calibration": "stream"}).attachments() == {}


def test_contract_suites(teleop_user_dir):
    check_input_source(ImuSimSource)
    check_input_source(ImuLslSource)
    sim = ImuSimSource(None, PluginContext(role="arm"))
    sim.open()
    samples = [s for k in range(800) if (s := sim.read(k * 10_000_000)) is not None]
    check_mapper(CwrMapper, samples[::40])


def test_imu_values_are_documented_shapes():
    sim = ImuSimSource(None, PluginContext(role="arm", seed=3))
    s = sim.read(0)
    assert s.kind == "imu" and s.values["quat"].shape == (3, 4)
    assert s.values["gyro"].shape == (3, 3) and s.values["calib"].shape == (1,)
    assert s.values["truth"].shape == (3,)
    np.testing.assert_allclose(np.linalg.norm(s.values["quat"], axis=1), 1.0, atol=1e-12)
    assert frames.SENSORS == ("pelvis", "upper_arm", "forearm")
