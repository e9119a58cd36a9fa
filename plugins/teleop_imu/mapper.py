"""The ``cwr`` mapper: IMU readings -> rescaled spatial twist -> EEF twist at the TCP in B.

Input: samples of kind ``"imu"`` (see ``teleop_imu.sources``) with values

- ``quat`` (3, 4): ``q_G_Si`` ``[w, x, y, z]`` of pelvis, upper arm, forearm in ``G`` (z up);
- ``gyro`` (3, 3): angular rate of each sensor in its own frame (rad/s);
- ``calib`` (1,), optional: 1 while the operator stands still for calibration, 2 while
  stooping, 0 otherwise (a source with a calibration prelude sends it);
- ``truth`` (3,), optional (simulated operators): the true hand position in ``G`` (m).

Chain per tick (DESIGN.md §8): floating frame and segment rates (``frames.imu_twist``),
``V_s = [ω_fa, (ω_arm − ω_fa) × p_e]`` (singularity-free, equal to ``J_s θ̇``), then the
component-wise rescaling with a base gain ``g``:
``V' = g · diag(eps_a I3, eps_l I3) V_s``. ``g`` (option ``gain``) turns the unit skeleton's
length unit into robot metres (m per unit) and is applied to both parts so the ratio
``eps_a:eps_l`` keeps the paper's meaning; with ``g = 0.06`` the paper's scale 5 moves
the EEF about as far as a typical hand moves.

``twist_frame`` (CHANGELOG.md, Decided):
- ``"hand_point"`` (default): the TCP moves at ``g eps_l q̇`` with ``q̇ = v_s + ω_s × q``
  the model hand point's velocity (eq. 14), and turns at ``g eps_a ω_s``: eps_l alone sets
  the TCP's linear velocity and eps_a alone its angular velocity.
- ``"spatial"``: ``V'`` is a spatial twist about B's origin (B takes the place of ``FBf``);
  the TCP at ``p`` in B gets ``[ω', v' + ω' × p]``, so eps_a also scales the TCP's
  translation (through the robot's own lever ``p``). Kept for comparison.

Modes: COARSE uses ``(eps_a, eps_l)``, FINE and SINGLE_AXIS ``(fine_eps_a, fine_eps_l)``;
SINGLE_AXIS keeps only the dominant linear component and no rotation; ROTATION keeps
only the rotation; STANDBY, CLUTCH and REPRODUCTION hold. Every mode change and
``reset`` re-anchors (``Command.reanchor``): the twist is a rate, so nothing jumps, and
the calibration's floating frame keeps following the pelvis.

Calibration (option ``calibration``): ``"auto"`` uses a stand–stoop prelude in the
stream when the source sends one, else the stored calibration of the profile
(``teleop calibrate``); ``"stream"`` / ``"stored"`` force one of them. Until calibrated
the mapper holds and ``status`` says why. A stored calibration is attached to the
session's recording (``imu-calibration.json``), and a replay uses that one.
"""

from __future__ import annotations

import json
from collections.abc import Mapping

import numpy as np

from console import (
    CalibrationError,
    Command,
    ConsoleError,
    Mapper,
    Mode,
    Option,
    RobotState,
    Sample,
    ScaleSpec,
)
from teleop_imu import body, calibration, frames, skeleton

MOVING = frozenset({Mode.COARSE, Mode.FINE, Mode.SINGLE_AXIS, Mode.ROTATION})
SCALE_NAMES = ("eps_a", "eps_l", "fine_eps_a", "fine_eps_l")
TWIST_FRAMES = ("hand_point", "spatial")
"""Values of the ``twist_frame`` option, the default first."""
CALIBRATION_ATTACHMENT = "imu-calibration.json"
"""The recording's attachment holding the stored calibration a session ran with."""


def check_imu_values(values: Mapping[str, np.ndarray]) -> str:
    """'' when ``quat`` (3, 4) unit-norm and ``gyro`` (3, 3) are usable, else the reason."""
    q = values.get("quat")
    g = values.get("gyro")
    if q is None or g is None:
        return "imu sample without quat/gyro"
    q = np.asarray(q, dtype=float)
    g = np.asarray(g, dtype=float)
    if q.shape != (3, 4) or g.shape != (3, 3):
        return f"imu sample shapes quat {q.shape}, gyro {g.shape} (want (3, 4), (3, 3))"
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(g))):
        return "non-finite imu values"
    n = np.linalg.norm(q, axis=1)
    bad = np.abs(n - 1.0) > 1e-3
    if bad.any():
        i = int(np.argmax(bad))
        return f"{frames.SENSORS[i]} quaternion not unit norm (|q| = {n[i]:.4f})"
    return ""


