"""The ``incremental`` mapper: right-palm motion in ``L`` -> TCP twist in ``B`` (eq. 3–7).

Position mapping (COARSE, FINE), from the anchors ``r_0`` (TCP, ``B``) and ``P_0`` (palm,
``L``) taken at every re-engage::

    r_t = r_0 + s · R_BL · (P_t − P_0)                 (eq. 3–4)

with ``s = s_coarse`` (1.0) in COARSE and ``s_fine`` (0.05) in FINE. Single axis (eq. 5–7),
per tracking frame: only the dominant component of the palm step ``ΔP = P_t − P_{t−1}``
passes, integrated incrementally ``r_t = r_{t−1} + s_fine · R_BL · dom(ΔP)``. Rotation:
the palm's rotation since the anchor, ``ΔQ = Q_t Q_0ᵀ`` (``L``), turns the tool,
``R_t = (R_BL ΔQ R_BLᵀ)^{k_rot} R_0``, its position held at ``r_0``. In every mode the
target becomes a twist by a bounded P-law, ``v = sat(k_p (r_t − r), v_max)`` and
``ω = sat(k_ω log(R_t Rᵀ), ω_max)`` (the tool orientation is held at its anchor outside
ROTATION). STANDBY and CLUTCH hold still; origins are renewed on every mode change,
when the right hand reappears and on ``reset`` (engine: home, recover, reacquire), so a
command never jumps. Gripper closure is left to the mode FSM (GRIPPER_OPEN / CLOSE).

Reproduction (REPRODUCTION mode): the TCP path and gripper closure demonstrated since
the last engage (START) are learned by a GMM over ``(t, x, y, z, g)`` (fitted a few EM
iterations per tick, the robot held meanwhile), the TCP returns to the demonstration's
start, then replays ``GMR(t)`` with velocity feed-forward, autonomously, under the same
governor. STOP (-> STANDBY) ends it.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from console import (
    Command,
    Mapper,
    Mode,
    ModeEvent,
    Option,
    RobotState,
    Sample,
    ScaleSpec,
    exp_so3,
    log_so3,
    matrix_from_quat,
)
from teleop_leap import reproduction

R_BL_PAPER = [0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]
TRANSLATE = frozenset({Mode.COARSE, Mode.FINE, Mode.SINGLE_AXIS})
DEMO = frozenset({Mode.COARSE, Mode.FINE, Mode.SINGLE_AXIS, Mode.ROTATION, Mode.CLUTCH})


def _sat(x: np.ndarray, limit: float) -> np.ndarray:
    n = float(np.linalg.norm(x))
    return x * (limit / n) if n > limit else x


def _rot_error(R_target: np.ndarray, R: np.ndarray, mode: Mode) -> np.ndarray:
    """Orientation error in ``B`` (rad): ``log(R_t Rᵀ)`` in ROTATION; elsewhere (holding
    the anchor, errors of a few mrad) its first-order form ``vee(E − Eᵀ)/2``."""
    E = R_target @ R.T
    if mode is Mode.ROTATION:
        return log_so3(E)
    return 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])


def dominant(d: np.ndarray) -> np.ndarray:
    """Keep only the largest-magnitude component of ``d`` (eq. 5–7)."""
    out = np.zeros_like(d)
    k = int(np.argmax(np.abs(d)))
    out[k] = d[k]
    return out


S_LADDER = (0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0)
"""Values the ``s`` keys step through (1-2-5; the paper's coarse 1.0 and fine 0.05 on it)."""


class IncrementalMapper(Mapper):
    """Incremental position mapping of the right palm with clutch, single axis, rotation."""

    name = "incremental"
    description = "Leap right-hand incremental position mapping (r = r0 + s R_BL (P − P0))"
    scale_specs = (
        ScaleSpec("s", "s", "position", ladder=S_LADDER, min=S_LADDER[0], max=S_LADDER[-1],
                  key_down="minus", key_up="equals_sign", per_mode=True),
    )
    options = (
        Option("source", "str", "", "role of the hands source (empty = the first 'hands' "
               "sample)"),
        Option("s_coarse", "float", 1.0, "scale factor s in COARSE (1)", min=0.0, max=20.0),
        Option("s_fine", "float", 0.05, "scale factor s in FINE and SINGLE_AXIS (1)", min=0.0,
               max=20.0),
        Option("r_bl", "floats", R_BL_PAPER, "R_BL row-major (9 numbers): Leap frame L to "
               "robot base B", length=9, min=-1.0, max=1.0),
        Option("gain", "float", 12.0, "P gain from target error to TCP velocity (1/s)",
               min=0.1, max=200.0),
        Option("max_speed", "float", 0.25, "TCP speed the mapper asks at most (m/s)",
               min=0.0, max=2.0),
        Option("rot_gain", "float", 8.0, "P gain on the orientation error (1/s)", min=0.0,
               max=200.0),
        Option("rot_scale", "float", 1.0, "palm rotation -> tool rotation factor (1)",
               min=0.0, max=5.0),
        Option("max_angular_speed", "float", 1.0, "angular speed the mapper asks at most "
               "(rad/s)", min=0.0, max=6.0),
        Option("repro_components", "int", 0, "GMM components of the reproduction (0 = one "
               "per second of demonstration, 8..40)", min=0, max=60),
        Option("repro_iters_per_tick", "int", 1, "EM iterations per tick while learning",
               min=1, max=100),
        Option("repro_rate_hz", "float", 25.0, "demonstration sampling rate (Hz)",
               min=1.0, max=500.0),
        Option("repro_return_speed", "float", 0.08, "speed back to the demonstration start "
               "(m/s)", min=0.001, max=1.0),
    )

    def __init__(self, options=None, context=None) -> None:
        super().__init__(options, context)
        R = np.asarray(self.opts["r_bl"], dtype=float).reshape(3, 3)
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise ValueError(f"incremental.r_bl {self.opts['r_bl']} is not a rotation matrix")
        self.R_BL = R
        self.steps: list[tuple[str, float]] = []
        """(mode, |Δr_t| in m) per tracking frame in FINE / SINGLE_AXIS (the step sizes)."""
        self._init_state()

    def _init_state(self) -> None:
        self._need_anchor = True
        self._mode: Mode | None = None
        self._r0 = np.zeros(3)
        self._R0 = np.eye(3)
        self._P0 = np.zeros(3)
        self._Q0 = np.eye(3)
        self._target = np.zeros(3)
        self._R_target = np.eye(3)
        self._prev_P = np.zeros(3)
        self._last_stamp: int | None = None
        self._last_sample: Sample | None = None
        self._parsed: tuple[np.ndarray, np.ndarray] | None = None
        self._s = float(self.opts["s_coarse"])
        self._gripper = 0.0
        self._demo: list[np.ndarray] = []
        self._demo_t0: float | None = None
        self._demo_next = 0.0
        self._t = 0.0
        self._repro: dict | None = None

    # ------------------------------------------------------------------ API
    def reset(self, state: RobotState) -> None:
        """Re-anchor at the current TCP pose on the next sample."""
        self._need_anchor = True
        self._target = np.asarray(state.position, float).copy()
        self._R_target = np.asarray(state.eef, float)[:3, :3].copy()

    def scales(self) -> dict[str, float]:
        return {"s": self._s}

    def set_scale(self, name: str, value: float) -> None:
        if name not in ("s", "s_coarse", "s_fine"):
            raise ValueError(f"incremental has no scale {name!r}; scales: s, s_coarse, s_fine")
        if not np.isfinite(value) or not 0.0 < value <= 20.0:
            raise ValueError(f"scale {name} = {value} is outside (0, 20]")
        if name == "s":
            name = "s_fine" if self._mode in (Mode.FINE, Mode.SINGLE_AXIS) else "s_coarse"
        self.opts[name] = float(value)
        self._s = self._scale_for(self._mode)
        self._need_anchor = True

    def scale_label(self) -> str:
        return f"{self.opts['s_coarse']:g}/{self.opts['s_fine']:g}"

    def _scale_for(self, mode: Mode | None) -> float:
        if mode in (Mode.FINE, Mode.SINGLE_AXIS):
            return float(self.opts["s_fine"])
        return float(self.opts["s_coarse"])

    # ------------------------------------------------------------------ the tick
    def _hands(self, samples: Mapping[str, Sample]) -> Sample | None:
        role = self.opts["source"]
        if role:
            return samples.get(role)
        return next((s for s in samples.values() if s.kind == "hands"), None)

    def map(self, samples: Mapping[str, Sample], mode: Mode, state: RobotState,
            dt: float) -> Command:
        self._t += dt
        sample = self._hands(samples)
        new = sample is not None and sample is not self._last_sample
        if new and sample is not None:
            self._last_sample = sample
            if mode is not Mode.STANDBY and mode is not Mode.REPRODUCTION:
                for ev in sample.events:
                    if ev is ModeEvent.GRIPPER_CLOSE:
                        self._gripper = 1.0
                    elif ev is ModeEvent.GRIPPER_OPEN:
                        self._gripper = 0.0
        if mode is not self._mode:
            self._on_mode_change(mode, state)
        self._record_demo(mode, state)
        if mode is Mode.REPRODUCTION:
            return self._reproduce(state, dt)
        if mode not in TRANSLATE and mode is not Mode.ROTATION:
            self._need_anchor = True
            return Command.hold()
        if new or self._parsed is None:
            palm, quat = self._palm(sample)
            self._parsed = None if palm is None else (palm, matrix_from_quat(quat))
        if self._parsed is None:
            self._need_anchor = True  # hand lost: hold, re-anchor when it is back
            return Command.hold()
        palm, Q = self._parsed
        pos = np.asarray(state.position, float)
        rot = np.asarray(state.eef, float)[:3, :3]
        if self._need_anchor:
            self._r0, self._R0 = pos.copy(), rot.copy()
            self._P0, self._Q0, self._prev_P = palm.copy(), Q.copy(), palm.copy()
            self._target, self._R_target = pos.copy(), rot.copy()
            self._last_stamp = sample.t_ns if sample is not None else None
            self._need_anchor = False
            return Command(np.zeros(6), None, reanchor=True)
        fresh = sample is not None and sample.t_ns != self._last_stamp
        if fresh and sample is not None:
            self._last_stamp = sample.t_ns
            before = self._target.copy()
            if mode is Mode.SINGLE_AXIS:
                self._target = self._target + self._s * self.R_BL @ dominant(palm - self._prev_P)
            elif mode in (Mode.COARSE, Mode.FINE):
                self._target = self._r0 + self._s * self.R_BL @ (palm - self._P0)
            else:  # ROTATION
                dQ = self.R_BL @ (Q @ self._Q0.T) @ self.R_BL.T
                self._R_target = exp_so3(self.opts["rot_scale"] * log_so3(dQ)) @ self._R0
            self._prev_P = palm.copy()
            if mode in (Mode.FINE, Mode.SINGLE_AXIS):
                self.steps.append((mode.value, float(np.linalg.norm(self._target - before))))
        v = _sat(self.opts["gain"] * (self._target - pos), self.opts["max_speed"])
        w = _sat(self.opts["rot_gain"] * _rot_error(self._R_target, rot, mode),
                 self.opts["max_angular_speed"])
        return Command(np.concatenate([w, v]), None)

    def frames(self) -> dict[str, tuple[str, np.ndarray]]:
        """The Leap frame ``L`` (``leap``) in ``B`` (turned by ``R_BL``, placed so the
        anchor palm ``P_0`` sits at the TCP anchor ``r_0``) and the right palm
        (``leap_hand``) in ``L`` (m), once a palm was seen."""
        if self._parsed is None:
            return {}
        palm, Q = self._parsed
        t_bl, t_lh = np.eye(4), np.eye(4)
        t_bl[:3, :3] = self.R_BL
        t_bl[:3, 3] = self._r0 - self.R_BL @ self._P0
        t_lh[:3, :3], t_lh[:3, 3] = Q, palm
        return {"leap": ("base", t_bl), "leap_hand": ("leap", t_lh)}

    def _palm(self, sample: Sample | None) -> tuple[np.ndarray | None, np.ndarray | None]:
        if sample is None or not sample.valid:
            return None, None
        vals = sample.values
        present = vals.get("right_present")
        if present is None or float(np.asarray(present).reshape(-1)[0]) < 0.5:
            return None, None
        palm = np.asarray(vals.get("right_palm", np.full(3, np.nan)), dtype=float)
        quat = np.asarray(vals.get("right_quat", np.full(4, np.nan)), dtype=float)
        if palm.shape != (3,) or quat.shape != (4,) or not (
                np.all(np.isfinite(palm)) and np.all(np.isfinite(quat))):
            return None, None
        if abs(float(np.linalg.norm(quat)) - 1.0) > 1e-3:
            return None, None
        return palm, quat

    def _on_mode_change(self, mode: Mode, state: RobotState) -> None:
        old = self._mode
        self._mode = mode
        self._s = self._scale_for(mode)
        self._need_anchor = True
        if old is Mode.STANDBY or old is None:
            if mode in DEMO:  # a new engagement starts a new demonstration
                self._demo = []
                self._demo_t0 = None
        if mode is Mode.REPRODUCTION:
            self._start_reproduction(state)
        elif old is Mode.REPRODUCTION:
            self._repro = None

    # ------------------------------------------------------------------ reproduction
    def _record_demo(self, mode: Mode, state: RobotState) -> None:
        if mode not in DEMO:
            return
        if self._demo_t0 is None:
            self._demo_t0 = self._t
            self._demo_next = self._t
        if self._t + 1e-12 < self._demo_next:
            return
        self._demo_next += 1.0 / self.opts["repro_rate_hz"]
        p = np.asarray(state.position, float)
        if np.all(np.isfinite(p)):
            self._demo.append(np.array([self._t - self._demo_t0, *p, self._gripper]))

    def replayed(self) -> np.ndarray:
        """``(n, 4)`` the replay so far ``(t, x, y, z)``: TCP position at replay time t."""
        if not self._repro or "path" not in self._repro:
            return np.zeros((0, 4))
        return np.array(self._repro["path"])

    def demonstration(self) -> np.ndarray:
        """``(n, 5)`` the recorded demonstration ``(t, x, y, z, g)`` (s, m, 0..1)."""
        return np.array(self._demo).reshape(-1, 5)

    def _start_reproduction(self, state: RobotState) -> None:
        demo = self.demonstration()
        K = int(self.opts["repro_components"])
        if K == 0:
            span = float(demo[-1, 0]) if len(demo) else 0.0
            K = int(np.clip(round(span), 8, 40))
        if len(demo) < 2 * K + 2 or float(np.ptp(demo[:, 0])) <= 0:
            self._repro = {"phase": "none"}
            return
        self._repro = {"phase": "learn", "demo": demo,
                       "fitter": reproduction.EMFitter(demo, K), "model": None,
                       "T": float(demo[-1, 0]), "t": 0.0, "grip": float(demo[0, 4])}

    def _reproduce(self, state: RobotState, dt: float) -> Command:
        r = self._repro
        if r is None or r["phase"] == "none":
            return Command.hold()
        pos = np.asarray(state.position, float)
        if r["phase"] == "learn":
            if r["fitter"].step(int(self.opts["repro_iters_per_tick"])):
                r["model"] = r["fitter"].model()
                r["start"] = r["model"].regress(0.0)[0]
                r["R"] = np.asarray(state.eef, float)[:3, :3].copy()
                r["phase"] = "return"
            return Command.hold()
        model: reproduction.GMM = r["model"]
        rot = np.asarray(state.eef, float)[:3, :3]
        w = _sat(self.opts["rot_gain"] * log_so3(r["R"] @ rot.T), self.opts["max_angular_speed"])
        if r["phase"] == "return":
            err = r["start"][:3] - pos
            if float(np.linalg.norm(err)) < 0.001:
                r["phase"] = "replay"
                r["t"] = 0.0
            v = _sat(self.opts["gain"] * err, self.opts["repro_return_speed"])
            return Command(np.concatenate([w, v]), float(r["start"][3] > 0.5))
        r["t"] = min(r["t"] + dt, r["T"])
        t = r["t"]
        here, ahead = model.regress(np.array([t, min(t + dt, r["T"])]))
        ff = (ahead[:3] - here[:3]) / dt if t < r["T"] else np.zeros(3)
        v = _sat(ff + self.opts["gain"] * (here[:3] - pos), self.opts["max_speed"])
        r.setdefault("path", []).append(np.array([t, *pos]))
        return Command(np.concatenate([w, v]), float(here[3] > 0.5))
