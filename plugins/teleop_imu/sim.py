"""``imu-sim``: a simulated person wearing three IMUs and holding a button (DESIGN.md §11).

Samples (kind ``"imu"``, 100 Hz by default), values:

- ``quat`` (3, 4) ``q_G_Si`` ``[w, x, y, z]`` of pelvis, upper arm, forearm in ``G``;
- ``gyro`` (3, 3) each sensor's rate in its own frame (rad/s), with white noise and a
  random-walk bias;
- ``calib`` (1,) 1 standing still, 2 stooping (the stand–stoop prelude), else 0;
- ``truth`` (3,) the true hand position in ``G`` (m) — the motion-capture channel.

Button events (START, GRIPPER_CLOSE / GRIPPER_OPEN, CLUTCH) ride on the samples.

The person (seeded per session and role): real segment lengths, sensor mounting
offsets, a visual delay (≈150 ms) on what they see of the robot, tremor (8–12 Hz),
signal-dependent motor noise, postural drift, an involuntary twitch when pressing the
button, a bounded comfortable joint speed (slower for final descents), an alignment
tolerance, an imperfect internal estimate of the scale, and body turns; skill (gain,
speed, reach, noise, tremor) differs per seed. They watch the task view with that delay,
predict the EEF from part of their own motion since then (an efference copy), move
their arm through their model of the scheme (``operator.py``), clutch and re-centre
when a joint nears the edge of its comfortable range or the hand leaves their
comfortable workspace (``reach_m`` around the ready posture's hand: a task needs more
hand travel, so more clutches, at a smaller linear scale), stop pushing when the
console shows a contact force, put the object (not the TCP) over the goal, and release
it only when it looks in place (set down visibly off the goal, they lift a little and
re-align). Everything is computed from ``now_ns`` and the seeded generator: headless
runs are deterministic.

Behaviours (option ``behaviour``, ``auto`` = from the profile's task): ``pick-place``
(approach, align, descend, close, lift, carry, lower [, realign, lower], open, retreat),
``circle`` (draw ``circle_laps`` horizontal circles of ``circle_radius_m`` with the hand),
``heading`` (a cross of hand strokes at each body heading of ``headings_deg``, default 0°,
45°, 90°), ``reach`` (drive the EEF to the view's first target), ``still``.
"""

from __future__ import annotations

import collections
import math

import numpy as np

from console import (
    InputSource,
    ModeEvent,
    Option,
    RobotState,
    Sample,
    SourceHealth,
    TaskView,
)
from teleop_imu import body, operator, skeleton
from teleop_imu.lsl import IMU_BOUNDS
from teleop_imu.mapper import TWIST_FRAMES

BEHAVIOURS = ("auto", "pick-place", "circle", "heading", "reach", "still")
ANATOMY_LO = np.array([-1.6, -2.6, -1.6, -2.6, -1.6])
ANATOMY_HI = np.array([1.6, 0.9, 0.5, 0.0, 1.6])


