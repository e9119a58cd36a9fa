"""The ``cwr`` mapper: IMU readings -> rescaled spatial twist -> EEF twist at the TCP in B.

Input: samples of kind ``"imu"`` (see ``teleop_imu.sources``) with values

- ``quat`` (3, 4): ``q_G_Si`` ``[w, x, y, z]`` of pelvis, upper arm, forearm in ``G`` (z up);
- ``gyro`` (3, 3): angular rate of each sensor in its own frame (rad/s);
- ``calib`` (1,), optional: 1 while the operator stands still for calibration, 2 while
  stooping, 0 otherwise (a source with a calibration prelude sends it);
- ``truth`` (3,), optional (simulated operators): the true hand position in ``G`` (m).

Chain per tick (DESIGN.md §8): floating frame and segment rates (``frames.imu_twist``),
``V_s = [ω_fa, (ω_arm − ω_fa) × p_e]`` (singularity-free, equal to ``J_s θ̇``), then the
component-wise rescaling of eq. 15, ``V' = diag(ε_a I3, ε_l I3) V_s``, and one unit
conversion ``g`` (option ``gain``, default ``SKELETON_UNIT_M``): the unit skeleton's length
unit in robot metres, applied to both parts so it changes no ratio. Pairs are written
**ε_l : ε_a**, linear first, as the paper's tables print them (``5:4`` is ε_l = 5, ε_a = 4).

``twist_frame``:
- ``"eq15"`` (default, eq. 15 as written): ``V'`` is the robot's commanded spatial twist,
  B taking the place of ``FBf`` with the TCP where the model hand is, so the TCP moves as
  the rescaled twist moves the hand point ``q``: ``v = g (ε_l v_s + ε_a ω_s × q)``, turning
  at ``g ε_a ω_s``. ε_a changes translation through the twist's moment about the paper's
  lever ``q`` (the skeleton's shoulder-to-hand), as Table 5 shows.
- ``"spatial"``: departs from eq. 15 in the lever: ``V'`` is a twist about B's origin, so
  the TCP at ``p`` gets ``v' + ω' × p``, the robot's base-to-TCP lever, not the hand's.
- ``"hand_point"``: departs from eq. 15 in not rescaling the moment: the TCP moves at
  ``g ε_l q̇`` (``q̇ = v_s + ω_s × q``, eq. 14), so ε_a never changes translation.

Modes: COARSE uses ``(eps_l, eps_a)``, FINE and SINGLE_AXIS ``(fine_eps_l, fine_eps_a)``;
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
SCALE_NAMES = ("eps_l", "eps_a", "fine_eps_l", "fine_eps_a")
TWIST_FRAMES = ("eq15", "spatial", "hand_point")
"""Values of the ``twist_frame`` option, the default first."""
SKELETON_UNIT_M = 0.06
"""Metres of robot motion per unit of the unit skeleton (m): not in the paper, whose
skeleton has no metric unit. One unit is one of the operator's segments (≈0.3 m: upper arm
0.186 H, forearm 0.146 H, Winter 2009, H ≈ 1.75 m); 0.3 m / 5 makes a scale of 5 move the
TCP as far as the hand moves, the paper's Table 4 normalisation (size ratio 0.99 at 5:5).
With 1 m per unit a 0.16 m hand circle at 5:5 would be a 2.7 m TCP circle, beyond the
UR5e's 0.85 m reach (docs/decisions.md)."""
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
"""``eps_l`` / ``eps_a`` keys step by 1 within [1, 10] (the paper's ratios are integers)."""


class CwrMapper(Mapper):
    """Component-wise rescaling of the hand's spatial twist (IMU-CWR)."""

    name = "cwr"
    description = "IMU-CWR: floating-frame twist of a unit skeleton, rescaled ε_l:ε_a (eq. 15)"
    scale_specs = (
        ScaleSpec("eps_l", "ε_l", "linear", key_down="left_curly_bracket",
                  key_up="right_curly_bracket", ratio_with="eps_a", per_mode=True, **EPS_KEYS),
        ScaleSpec("eps_a", "ε_a", "angular", key_down="left_square_bracket",
                  key_up="right_square_bracket", per_mode=True, **EPS_KEYS),
    )
    options = (
        Option("eps_l", "float", 5.0, "linear scale ε_l, COARSE preset (1)", min=0.0, max=20.0),
        Option("eps_a", "float", 4.0, "angular scale ε_a, COARSE preset (1)", min=0.0,
               max=20.0),
        Option("fine_eps_l", "float", 1.0, "linear scale ε_l, FINE preset (1)", min=0.0,
               max=20.0),
        Option("fine_eps_a", "float", 2.0, "angular scale ε_a, FINE preset (1)", min=0.0,
               max=20.0),
        Option("twist_frame", "str", TWIST_FRAMES[0], "how V' drives the TCP",
               choices=TWIST_FRAMES),
        Option("gain", "float", SKELETON_UNIT_M, "robot metres per skeleton unit (m)",
               min=1e-4, max=10.0),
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
        self._psi: float | None = None  # the floating frame's heading in G (rad)
        self._last_bad = False

    # ------------------------------------------------------------------ scales

    def scales(self) -> dict[str, float]:
        """The active pair, ε_l then ε_a: the FINE preset in FINE / SINGLE_AXIS."""
        if self._mode in (Mode.FINE, Mode.SINGLE_AXIS):
            return {"eps_l": self.opts["fine_eps_l"], "eps_a": self.opts["fine_eps_a"]}
        return {"eps_l": self.opts["eps_l"], "eps_a": self.opts["eps_a"]}

    def set_scale(self, name: str, value: float) -> None:
        if name not in SCALE_NAMES:
            raise ValueError(f"cwr has no scale {name!r}; scales: {', '.join(SCALE_NAMES)}")
        if not np.isfinite(value) or not 0.0 <= value <= 20.0:
            raise ValueError(f"{name} = {value} is outside [0, 20]")
        self.opts[name] = float(value)

    def scale_label(self) -> str:
        """The trial's ratio as the paper writes it, ``ε_l:ε_a`` (COARSE preset)."""
        return f"{self.opts['eps_l']:g}:{self.opts['eps_a']:g}"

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
                        if self.opts["twist_frame"] != "spatial":
                            self._psi, _, r_f, _ = frames.segment_states(
                                quat, gyro, self.calibration.mount)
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
        elif self.opts["twist_frame"] == "hand_point":
            v = el * skeleton.point_velocity(v_s, self._last_hand)
        else:
            v = el * v_s[3:] + np.cross(w, self._last_hand)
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

    def frames(self) -> dict[str, tuple[str, np.ndarray]]:
        """The floating body frame ``FB_f`` (``imu_FBf``) in the IMUs' world ``G``
        (``imu_G``, its own tree: the pelvis at its origin, turned by the heading ψ) and the
        model hand point (``imu_hand``) in ``FB_f`` (skeleton units × ``gain``: m), once a
        calibrated reading was mapped (a ``twist_frame`` other than ``"spatial"``)."""
        if self._psi is None:
            return {}
        t_gf, t_fh = np.eye(4), np.eye(4)
        t_gf[:3, :3] = frames.yaw_rotation(self._psi)
        t_fh[:3, 3] = self.opts["gain"] * self._last_hand
        return {"imu_FBf": ("imu_G", t_gf), "imu_hand": ("imu_FBf", t_fh)}

    def _hold(self) -> Command:
        out = Command(np.zeros(6), None, self._reanchor)
        self._reanchor = False
        return out
