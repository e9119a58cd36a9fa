"""Stand–stoop calibration, floating frame, heading and parameter invariance."""

from __future__ import annotations

import numpy as np
import pytest
from teleop_imu import body, calibration, frames, skeleton

from console import CalibrationError, matrix_from_quat, quat_from_matrix


def _calib(mount, psi0, **kw):
    rec = body.stand_stoop(mount, psi0, **kw)
    return calibration.calibrate(rec["stand_quat"], rec["stand_gyro"], rec["stoop_quat"],
                                 body.nominal_up_axes(),
                                 nominal_forward=body.NOMINAL_MOUNT[0][:, 0])


@pytest.mark.parametrize("seed", range(5))
def test_calibration_recovers_body_frame_and_mounts(seed):
    rng = np.random.default_rng(seed)
    mount = body.perturbed_mount(rng, 15.0)
    psi0 = rng.uniform(-np.pi, np.pi)
    cal = _calib(mount, psi0, rng=rng, gyro_noise=0.01, orient_noise_deg=0.3)
    np.testing.assert_allclose(cal.r_g_bf, frames.yaw_rotation(psi0), atol=0.02)
    for i in range(3):
        assert np.degrees(frames.rot_angle(cal.mount[i].T @ mount[i])) < 1.5
    assert 38.0 < cal.stoop_deg < 42.0


def test_calibration_round_trips_through_dict():
    cal = _calib(body.NOMINAL_MOUNT, 0.3)
    back = calibration.Calibration.from_dict(cal.to_dict())
    np.testing.assert_array_equal(back.mount, cal.mount)
    with pytest.raises(CalibrationError, match="mount"):
        calibration.Calibration.from_dict({**cal.to_dict(), "mount": np.eye(3).tolist()})
    with pytest.raises(CalibrationError, match="stoop_deg"):
        calibration.Calibration.from_dict({"r_g_bf": np.eye(3).tolist(), "mount": []})


def test_moving_while_standing_is_reported():
    rec = body.stand_stoop(body.NOMINAL_MOUNT, 0.0)
    q = rec["stand_quat"].copy()
    q[50:, 1] = quat_from_matrix(matrix_from_quat(q[0, 1]) @ skeleton.rot_y(0.3))
    with pytest.raises(CalibrationError, match="moved while standing: the upper-arm"):
        calibration.calibrate(q, rec["stand_gyro"], rec["stoop_quat"], body.nominal_up_axes())
    g = rec["stand_gyro"] + 0.3
    with pytest.raises(CalibrationError, match="gyro rate"):
        calibration.calibrate(rec["stand_quat"], g, rec["stoop_quat"], body.nominal_up_axes())


def test_shallow_or_twisted_stoop_is_reported():
    with pytest.raises(CalibrationError, match="stoop too shallow: the pelvis turned 8"):
        _calib(body.NOMINAL_MOUNT, 0.0, stoop_deg=8.0)
    with pytest.raises(CalibrationError, match="not a forward bend"):
        _calib(body.NOMINAL_MOUNT, 0.0, stoop_deg=25.0, twist_deg=30.0)
    with pytest.raises(CalibrationError, match="backward or sideways"):
        _calib(body.NOMINAL_MOUNT, 0.0, stoop_deg=-30.0)


def test_upside_down_and_swapped_sensors_are_reported():
    flipped = body.NOMINAL_MOUNT.copy()
    flipped[2] = skeleton.rot_x(np.pi) @ flipped[2]   # forearm sensor strapped upside down
    with pytest.raises(CalibrationError, match="forearm sensor is upside down"):
        _calib(flipped, 0.0)
    swapped = body.NOMINAL_MOUNT[[1, 0, 2]]          # pelvis and upper-arm channels swapped
    with pytest.raises(CalibrationError, match="sensors swapped: the pelvis and upper-arm"):
        _calib(swapped, 0.0)
    with pytest.raises(CalibrationError, match="not unit norm"):
        rec = body.stand_stoop(body.NOMINAL_MOUNT, 0.0)
        rec["stand_quat"][3, 2] *= 1.01
        calibration.calibrate(rec["stand_quat"], rec["stand_gyro"], rec["stoop_quat"],
                              body.nominal_up_axes())


def _motion(n=200, seed=0):
    rng = np.random.default_rng(seed)
    theta = np.array([0.2, -0.6, 0.3, 1.0, 0.2]) + 0.2 * rng.standard_normal((n, 5))
    theta_dot = rng.uniform(-1.5, 1.5, (n, 5))
    return theta, theta_dot


def test_imu_twist_equals_model_twist_with_body_turning():
    """With exact mounts the IMU chain returns J_s θ̇ at any heading and yaw rate."""
    rng = np.random.default_rng(1)
    mount = body.perturbed_mount(rng, 15.0)
    theta, theta_dot = _motion()
    for k in range(len(theta)):
        psi, psi_dot = rng.uniform(-np.pi, np.pi), rng.uniform(-2, 2)
        tilt, tilt_dot = rng.uniform(-0.4, 0.4), rng.uniform(-1, 1)
        q, g = body.imu_readings(theta[k], theta_dot[k], psi, psi_dot, mount, tilt, tilt_dot)
        v = frames.imu_twist(q, g, mount)
        np.testing.assert_allclose(v, skeleton.spatial_twist(theta[k], theta_dot[k]), atol=1e-12)
        _, pd, r_f, w_f = frames.segment_states(q, g, mount)
        assert abs(pd - psi_dot) < 1e-12
        np.testing.assert_allclose(skeleton.twist_from_segments(r_f[1], w_f[1], w_f[2]), v,
                                   atol=1e-12)
    # turning the body with a still arm moves nothing
    q, g = body.imu_readings(theta[0], np.zeros(5), 0.7, 1.3, mount)
    np.testing.assert_allclose(frames.imu_twist(q, g, mount), 0.0, atol=1e-12)


