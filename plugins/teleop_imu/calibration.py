"""Stand–stoop calibration (DESIGN.md §8): body frame ``Bf`` and sensor mounting offsets.

Pure NumPy, no I/O (``store.py`` reads and writes calibration files). Sensors in the
order of ``frames.SENSORS`` (pelvis, upper arm, forearm); orientations ``q_G_Si``
``[w, x, y, z]`` in the inertial frame ``G`` (z up), gyros in sensor frames (rad/s).

1. Standing still (arms hanging, facing forward): each sensor's mean orientation
   ``R_G_Si,stand``. Checks: no sensor turns more than ``still_deg`` from its mean and
   the mean gyro magnitude stays under ``still_rad_s`` ("moved while standing"); each
   sensor's measured up axis ``R_G_Si,stand^T e_z`` lies within ``mount_tol_deg`` of its
   nominal up axis ("upside down", "swapped with ...", "mis-mounted").
2. Stooping forward at the hips: the pelvis rotation ``R_rel = R_G_P,stoop R_G_P,stand^T``
   (in ``G``) turns about the mediolateral axis. Its rotation vector ``k a`` (a > 0)
   gives ``y = normalize(k − (k·e_z) e_z)`` (left); ``z = e_z`` (up, gravity);
   ``x = y × z`` (heading). Checks: ``a ≥ min_stoop_deg`` ("too shallow"), the axis
   within ``max_axis_tilt_deg`` of horizontal ("not a forward bend"), the heading within
   ``heading_tol_deg`` of the pelvis sensor's nominal forward axis ("bent backward or
   sideways").
3. ``R_G_Bf = [x y z]`` and ``R_Si_Ci = R_G_Si,stand^T R_G_Bf`` (in the home pose every
   segment frame equals ``Bf``); each gyro's mean reading while standing still is its
   bias, subtracted from then on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from console import CalibrationError, log_so3, matrix_from_quat, rotation_angle

SENSOR_LABELS = ("pelvis", "upper-arm", "forearm")


@dataclass(frozen=True)
class Calibration:
    """A stand–stoop calibration.

    Attributes:
        r_g_bf: body frame in ``G`` (3, 3), upright (z = up), x = heading at stand.
        mount: mounting offsets ``R_Si_Ci`` (3, 3, 3) for pelvis, upper arm, forearm.
        stoop_deg: pelvis rotation of the stoop (deg).
        still_deg: largest orientation spread of any sensor while standing (deg).
        axis_tilt_deg: stoop axis elevation from horizontal (deg).
        created: when it was made (ISO 8601 UTC, set by the caller; "" in tests).
        gyro_bias: each gyro's mean reading while standing still (3, 3) rad/s, in its
            sensor frame; subtracted from every reading afterwards.
    """

    r_g_bf: np.ndarray
    mount: np.ndarray
    stoop_deg: float
    still_deg: float
    axis_tilt_deg: float
    created: str = ""
    meta: dict = field(default_factory=dict)
    gyro_bias: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))

    def to_dict(self) -> dict:
        """JSON-ready form."""
        return {"r_g_bf": self.r_g_bf.tolist(), "mount": self.mount.tolist(),
                "stoop_deg": self.stoop_deg, "still_deg": self.still_deg,
                "axis_tilt_deg": self.axis_tilt_deg, "created": self.created,
                "meta": dict(self.meta), "gyro_bias": self.gyro_bias.tolist()}

    @staticmethod
    def from_dict(data: dict, where: str = "calibration") -> Calibration:
        """Parse and check a stored calibration; errors name ``where`` and the field."""
        try:
            r = np.asarray(data["r_g_bf"], dtype=float)
            m = np.asarray(data["mount"], dtype=float)
            bias = np.asarray(data.get("gyro_bias", np.zeros((3, 3))), dtype=float)
            cal = Calibration(r, m, float(data["stoop_deg"]), float(data["still_deg"]),
                              float(data.get("axis_tilt_deg", 0.0)), str(data.get("created", "")),
                              dict(data.get("meta", {})), bias)
        except KeyError as exc:
            raise CalibrationError(f"{where}: missing field {exc.args[0]!r}") from None
        except (TypeError, ValueError) as exc:
            raise CalibrationError(f"{where}: malformed value ({exc})") from None
        if r.shape != (3, 3) or m.shape != (3, 3, 3):
            raise CalibrationError(f"{where}: r_g_bf must be 3x3 and mount 3x3x3, got "
                                   f"{r.shape} and {m.shape}")
        if bias.shape != (3, 3) or not np.all(np.isfinite(bias)):
            raise CalibrationError(f"{where}: gyro_bias must be a finite 3x3 array")
        for name, mat in (("r_g_bf", r), *((f"mount[{i}]", m[i]) for i in range(3))):
            if not np.all(np.isfinite(mat)) or np.abs(mat @ mat.T - np.eye(3)).max() > 1e-6 \
                    or np.linalg.det(mat) < 0:
                raise CalibrationError(f"{where}: {name} is not a rotation matrix")
        return cal


def _mean_rotation(rs: np.ndarray) -> np.ndarray:
    """Chordal L2 mean of rotations (N, 3, 3): the SVD projection of their sum."""
    u, _, vt = np.linalg.svd(rs.sum(axis=0))
    d = np.sign(np.linalg.det(u @ vt))
    return u @ np.diag([1.0, 1.0, d]) @ vt


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    c = float(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)))
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def _check_quats(q: np.ndarray, what: str) -> None:
    if q.ndim != 3 or q.shape[1:] != (3, 4) or len(q) == 0:
        raise CalibrationError(f"{what}: expected (N, 3, 4) quaternions, got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise CalibrationError(f"{what}: non-finite quaternion values")
    bad = np.abs(np.linalg.norm(q, axis=-1) - 1.0) > 1e-3
    if bad.any():
        k, i = np.argwhere(bad)[0]
        raise CalibrationError(f"{what}: {SENSOR_LABELS[i]} quaternion #{k} is not unit norm "
                               f"(|q| = {np.linalg.norm(q[k, i]):.4f})")


def calibrate(stand_quat: np.ndarray, stand_gyro: np.ndarray, stoop_quat: np.ndarray,
              nominal_up: np.ndarray, *, nominal_forward: np.ndarray | None = None,
              still_deg: float = 3.0, still_rad_s: float = 0.1, mount_tol_deg: float = 50.0,
              min_stoop_deg: float = 20.0, max_axis_tilt_deg: float = 25.0,
              heading_tol_deg: float = 60.0) -> Calibration:
    """Body frame and mounting offsets from a stand and a stoop recording.

    Args:
        stand_quat: (N, 3, 4) orientations while standing still.
        stand_gyro: (N, 3, 3) gyros while standing still (rad/s).
        stoop_quat: (M, 3, 4) orientations through the stoop (its deepest sample is used).
        nominal_up: (3, 3) each sensor's expected up axis in its own frame.
        nominal_forward: (3,) the pelvis sensor's expected forward axis in its frame
            (None = skip the heading check).

    Raises:
        CalibrationError: with what went wrong and what to do.
    """
    stand_quat = np.asarray(stand_quat, dtype=float)
    stoop_quat = np.asarray(stoop_quat, dtype=float)
    stand_gyro = np.asarray(stand_gyro, dtype=float)
    _check_quats(stand_quat, "stand")
    _check_quats(stoop_quat, "stoop")
    if stand_gyro.shape != stand_quat.shape[:1] + (3, 3) or not np.all(np.isfinite(stand_gyro)):
        raise CalibrationError(f"stand: expected finite (N, 3, 3) gyros, got {stand_gyro.shape}")
    r_stand = matrix_from_quat(stand_quat)
    means = np.array([_mean_rotation(r_stand[:, i]) for i in range(3)])
    spread = 0.0
    for i in range(3):
        rel = np.einsum("ji,njk->nik", means[i], r_stand[:, i])
        ang = np.degrees(rotation_angle(rel))
        worst = float(ang.max())
        spread = max(spread, worst)
        if worst > still_deg:
            raise CalibrationError(
                f"moved while standing: the {SENSOR_LABELS[i]} sensor turned {worst:.1f}° "
                f"(limit {still_deg:g}°); stand still with the arms hanging and retry")
    rate = float(np.linalg.norm(stand_gyro, axis=-1).mean(axis=0).max())
    if rate > still_rad_s:
        raise CalibrationError(f"moved while standing: mean gyro rate {rate:.3f} rad/s "
                               f"(limit {still_rad_s:g} rad/s); stand still and retry")
    # mounting: measured up axes against the nominal ones
    up = means[:, 2, :]  # R^T e_z = the third row
    nominal_up = np.asarray(nominal_up, dtype=float)
    off = [[_angle_deg(up[i], nominal_up[j]) for j in range(3)] for i in range(3)]
    for i in range(3):
        if off[i][i] <= mount_tol_deg:
            continue
        for j in range(3):
            if j != i and off[i][j] <= mount_tol_deg and off[j][i] <= mount_tol_deg:
                raise CalibrationError(
                    f"sensors swapped: the {SENSOR_LABELS[i]} and {SENSOR_LABELS[j]} sensors "
                    f"read each other's mounting; swap them (or their channels) and retry")
        if off[i][i] >= 180.0 - mount_tol_deg:
            raise CalibrationError(
                f"the {SENSOR_LABELS[i]} sensor is upside down: its up axis is "
                f"{off[i][i]:.0f}° from the expected; remount it and retry")
        raise CalibrationError(
            f"the {SENSOR_LABELS[i]} sensor is mis-mounted: its up axis is {off[i][i]:.0f}° "
            f"from the expected (limit {mount_tol_deg:g}°); check the strap and retry")
    # stoop: pelvis rotation axis
    r_pelvis = matrix_from_quat(stoop_quat[:, 0])
    rel = r_pelvis @ means[0].T
    angles = rotation_angle(rel)
    k = int(np.argmax(angles))
    stoop = math.degrees(float(angles[k]))
    if stoop < min_stoop_deg:
        raise CalibrationError(f"stoop too shallow: the pelvis turned {stoop:.1f}° (need ≥ "
                               f"{min_stoop_deg:g}°); bend forward further at the hips and retry")
    axis = log_so3(rel[k])
    axis /= np.linalg.norm(axis)
    tilt = math.degrees(math.asin(min(1.0, abs(float(axis[2])))))
    if tilt > max_axis_tilt_deg:
        raise CalibrationError(f"the stoop was not a forward bend: its axis is {tilt:.0f}° from "
                               f"horizontal (limit {max_axis_tilt_deg:g}°); bend straight "
                               "forward without twisting and retry")
    y = np.array([axis[0], axis[1], 0.0])
    y /= np.linalg.norm(y)
    z = np.array([0.0, 0.0, 1.0])
    x = np.cross(y, z)
    r_g_bf = np.column_stack([x, y, z])
    if nominal_forward is not None:
        fwd = means[0] @ np.asarray(nominal_forward, dtype=float)
        fwd[2] = 0.0
        if np.linalg.norm(fwd) > 1e-6:
            dev = _angle_deg(fwd, x)
            if dev > heading_tol_deg:
                raise CalibrationError(
                    f"the stoop direction is {dev:.0f}° from where the pelvis sensor faces "
                    f"(limit {heading_tol_deg:g}°): bend forward, not backward or sideways")
    mount = np.einsum("nji,jk->nik", means, r_g_bf)
    return Calibration(r_g_bf, mount, stoop, spread, tilt, gyro_bias=stand_gyro.mean(axis=0))