EPS_KEYS = dict(step=1.0, min=1.0, max=10.0)
"""``eps_a`` / ``eps_l`` keys step by 1 within [1, 10] (the paper's ratios are integers)."""


class CwrMapper(Mapper):
    """Component-wise rescaling of the hand's spatial twist (IMU-CWR)."""

    name = "cwr"
    description = "IMU-CWR: floating-frame spatial twist of a unit skeleton, rescaled eps_a:eps_l"
    scale_specs = (
        ScaleSpec("eps_a", "eps_a", "angular", key_down="left_square_bracket",
                  key_up="right_square_bracket", ratio_with="eps_l", per_mode=True, **EPS_KEYS),
        ScaleSpec("eps_l", "eps_l", "linear", key_down="left_curly_bracket",
                  key_up="right_curly_bracket", per_mode=True, **EPS_KEYS),
    )
    options = (
        Option("eps_a", "float", 5.0, "angular scale, COARSE preset (1)", min=0.0, max=20.0),
        Option("eps_l", "float", 4.0, "linear scale, COARSE preset (1)", min=0.0, max=20.0),
        Option("fine_eps_a", "float", 2.0, "angular scale, FINE preset (1)", min=0.0, max=20.0),
        Option("fine_eps_l", "float", 1.0, "linear scale, FINE preset (1)", min=0.0, max=20.0),
        Option("twist_frame", "str", TWIST_FRAMES[0], "how V' drives the TCP",
               choices=TWIST_FRAMES),
        Option("gain", "float", 0.06, "base gain g on V' (m per skeleton unit)", min=1e-4,
               max=10.0),
        Option("calibration", "str", "auto", "stand-stoop source",
               choices=("auto", "stream", "stored")),
    )

    def __init__(self, options=None, context=None) -> None:
        super().__init__(options, context)
        self.calibration: calibration.Calibration | None = None
        self.calibration_source = ""
        self.status = "waiting for a calibration"
        self._stored_tried = False
        self._stand_q: list[np.ndarray] = []
        self._stand_g: list[np.ndarray] = []
        self._stoop_q: list[np.ndarray] = []
        self._phase = 0
        self._mode: Mode | None = None
        self._reanchor = True
        self._last_sample: Sample | None = None
        self._last_twist: np.ndarray | None = None
        self._last_hand = np.zeros(3)
        self._last_bad = False

    # ------------------------------------------------------------------ scales

    def scales(self) -> dict[str, float]:
        """The active (eps_a, eps_l) pair: the FINE preset in FINE / SINGLE_AXIS."""
        if self._mode in (Mode.FINE, Mode.SINGLE_AXIS):
            return {"eps_a": self.opts["fine_eps_a"], "eps_l": self.opts["fine_eps_l"]}
        return {"eps_a": self.opts["eps_a"], "eps_l": self.opts["eps_l"]}

    def set_scale(self, name: str, value: float) -> None:
        if name not in SCALE_NAMES:
            raise ValueError(f"cwr has no scale {name!r}; scales: {', '.join(SCALE_NAMES)}")
        if not np.isfinite(value) or not 0.0 <= value <= 20.0:
            raise ValueError(f"{name} = {value} is outside [0, 20]")
        self.opts[name] = float(value)

    def scale_label(self) -> str:
        """The trial's ratio as the paper writes it, ``eps_a:eps_l`` (COARSE preset)."""
        return f"{self.opts['eps_a']:g}:{self.opts['eps_l']:g}"

    # ------------------------------------------------------------------ anchoring

    def reset(self, state: RobotState) -> None:
        self._reanchor = True
        self._last_sample = None
        self._load_stored_once()

    def attachments(self) -> dict[str, tuple[str, bytes]]:
        """The stored calibration the session runs with (read now: the recording opens
        before the first ``reset``); none for a calibration from the stream's prelude,
        which the recorded samples carry."""
        self._load_stored_once()
        if self.calibration is None or self.calibration_source == "stream":
            return {}
        return {CALIBRATION_ATTACHMENT: ("application/json",
                                         json.dumps(self.calibration.to_dict()).encode())}

    def _load_stored_once(self) -> None:
        if not self._stored_tried and self.opts["calibration"] in ("auto", "stored"):
            self._stored_tried = True
            self._load_stored()

    def _load_stored(self) -> None:
        """The operator's stored calibration; in a replay, the one the recording carries
        (and none when it carries none, whatever the files here hold)."""
        from teleop_imu import store

        recorded = self.context.recorded
        if recorded is not None:
            where = f"the recording's {CALIBRATION_ATTACHMENT}"
            data = recorded.get(CALIBRATION_ATTACHMENT)
            if data is None:
                if self.opts["calibration"] == "stored":
                    self.status = f"the recording carries no {CALIBRATION_ATTACHMENT}"
                return
            try:
                cal = calibration.Calibration.from_dict(json.loads(data), where=where)
            except (ValueError, ConsoleError) as exc:
                self.status = f"{where}: unreadable calibration ({exc})"
                return
            source, label = where, where
        else:
            path = store.calibration_path(self.context.user_dir, self.context.profile_name)
            if not path.exists():
                if self.opts["calibration"] == "stored":
                    self.status = f"no stored calibration at {path}; run `teleop calibrate`"
                return
            try:
                cal = store.load(path)
            except ConsoleError as exc:
                self.status = str(exc)
                return
            source, label = str(path), path.name
        if self.calibration is None:
            self.calibration = cal
            self.calibration_source = source
            self.status = f"calibrated from {label} ({store.describe_age(store.age_s(cal))})"

    def _collect(self, phase: int, quat: np.ndarray, gyro: np.ndarray) -> None:
        if phase == 1:
            if self._phase == 2:   # a new prelude starts
                self._stand_q, self._stand_g, self._stoop_q = [], [], []
            self._stand_q.append(quat)
            self._stand_g.append(gyro)
            self.status = "calibrating: standing still"
        else:
            self._stoop_q.append(quat)
            self.status = "calibrating: stoop"
        self._phase = phase

    def _finish_calibration(self) -> None:
        self._phase = 0
        try:
            if not self._stand_q or not self._stoop_q:
                raise CalibrationError("calibration prelude incomplete (need stand and stoop)")
            cal = calibration.calibrate(np.array(self._stand_q), np.array(self._stand_g),
                                        np.array(self._stoop_q), body.nominal_up_axes(),
                                        nominal_forward=body.NOMINAL_MOUNT[0][:, 0])
        except CalibrationError as exc:
            self.status = f"calibration failed: {exc}"
            self.calibration = None
        else:
            self.calibration = cal
            self.calibration_source = "stream"
            self.status = f"calibrated from the stream (stoop {cal.stoop_deg:.0f}°)"
        self._stand_q, self._stand_g, self._stoop_q = [], [], []
        self._reanchor = True

    # ------------------------------------------------------------------ the map

    def map(self, samples: Mapping[str, Sample], mode: Mode, state: RobotState,
            dt: float) -> Command:
        if mode is not self._mode:
            self._mode = mode
            self._reanchor = True
        sample = next((s for s in samples.values() if s.kind == "imu"), None)
        if sample is None or not sample.valid:
            return self._hold()
        if sample is not self._last_sample:       # a new reading (sources run at ~100 Hz)
            self._last_sample = sample
            self._last_twist = None
            self._last_bad = bool(check_imu_values(sample.values))
            if not self._last_bad:
                quat = np.asarray(sample.values["quat"], dtype=float)
                gyro = np.asarray(sample.values["gyro"], dtype=float)
                calib = sample.values.get("calib")
                phase = int(np.asarray(calib).reshape(-1)[0]) if calib is not None and np.all(
                    np.isfinite(calib)) else 0
                if phase in (1, 2) and self.opts["calibration"] != "stored":
                    self._collect(phase, quat, gyro)
                else:
                    if self._phase:
                        self._finish_calibration()
                    if self.calibration is not None:
                        gyro = gyro - self.calibration.gyro_bias
                        self._last_twist = frames.imu_twist(quat, gyro, self.calibration.mount)
                        if self.opts["twist_frame"] == "hand_point":
                            _, _, r_f, _ = frames.segment_states(quat, gyro,
                                                                 self.calibration.mount)
                            self._last_hand = frames.hand_position(r_f[1], r_f[2])
        if self._last_bad or self._last_twist is None or mode not in MOVING:
            return self._hold()
        v_s = self._last_twist
        g = self.opts["gain"]
        sc = self.scales()
        ea, el = g * sc["eps_a"], g * sc["eps_l"]
        w = ea * v_s[:3]
        if self.opts["twist_frame"] == "spatial":
            px, py, pz = np.asarray(state.position, dtype=float).tolist()
            wx, wy, wz = w.tolist()
            v = el * v_s[3:] + np.array([wy * pz - wz * py, wz * px - wx * pz, wx * py - wy * px])
        else:
            v = el * skeleton.point_velocity(v_s, self._last_hand)
        if mode is Mode.SINGLE_AXIS:
            k = int(np.argmax(np.abs(v)))
            v = np.where(np.arange(3) == k, v, 0.0)
            w = np.zeros(3)
        elif mode is Mode.ROTATION:
            v = np.zeros(3)
        twist = np.concatenate([w, v])
        if not np.all(np.isfinite(twist)):
            return self._hold()
        out = Command(twist, None, self._reanchor)
        self._reanchor = False
        return out

    def _hold(self) -> Command:
        out = Command(np.zeros(6), None, self._reanchor)
        self._reanchor = False
        return out
