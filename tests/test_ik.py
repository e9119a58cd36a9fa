"""Differential IK (console/ik.py): reaching, limits under random streams, singularities."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from teleop_mujoco.backend import ARM_JOINTS, SCENE, TCP_SITE, KinematicBackend, home_qpos  # noqa: E402

from console import Command, TaskSetup  # noqa: E402
from console.ik import (  # noqa: E402
    ArmKinematics,
    IKInfo,
    IKParams,
    _dls,
    adaptive_damping,
    ik_step,
    pose_error,
)
from console.safety import Governor, SafetyConfig  # noqa: E402
from console.types import Status  # noqa: E402

DT = 0.002


@pytest.fixture(scope="module")
def kin() -> ArmKinematics:
    return ArmKinematics.from_mjcf(SCENE, ARM_JOINTS, TCP_SITE)


@pytest.fixture(scope="module")
def params(kin) -> IKParams:
    return IKParams(kin.q_min, kin.q_max, np.full(6, np.pi), posture=home_qpos(SCENE))


def _rot_angle(r: np.ndarray) -> float:
    return float(np.arccos(np.clip((np.trace(r) - 1) / 2, -1, 1)))


def test_pose_error_is_the_exact_one_second_twist():
    """Integrating the returned twist for 1 s from ``current`` lands on ``target``."""
    rng = np.random.default_rng(0)
    for angle in (0.0, 1e-6, 0.7, 2.5, np.pi - 1e-7):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        r = np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k  # Rodrigues
        cur, tgt = np.eye(4), np.eye(4)
        cur[:3, 3] = [0.1, 0.2, 0.3]
        tgt[:3, :3] = r
        tgt[:3, 3] = [0.3, -0.1, 0.2]
        tw = pose_error(cur, tgt)
        assert np.linalg.norm(tw[:3]) == pytest.approx(angle, abs=1e-6)
        if angle > 1e-3:
            np.testing.assert_allclose(tw[:3] / np.linalg.norm(tw[:3]), axis, atol=1e-6)
        np.testing.assert_allclose(tw[3:], [0.2, -0.3, -0.1])


def test_damping_is_zero_far_from_singularities_and_grows_to_lambda_max():
    assert adaptive_damping(0.05, 0.04, 0.04) == 0.0
    assert adaptive_damping(0.0, 0.04, 0.04) == pytest.approx(0.04)
    lams = [adaptive_damping(s, 0.04, 0.04) for s in np.linspace(0.04, 0, 20)]
    assert np.all(np.diff(lams) >= 0)


def test_exact_solution_away_from_singularities(kin, params):
    q = home_qpos(SCENE)
    _, jac = kin.fk_jacobian(q)
    tw = np.array([0.1, -0.2, 0.05, 0.05, 0.02, -0.03])
    qd, info = ik_step(jac, tw, q, DT, params)
    assert info.damping == 0.0
    np.testing.assert_allclose(jac @ qd, tw, atol=1e-12)


@pytest.mark.parametrize("n", [4, 6, 7])
def test_dls_step_equals_the_svd_formula(n):
    """The Cholesky DLS equals ``V diag(σ/(σ²+λ²)) Uᵀ V + (I − J⁺_λ J) x`` from an SVD,
    far from and near singularities, for tall, square and wide Jacobians."""
    rng = np.random.default_rng(n)
    eps, lam_max = 0.04, 0.04
    for k in range(300):
        u, _ = np.linalg.qr(rng.normal(size=(6, 6)))
        v, _ = np.linalg.qr(rng.normal(size=(n, n)))
        r = min(6, n)
        sig = np.sort(rng.uniform(0.05, 2.0, r))[::-1]
        sig[-1] = [1.0, 0.03, 1e-3, 0.0][k % 4] * sig[-1]  # healthy, damped, near, singular
        jac = u[:, :r] @ np.diag(sig) @ v[:, :r].T
        tw, x = rng.normal(size=6), rng.normal(size=n)
        smin = sig[-1]
        lam = adaptive_damping(smin, eps, lam_max)
        pinv = v[:, :r] @ np.diag(sig / (sig**2 + lam**2)) @ u[:, :r].T
        expected = pinv @ tw + (np.eye(n) - pinv @ jac) @ x
        qd, got_lam, gram = _dls(jac, tw, x, eps, lam_max)
        np.testing.assert_allclose(qd, expected, atol=1e-9 * max(1.0, np.abs(expected).max()))
        info = IKInfo(gram, got_lam, 1.0)
        assert info.sigma_min == pytest.approx(smin, abs=1e-7)
        if smin > 1e-9:  # the singular ones: huge or inf
            assert info.cond == pytest.approx(sig[0] / smin, rel=1e-6)
        assert got_lam == pytest.approx(lam, abs=1e-6)


def test_reaches_random_reachable_targets_within_1_mm(kin, params):
    rng = np.random.default_rng(11)
    home = home_qpos(SCENE)
    worst_p = worst_r = 0.0
    reached = 0
    for _ in range(25):
        while True:
            q_goal = home + rng.uniform(-0.7, 0.7, 6)
            _, jg = kin.fk_jacobian(q_goal)
            if np.linalg.cond(jg) < 12:
                break
        target = kin.fk(q_goal)
        q = home.copy()
        for _ in range(4000):
            t, jac = kin.fk_jacobian(q)
            err = pose_error(t, target)
            if np.linalg.norm(err[3:]) < 2e-4 and np.linalg.norm(err[:3]) < 1e-3:
                break
            tw = 5.0 * err
            tw[:3] *= min(1.0, 1.0 / max(np.linalg.norm(tw[:3]), 1e-12))
            tw[3:] *= min(1.0, 0.25 / max(np.linalg.norm(tw[3:]), 1e-12))
            qd, _ = ik_step(jac, tw, q, DT, params)
            q = q + qd * DT
        t = kin.fk(q)
        worst_p = max(worst_p, np.linalg.norm(t[:3, 3] - target[:3, 3]))
        worst_r = max(worst_r, _rot_angle(t[:3, :3].T @ target[:3, :3]))
        reached += 1
    assert reached == 25
    assert worst_p <= 1e-3
    assert worst_r <= 2e-3


def test_random_command_streams_never_exceed_joint_limits(kin, params):
    """10,000 streams of 3 steps from random configurations (30 % of the joints at or
    inside the margins), random twists up to 10× the governor's limits, changing each
    step: the speed and position limits hold and no joint moves further out."""
    rng = np.random.default_rng(5)
    lo, hi, qdmax, m = params.q_min, params.q_max, params.qd_max, params.margin
    n, steps = 10_000, 3
    q0 = rng.uniform(lo, hi, (n, 6))
    near = rng.uniform(size=(n, 6)) < 0.3
    edge = np.where(rng.uniform(size=(n, 6)) < 0.5, lo + rng.uniform(0, 0.06, (n, 6)),
                    hi - rng.uniform(0, 0.06, (n, 6)))
    q0 = np.where(near, edge, q0)
    scale = np.r_[np.full(3, 10.0), np.full(3, 2.5)]
    twists = rng.normal(size=(n, steps, 6)) * scale
    speed_over = pos_over = outward = 0
    for i in range(n):
        q = q0[i]
        for k in range(steps):
            _, jac = kin.fk_jacobian(q)
            qd, _ = ik_step(jac, twists[i, k], q, DT, params)
            nxt = q + qd * DT
            speed_over += bool((np.abs(qd) > qdmax * (1 + 1e-12)).any())
            pos_over += bool((nxt < lo - 1e-12).any() or (nxt > hi + 1e-12).any())
            outward += bool((qd[q < lo + m] < -1e-12).any() or (qd[q > hi - m] > 1e-12).any())
            q = nxt
    assert (speed_over, pos_over, outward) == (0, 0, 0)


def test_non_finite_input_is_refused(kin, params):
    q = home_qpos(SCENE)
    _, jac = kin.fk_jacobian(q)
    with pytest.raises(ValueError, match="finite"):
        ik_step(jac, np.array([np.nan, 0, 0, 0, 0, 0]), q, DT, params)
    with pytest.raises(ValueError, match="dt"):
        ik_step(jac, np.zeros(6), q, 0.0, params)


def _wrist_rotation(kin):
    """Home posture, and a rotation about an axis through the wrist centre that turns
    wrist_2 from -π/2 toward 0 while tilting slightly off its axis (the path passes
    near q5 = 0, where the exact IK would flip joints 4 and 6)."""
    q = home_qpos(SCENE)
    kin.fk(q)
    w5 = kin.data.oMi[5]  # wrist_2 joint frame: its axis is the local z
    axis = w5.rotation[:, 2] + 0.05 * w5.rotation[:, 0]
    omega = 0.5 * axis / np.linalg.norm(axis)
    return q, omega, w5.translation.copy()


def _twist(kin, q, omega, centre):
    """``[ω, v]`` at the TCP for a rotation ``omega`` about a line through ``centre``."""
    p = kin.fk(q)[:3, 3]
    return np.concatenate([omega, np.cross(omega, p - centre)])


def test_ik_alone_near_a_wrist_singularity_has_no_joint_flip(kin, params):
    """Commanded past q5 = 0: damping engages, joint speeds stay bounded and smooth."""
    q, omega, centre = _wrist_rotation(kin)
    qds, damped, q5 = [], 0, []
    for _ in range(int(5.0 / DT)):
        _, jac = kin.fk_jacobian(q)
        qd, info = ik_step(jac, _twist(kin, q, omega, centre), q, DT, params)
        damped += info.damping > 0
        qds.append(qd)
        q = q + qd * DT
        q5.append(q[4])
    qds = np.array(qds)
    assert min(np.abs(q5)) < 0.05  # it went through the singular region
    assert damped > 0
    assert np.abs(qds).max() <= np.pi + 1e-9
    assert np.abs(np.diff(qds, axis=0)).max() < 0.5  # rad/s per 2 ms step: no flip


def test_governed_motion_toward_a_wrist_singularity_slows_and_stops(kin, governor=Governor):
    """Through the kinematic backend and the governor: slows from cond 17, stops by 30,
    no joint flip."""
    backend = KinematicBackend()
    backend.open()
    state = backend.home(TaskSetup())
    gov = governor(SafetyConfig(), backend.limits(), backend.jacobian)
    _, omega, centre = _wrist_rotation(kin)
    seen, speeds, qs = set(), [], [state.q]
    for _ in range(int(5.0 / DT)):
        out, status = gov.govern(_twist(kin, state.q, omega, centre), state, DT)
        seen |= status.active
        backend.send(Command(out, 0.0))
        backend.step(DT)
        state = backend.state()
        speeds.append(np.linalg.norm(out))
        qs.append(state.q)
    qs = np.array(qs)
    assert Status.DECEL_SINGULARITY in seen  # it slowed from cond 17 ...
    assert speeds[-1] < 5e-3  # ... and (all but) stopped ...
    assert np.linalg.cond(state.jacobian) <= 30.5  # ... at the halt threshold, not beyond
    assert abs(qs[-1, 4]) > 0.1  # short of the singularity
    assert np.abs(np.diff(qs, axis=0)).max() <= np.pi * DT + 1e-12
    assert np.abs(qs[-1, [3, 5]] - qs[0, [3, 5]]).max() < 0.5


def test_undamped_dls_on_a_singular_jacobian_is_the_pseudo_inverse():
    rng = np.random.default_rng(3)
    jac = rng.normal(size=(6, 6))
    jac[:, 5] = jac[:, 4]  # rank 5
    tw, x = rng.normal(size=6), rng.normal(size=6)
    qd, lam, gram = _dls(jac, tw, x, 0.04, 0.0)
    pinv = np.linalg.pinv(jac, rcond=1e-12)
    np.testing.assert_allclose(qd, pinv @ tw + (np.eye(6) - pinv @ jac) @ x, atol=1e-9)
    info = IKInfo(gram, lam, 1.0)
    assert lam == 0.0 and info.sigma_min < 1e-6 and info.cond > 1e6