class ImuSimSource(InputSource):
    """A seeded simulated operator for the IMU-CWR scheme."""

    name = "imu-sim"
    description = "simulated IMU-CWR operator (real-length arm, mounts, gyro noise, delay, button)"
    kind = "imu"
    bounds = IMU_BOUNDS
    options = (
        Option("behaviour", "str", "auto", "what the operator does (auto = from the task)",
               choices=BEHAVIOURS),
        Option("rate_hz", "float", 100.0, "IMU sample rate (Hz)", min=10.0, max=1000.0),
        Option("delay_s", "float", 0.15, "mean visual delay (s)", min=0.0, max=1.0),
        Option("speed_rad_s", "float", 0.6, "comfortable joint speed (rad/s)", min=0.05,
               max=5.0),
        Option("gain", "float", 5.0, "the operator's position gain (1/s)", min=0.1, max=20.0),
        Option("tremor_rad", "float", 0.0015, "tremor amplitude per joint (rad)", min=0.0,
               max=0.05),
        Option("drift_rad", "float", 0.006, "postural drift of the arm (Ornstein-Uhlenbeck, "
               "stationary std per joint, rad; the hand cannot be held perfectly still)",
               min=0.0, max=0.1),
        Option("drift_tau_s", "float", 0.6, "postural drift time constant (s)", min=0.05,
               max=10.0),
        Option("careful", "float", 0.4, "share of the comfortable speed and of the gain used "
               "for the final descents (grasp, place)", min=0.05, max=1.0),
        Option("motor_noise", "float", 0.08, "signal-dependent rate noise (fraction of |θ̇|)",
               min=0.0, max=1.0),
        Option("prediction", "float", 0.7, "share of their own motion since the seen frame "
               "the operator accounts for (efference copy, 0..1)", min=0.0, max=1.0),
        Option("press_jerk_rad", "float", 0.01, "involuntary arm twitch when pressing the "
               "hand-held button (std per joint, rad; the 'Heisenberg effect')", min=0.0,
               max=0.2),
        Option("reach_m", "float", 0.2, "radius of the person's comfortable hand workspace "
               "around the ready posture's hand (m); beyond it they clutch and re-centre",
               min=0.02, max=1.0),
        Option("contact_n", "float", 15.0, "a contact force the operator reacts to on the "
               "console's force display (N)", min=1.0, max=100.0),
        Option("align_tol_m", "float", 0.005, "alignment the operator accepts before a descent "
               "or release (m)", min=0.0005, max=0.1),
        Option("scale_error", "float", 0.1, "std of the operator's relative error in the "
               "scale they believe (1)", min=0.0, max=0.5),
        Option("gyro_noise", "float", 0.005, "gyro white noise (rad/s)", min=0.0, max=1.0),
        Option("gyro_bias_walk", "float", 5e-5, "gyro bias random walk (rad/s/√s)", min=0.0,
               max=0.1),
        Option("turn_deg", "float", 20.0, "body heading changes during the task (± deg)",
               min=0.0, max=180.0),
        Option("calibrate", "bool", True, "perform the stand-stoop prelude first"),
        Option("prelude_s", "float", 4.0, "stand-stoop prelude length: half standing still, "
               "half stooping (s)", min=1.0, max=30.0),
        Option("circle_radius_m", "float", 0.08, "circle drawn by the hand (m)", min=0.01,
               max=0.3),
        Option("circle_period_s", "float", 4.0, "time per circle (s)", min=0.5, max=30.0),
        Option("circle_laps", "int", 2, "circles to draw", min=1, max=20),
        Option("cross_m", "float", 0.08, "cross stroke length of the hand (m)", min=0.01,
               max=0.3),
        Option("headings_deg", "floats", [0.0, 45.0, 90.0], "body headings of the heading "
               "cross, relative to the start (deg)", min=-180.0, max=180.0),
        Option("stroke_s", "float", 1.0, "duration of one cross stroke, out or back (s)",
               min=0.2, max=10.0),
    )

    # ------------------------------------------------------------------ lifecycle

    def open(self) -> None:
        if getattr(self, "_opened", False):
            return
        self._opened = True
        rng = self.context.rng("operator")
        self._rng = rng
        self.l1 = float(rng.uniform(0.27, 0.34))
        self.l2 = float(rng.uniform(0.30, 0.38))
        self.mount = body.perturbed_mount(rng, 12.0)
        self.delay_ns = int(max(0.0, self.opts["delay_s"] * rng.uniform(0.8, 1.2)) * 1e9)
        self.scale_belief = float(1.0 + self.opts["scale_error"] * rng.standard_normal())
        self.scale_belief = min(1.5, max(0.6, self.scale_belief))
        # skill differs between seeded operators (gain, speed, noise, tremor)
        self.gain = self.opts["gain"] * float(rng.uniform(0.8, 1.25))
        self.speed = self.opts["speed_rad_s"] * float(rng.uniform(0.8, 1.25))
        self.motor_noise = self.opts["motor_noise"] * float(rng.uniform(0.7, 1.4))
        self.tremor = self.opts["tremor_rad"] * float(rng.uniform(0.6, 1.5))
        self.reach = self.opts["reach_m"] * float(rng.uniform(0.8, 1.25))
        self.hand_ready = skeleton.fk(operator.READY, self.l1, self.l2)[:3, 3]
        self.drift = np.zeros(5)
        self._jerk = np.zeros(5)
        self._jerk_t = 1.0
        self.tremor_hz = rng.uniform(8.0, 12.0, 5)
        self.tremor_phase = rng.uniform(0, 2 * np.pi, 5)
        self.psi = float(rng.uniform(-np.pi, np.pi))   # heading in G: unknown to the console
        self.psi_target = self.psi
        self.psi_home = self.psi
        self.psi_dot = 0.0
        self.bias = rng.normal(0.0, 0.002, (3, 3))
        self.theta = np.zeros(5)
        self.theta_dot = np.zeros(5)
        self.tilt = 0.0
        self.tilt_dot = 0.0
        self._period_ns = int(round(1e9 / self.opts["rate_hz"]))
        self._t_ns: int | None = None
        self._t0_ns: int | None = None
        self._count = 0
        self._events: list[ModeEvent] = []
        self._views: collections.deque = collections.deque()
        self._seen: tuple | None = None
        self._trial: int | None = None  # the trial number of the last view
        self._clock_offset = 0  # engine time - the views' robot time (ns)
        self._efference: collections.deque = collections.deque()
        self._stage = "prelude" if self.opts["calibrate"] else "ready"
        self._stage_t = 0.0
        self._sub = ""
        self._sub_t = 0.0
        self._clutching = False
        self._clutch_wait = 0.0
        self._last_button = -1.0
        self._r_tool0: np.ndarray | None = None
        self._grasp_at = np.zeros(3)
        self._lift_from = np.zeros(3)
        self._retreat_from = np.zeros(3)
        self._phi = 0.0
        self._script_t = 0.0
        self._p0: np.ndarray | None = None
        self._heading_k = 0
        self._next_turn = 8.0
        self.last_sample: Sample | None = None

    def close(self) -> None:
        self._opened = False

    # ------------------------------------------------------------------ seeing

    def observe(self, state: RobotState, view: TaskView) -> None:
        if not getattr(self, "_opened", False):
            self.open()
        if self._trial is not None and view.trial != self._trial:
            self._new_trial()
        self._trial = view.trial
        t = int(state.t_ns)
        self._views.append((t, np.array(state.position, dtype=float),
                            np.array(state.eef[:3, :3], dtype=float), view))
        cutoff = t - self.delay_ns
        while len(self._views) > 1 and self._views[1][0] <= cutoff:
            self._views.popleft()
        if self._views[0][0] <= cutoff or self._seen is None:
            self._seen = self._views[0]

    def _new_trial(self) -> None:
        """A new trial's scene (the task reset, the robot homed): forget what was seen,
        take the ready posture again and start the task afresh (pressing START); a
        calibration under way goes on."""
        self._views.clear()
        self._seen = None
        self._efference.clear()
        self._clutching = False
        self._sub = ""
        if self._stage in ("start", "task"):
            self._stage, self._stage_t = "ready", 0.0

    # ------------------------------------------------------------------ reading

    def read(self, now_ns: int) -> Sample | None:
        if not getattr(self, "_opened", False):
            self.open()
        if self._t_ns is None:
            self._t_ns = now_ns - self._period_ns
            self._t0_ns = now_ns
        if now_ns - self._t_ns < self._period_ns:
            return None
        # engine time (this clock) - robot time (the views'): the efference is kept in the
        # views' clock, which restarts with every trial and need not start at the engine's
        self._clock_offset = now_ns - self._views[-1][0] if self._views else 0
        steps = 0
        while now_ns - self._t_ns >= self._period_ns and steps < 20:
            self._t_ns += self._period_ns
            self._step(self._period_ns * 1e-9)
            steps += 1
        if now_ns - self._t_ns >= self._period_ns:   # far behind: skip, never burst
            self._t_ns = now_ns
        self._count += 1
        sample = self._sample(now_ns)
        self.last_sample = sample
        return sample

    def health(self, now_ns: int) -> SourceHealth:
        last = getattr(self, "last_sample", None)
        age = float("inf") if last is None else (now_ns - last.t_ns) * 1e-9
        return SourceHealth(self.context.role or self.name, rate_hz=self.opts["rate_hz"],
                            age_s=age, drops=0, connected=True)

    def _sample(self, now_ns: int) -> Sample:
        quat, gyro = body.imu_readings(self.theta, self.theta_dot, self.psi, self.psi_dot,
                                       self.mount, self.tilt, self.tilt_dot)
        gyro = gyro + self.bias + self._rng.normal(0.0, self.opts["gyro_noise"], (3, 3))
        calib = {"stand": 1.0, "stoop": 2.0}.get(self._sub if self._stage == "prelude" else "",
                                                 0.0)
        truth = body.hand_point(self.theta, self.psi, self.l1, self.l2,
                                np.array([0.0, 0.0, 1.4]))
        events = tuple(self._events)
        self._events.clear()
        return Sample(now_ns, self.context.role or self.name, "imu",
                      {"quat": quat, "gyro": gyro, "calib": np.array([calib]), "truth": truth},
                      events)

    # ------------------------------------------------------------------ the person

    def _press(self, event: ModeEvent) -> None:
        self._events.append(event)
        self._last_button = self._elapsed
        if self._stage == "task" and self.opts["press_jerk_rad"] > 0:
            # squeezing a hand-held button twitches the forearm most, the shoulder least
            weights = np.array([0.3, 0.3, 0.3, 1.0, 1.0])
            self._jerk = self.opts["press_jerk_rad"] * weights * self._rng.standard_normal(5)
            self._jerk_t = 0.0

    @property
    def _elapsed(self) -> float:
        return (self._t_ns - (self._t0_ns or 0)) * 1e-9

    def _behaviour(self) -> str:
        b = self.opts["behaviour"]
        if b != "auto":
            return b
        task = str(self.context.profile.get("task", {}).get("plugin", ""))
        return task if task in BEHAVIOURS else "still"

    def _step(self, dt: float) -> None:
        walk = self.opts["gyro_bias_walk"] * math.sqrt(dt)
        self.bias = self.bias + self._rng.normal(0.0, walk, (3, 3))
        self._stage_t += dt
        intent = np.zeros(5)
        self.tilt_dot = 0.0
        self.psi_dot = 0.0
        if self._stage == "prelude":
            intent = self._prelude(dt)
        elif self._stage == "ready":
            intent = self._to_posture(operator.READY, dt)
            if np.abs(operator.READY - self.theta).max() < 0.02:
                self._stage, self._stage_t = "start", 0.0
        elif self._stage == "start":
            mode = self._mode()
            if mode == "STANDBY" and self._elapsed - self._last_button > 0.5:
                self._press(ModeEvent.START)
            elif mode != "STANDBY":
                self._stage, self._stage_t = "task", 0.0
        else:
            if self._mode() == "STANDBY" and self._elapsed - self._last_button > 1.0:
                self._stage = "start"
            intent = self._task(dt)
            self._turn(dt)
        self._move(intent, dt)

    def _mode(self) -> str:
        return self._seen[3].mode if self._seen is not None else "STANDBY"

    def _prelude(self, dt: float) -> np.ndarray:
        t = self._stage_t
        half = self.opts["prelude_s"] / 2.0
        if t < half:
            self._sub = "stand"
        elif t < 2.0 * half:
            self._sub = "stoop"
            u = (t - half) / half
            peak = math.radians(40.0)
            self.tilt = peak * 0.5 * (1 - math.cos(2 * math.pi * u))
            self.tilt_dot = peak * math.pi * math.sin(2 * math.pi * u) / half
        else:
            self.tilt = 0.0
            self._sub = ""
            self._stage, self._stage_t = "ready", 0.0
        return np.zeros(5)

    def _to_posture(self, target: np.ndarray, dt: float) -> np.ndarray:
        return operator.limit_speed(2.0 * (target - self.theta), self.speed)

    def _move(self, intent: np.ndarray, dt: float) -> None:
        """Integrate the arm: intent + signal-dependent noise + physiological tremor."""
        rng = self._rng
        noisy = intent * (1.0 + self.motor_noise * rng.standard_normal(5))
        noisy += 0.004 * rng.standard_normal(5) * (np.abs(intent).max() > 1e-6)
        t = self._elapsed
        w = 2 * np.pi * self.tremor_hz
        amp = self.tremor if self._stage == "task" else 0.0
        tremor = amp * w * np.cos(w * t + self.tremor_phase)
        drift_rate = np.zeros(5)
        if self._stage == "task" and self.opts["drift_rad"] > 0:
            tau, sig = self.opts["drift_tau_s"], self.opts["drift_rad"]
            step = -self.drift * (dt / tau) + sig * math.sqrt(2 * dt / tau) * rng.standard_normal(5)
            self.drift = self.drift + step
            drift_rate = step / dt
        jerk_rate = np.zeros(5)
        if self._jerk_t < 0.15:   # a half-sine velocity pulse moving the arm by _jerk
            jerk_rate = self._jerk * (math.pi / 0.3) * math.sin(math.pi * self._jerk_t / 0.15)
            self._jerk_t += dt
        self.theta_dot = noisy + tremor + drift_rate + jerk_rate
        self.theta = np.clip(self.theta + self.theta_dot * dt, ANATOMY_LO, ANATOMY_HI)

    def _turn(self, dt: float) -> None:
        """Occasional body turns (the floating frame must make them harmless)."""
        amp = math.radians(self.opts["turn_deg"])
        if amp > 0 and self._stage_t >= self._next_turn and self._behaviour() != "heading":
            self.psi_target = self.psi_home + float(self._rng.uniform(-amp, amp))
            self._next_turn = self._stage_t + float(self._rng.uniform(6.0, 12.0))
        err = self.psi_target - self.psi
        if abs(err) > 1e-4:
            rate = max(-0.6, min(0.6, 2.0 * err))
            self.psi_dot = rate
            self.psi += rate * dt

    # ------------------------------------------------------------------ tasks

    def _task(self, dt: float) -> np.ndarray:
        if self._seen is None:
            return np.zeros(5)
        b = self._behaviour()
        if self._clutching:
            return self._recentre(dt)
        if b == "pick-place":
            return self._pick_place(dt)
        if b == "circle":
            return self._circle(dt)
        if b == "heading":
            return self._heading(dt)
        if b == "reach":
            view = self._seen[3]
            if view.targets:
                goal = np.asarray(next(iter(view.targets.values())), dtype=float)[:3]
                return self._drive(goal, dt)
        return np.zeros(5)

    def _recentre(self, dt: float) -> np.ndarray:
        """Clutched: bring the arm back to the comfortable posture, then release."""
        self._efference.clear()
        mode = self._mode()
        if mode != "CLUTCH":
            if self._elapsed - self._last_button > 0.6:
                self._press(ModeEvent.CLUTCH)       # not clutched yet (delayed view): retry
            return np.zeros(5)
        if np.abs(operator.READY - self.theta).max() > 0.03:
            return self._to_posture(operator.READY, dt)
        self._press(ModeEvent.CLUTCH)
        self._clutching = False
        self._clutch_wait = self._elapsed
        return np.zeros(5)

    def _believed_scales(self) -> tuple[float, float, str]:
        view = self._seen[3]
        mapper = self.context.profile.get("mapper", {})
        g = float(mapper.get("gain", 0.06))
        frame = str(mapper.get("twist_frame", TWIST_FRAMES[0]))
        ea = float(view.scales.get("eps_a", mapper.get("eps_a", 5.0)))
        el = float(view.scales.get("eps_l", mapper.get("eps_l", 4.0)))
        b = self.scale_belief
        return g * ea * b, g * el * b, frame

    def _predicted_eef(self) -> np.ndarray:
        """Seen EEF (delayed) plus the operator's own commanded motion since then."""
        t_seen, p_seen = self._seen[0], self._seen[1]
        while self._efference and self._efference[0][0] <= t_seen:
            self._efference.popleft()
        pred = p_seen.copy()
        for _, dp in self._efference:
            pred += self.opts["prediction"] * dp
        return pred

    def _drive(self, goal: np.ndarray, dt: float, careful: bool = False,
               speed_cap: float = 0.25) -> np.ndarray:
        """Joint rates that move the EEF toward ``goal`` (B, m) through the scheme.

        The arm speed is the person's (comfortable, or ``careful`` for final descents); the
        EEF speed it yields scales with the displayed linear scale.
        """
        if self._mode() in ("CLUTCH", "STANDBY") or self._elapsed - self._clutch_wait < 0.3:
            return np.zeros(5)
        a, l, frame = self._believed_scales()
        if l <= 1e-9:
            return np.zeros(5)
        pred = self._predicted_eef()
        err = goal - pred
        v = self.gain * (self.opts["careful"] if careful else 1.0) * err
        n = float(np.linalg.norm(v))
        if n > speed_cap:
            v *= speed_cap / n
        r_seen = self._seen[2]
        if self._r_tool0 is None:
            self._r_tool0 = r_seen.copy()
        w = 1.5 * operator.rotation_error(self._r_tool0, r_seen)
        w[2] = 0.0   # tool yaw does not matter for a cylinder; tilt does
        wn = float(np.linalg.norm(w))
        if wn > 0.3:
            w *= 0.3 / wn
        c = operator.command_jacobian(self.theta, a, l, frame, pred)
        theta_dot = operator.joint_rates_for(c, np.concatenate([w, v]), self.theta)
        theta_dot = operator.limit_speed(
            theta_dot, self.speed * (self.opts["careful"] if careful else 1.0))
        at_edge = operator.near_comfort_limit(self.theta, theta_dot) or operator.leaving_reach(
            self.theta, theta_dot, self.l1, self.l2, self.hand_ready, self.reach)
        if at_edge and n > 0.02:   # far from the target yet: clutch and re-centre
            self._clutching = True
            self._press(ModeEvent.CLUTCH)
            return np.zeros(5)
        self._efference.append((self._t_ns - self._clock_offset,
                                (c @ theta_dot)[3:] * dt / self.scale_belief))
        return theta_dot

    def _settled(self, goal: np.ndarray, tol: float) -> bool:
        """Seen (delayed) EEF within ``tol`` of ``goal`` and the predicted one too."""
        return (float(np.linalg.norm(self._seen[1] - goal)) < tol
                and float(np.linalg.norm(self._predicted_eef() - goal)) < tol)

    def _settled_xy(self, goal: np.ndarray, tol: float) -> bool:
        """``_settled`` in the horizontal plane only (set-down checks)."""
        return (float(np.linalg.norm(self._seen[1][:2] - goal[:2])) < tol
                and float(np.linalg.norm(self._predicted_eef()[:2] - goal[:2])) < tol)

    def _pick_place(self, dt: float) -> np.ndarray:
        view = self._seen[3]
        if not view.objects or not view.goals:
            return np.zeros(5)
        obj = np.asarray(next(iter(view.objects.values())), dtype=float)[:3]
        goal = np.asarray(view.goals.get("goal", next(iter(view.goals.values()))), dtype=float)
        targets = {k: np.asarray(v, dtype=float)[:3] for k, v in view.targets.items()}
        tol = self.opts["align_tol_m"]
        if not self._sub:
            self._sub, self._sub_t = "approach", self._elapsed
        above = 0.08
        grasp = targets.get("grasp", obj)
        sub = self._sub
        if sub == "approach":
            target = grasp + [0.0, 0.0, above]
            if self._settled(target, 3 * tol):
                self._next_sub("align")
            return self._drive(target, dt)
        if sub == "align":
            target = grasp + [0.0, 0.0, above]
            if self._settled(target, tol):
                self._next_sub("descend")
            return self._drive(target, dt)
        felt = float(np.linalg.norm(view.force)) > self.opts["contact_n"]
        if sub == "descend":
            if self._settled(grasp, tol) or (felt and self._seen[1][2] < grasp[2] + 0.02):
                self._grasp_at = grasp.copy()
                self._press(ModeEvent.GRIPPER_CLOSE)
                self._next_sub("close")
            return self._drive(grasp, dt, careful=True)
        if sub == "close":
            if view.grasped or self._elapsed - self._sub_t > 1.0:
                self._lift_from = self._seen[1].copy()
                self._next_sub("lift")
            return np.zeros(5)
        # a person puts the *object* over the goal: aim the TCP at the goal plus the offset
        # between the TCP and the object they see in the gripper
        held = (self._seen[1][:2] - obj[:2]) if sub in ("carry", "lower", "realign") \
            else np.zeros(2)
        place = np.array([goal[0] + held[0], goal[1] + held[1], self._grasp_at[2] + 0.004])
        if "place" in targets:
            place = targets["place"]
        if sub == "lift":
            target = self._lift_from + [0.0, 0.0, above]
            if self._settled(target, 3 * tol):
                self._next_sub("carry")
            return self._drive(target, dt)
        if sub == "carry":
            target = place + [0.0, 0.0, above]
            if self._settled(target, 3 * tol):
                self._next_sub("lower")
            return self._drive(target, dt)
        if sub == "lower":
            down = felt and self._seen[1][2] < place[2] + 0.02
            if self._settled(place, tol) or (down and self._settled_xy(place, tol)):
                self._press(ModeEvent.GRIPPER_OPEN)
                self._next_sub("release")
            elif down:   # set down visibly off the goal: lift a little and re-align first
                self._next_sub("realign")
            return self._drive(place, dt, careful=True)
        if sub == "realign":
            if self._settled_xy(place, tol):
                self._next_sub("lower")
            return self._drive(place + [0.0, 0.0, 0.01], dt, careful=True)
        if sub == "release":
            if self._elapsed - self._sub_t > 0.8:
                self._retreat_from = self._seen[1].copy()
                self._next_sub("retreat")
            return np.zeros(5)
        if sub == "retreat":
            return self._drive(self._retreat_from + [0.0, 0.0, above], dt)
        return np.zeros(5)

    def _next_sub(self, sub: str) -> None:
        self._sub, self._sub_t = sub, self._elapsed

    def _hand_fbf(self) -> np.ndarray:
        return skeleton.fk(self.theta, self.l1, self.l2)[:3, 3]

    def _hand_path(self, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        if self._mode() in ("CLUTCH", "STANDBY"):
            return np.zeros(5)
        err = p - self._hand_fbf()
        rates = operator.hand_rates_for(self.theta, v + 4.0 * err, self.l1, self.l2)
        return operator.limit_speed(rates, 3.0 * self.speed)

    def _circle(self, dt: float) -> np.ndarray:
        """Horizontal circles with the real hand, in the body frame, open loop on the robot."""
        if self._mode() != "COARSE":
            return np.zeros(5)
        if self._p0 is None:
            self._p0 = self._hand_fbf()
            self._script_t = 0.0
        r, period = self.opts["circle_radius_m"], self.opts["circle_period_s"]
        total = period * self.opts["circle_laps"]
        self._script_t += dt
        t = min(self._script_t, total)
        w = 2 * np.pi / period
        # ease in/out over the first/last quarter lap so the hand starts and stops at rest
        ramp = min(1.0, t / (period / 4), max(0.0, (total - t) / (period / 4)))
        phase_rate = w * ramp
        self._phi += phase_rate * dt
        phi = self._phi
        c = self._p0 - np.array([r, 0.0, 0.0])
        p = c + r * np.array([math.cos(phi), math.sin(phi), 0.0])
        v = r * phase_rate * np.array([-math.sin(phi), math.cos(phi), 0.0])
        return self._hand_path(p, v)

    def _heading(self, dt: float) -> np.ndarray:
        """A cross (forward, back, left, right strokes) at body headings 0°, 45°, 90°."""
        headings = tuple(self.opts["headings_deg"])
        if self._heading_k >= len(headings):
            return np.zeros(5)
        if self._p0 is None:
            self._p0 = self._hand_fbf()
            self._script_t = -1.0
        self.psi_target = self.psi_home + math.radians(headings[self._heading_k])
        if abs(self.psi_target - self.psi) > 1e-3:
            self._script_t = -0.5
            return self._hand_path(self._p0, np.zeros(3))
        self._script_t += dt
        if self._script_t < 0:
            return self._hand_path(self._p0, np.zeros(3))
        d = self.opts["cross_m"]
        stroke = self.opts["stroke_s"]
        k = int(self._script_t // stroke)
        dirs = (np.array([1.0, 0, 0]), np.array([-1.0, 0, 0]), np.array([0, 1.0, 0]),
                np.array([0, -1.0, 0]))
        if k >= 2 * len(dirs):
            self._heading_k += 1
            self._script_t = -1.0
            return self._hand_path(self._p0, np.zeros(3))
        u = (self._script_t - k * stroke) / stroke
        out = k % 2 == 0
        s = 0.5 * (1 - math.cos(math.pi * u))
        ds = 0.5 * math.pi * math.sin(math.pi * u) / stroke
        direc = dirs[k // 2]
        amount = s if out else 1.0 - s
        rate = ds if out else -ds
        return self._hand_path(self._p0 + d * amount * direc, d * rate * direc)