def _cross_directions(psi_body, cal, mount):
    """Hand 'cross' strokes (forward/back, left/right) at a body heading -> twist directions."""
    dirs = []
    theta0 = np.array([0.0, -0.9, 0.2, -1.2, 0.0])     # hand forward of the body
    for axis in (1, 2):                                # shoulder pitch / shoulder roll strokes
        td = np.zeros(5)
        td[axis] = 0.8
        q, g = body.imu_readings(theta0, td, psi_body, 0.0, mount)
        v = frames.imu_twist(q, g, cal.mount)
        r_arm, _, r_fa, _ = skeleton.segment_kinematics(theta0, td)
        hand = frames.hand_position(r_arm, r_fa)
        qd = skeleton.point_velocity(v, hand)
        dirs.append(qd / np.linalg.norm(qd))
    return dirs


def test_heading_invariance_within_two_degrees():
    """Fig. 9: the same cross at body headings 0°, 45°, 90° gives the same directions."""
    rng = np.random.default_rng(4)
    mount = body.perturbed_mount(rng, 12.0)
    cal = _calib(mount, 0.0, rng=rng, gyro_noise=0.01, orient_noise_deg=0.3)
    base = _cross_directions(0.0, cal, mount)
    for deg in (45.0, 90.0):
        other = _cross_directions(np.deg2rad(deg), cal, mount)
        for a, b in zip(base, other, strict=True):
            assert np.degrees(np.arccos(np.clip(a @ b, -1, 1))) < 2.0


def test_parameter_invariance_across_arm_lengths():
    """Operators with different true lengths making the same joint motion: the same twist."""
    theta, theta_dot = _motion(50, seed=2)
    twists = []
    for seed, (l1, l2) in enumerate([(0.26, 0.30), (0.31, 0.35), (0.36, 0.40)]):
        rng = np.random.default_rng(10 + seed)
        mount = body.perturbed_mount(rng, 15.0)
        cal = _calib(mount, rng.uniform(-3, 3), rng=rng, gyro_noise=0.01,
                     orient_noise_deg=0.2)
        psi = rng.uniform(-3, 3)
        tw = []
        for th, td in zip(theta, theta_dot, strict=True):
            q, g = body.imu_readings(th, td, psi, 0.0, mount)
            tw.append(frames.imu_twist(q, g, cal.mount))
        twists.append(np.array(tw))
        # the true hand path differs by length; the twist does not depend on it
        assert body.hand_point(theta[0], psi, l1, l2).shape == (3,)
    scale = np.abs(twists[0]).max()
    for other in twists[1:]:
        assert np.abs(other - twists[0]).max() < 0.04 * scale


def test_parameter_invariance_through_the_mapper_with_the_lengths_in_the_readings(
        teleop_user_dir):
    """Three wearers (segment lengths 0.26/0.30 … 0.36/0.40 m) make the same joint motion;
    each stream carries what a sim source sends, the stand–stoop prelude and the ``truth``
    hand position of *that* wearer (their lengths), through the whole ``cwr`` mapper (eq.
    15, the TCP's lever the model hand): the commanded TCP twists are the same, while the
    wearers' true hand paths differ by their lengths. Mutation tried: the mapper taking
    its eq. 15 lever from ``truth`` (÷ 0.3 m) instead of the unit skeleton fails here."""
    from teleop_imu.mapper import CwrMapper

    from console import Mode, PluginContext, Sample
    from console.testing import dummy_state

    theta, theta_dot = _motion(50, seed=2)
    commands, paths = [], []
    mount = body.perturbed_mount(np.random.default_rng(10), 15.0)
    psi = 0.7
    for l1, l2 in [(0.26, 0.30), (0.31, 0.35), (0.36, 0.40)]:
        m = CwrMapper({"calibration": "stream"},
                      PluginContext(role="mapper", user_dir=teleop_user_dir))
        state = dummy_state()
        m.reset(state)
        rec = body.stand_stoop(mount, psi)
        for key, phase in (("stand", 1.0), ("stoop", 2.0)):
            for q, g in zip(rec[f"{key}_quat"], rec[f"{key}_gyro"], strict=True):
                m.map({"arm": Sample(0, "arm", "imu", {"quat": q, "gyro": g, "calib": np.array(
                    [phase])})}, Mode.COARSE, state, 0.01)
        cmd, path = [], []
        for k, (th, td) in enumerate(zip(theta, theta_dot, strict=True)):
            q, g = body.imu_readings(th, td, psi, 0.0, mount)
            truth = body.hand_point(th, psi, l1, l2, np.array([0.0, 0.0, 1.4]))
            s = Sample(k, "arm", "imu", {"quat": q, "gyro": g, "calib": np.array([0.0]),
                                         "truth": truth})
            cmd.append(m.map({"arm": s}, Mode.COARSE, state, 0.01).twist)
            path.append(truth)
        assert m.calibration_source == "stream", m.status
        commands.append(np.array(cmd))
        paths.append(np.array(path))
    scale = np.abs(commands[0]).max()
    assert scale > 0.01
    for other, path in zip(commands[1:], paths[1:], strict=True):
        np.testing.assert_allclose(other, commands[0], atol=1e-9 * scale)
        assert np.abs(path - paths[0]).max() > 0.03   # the lengths did reach the readings
