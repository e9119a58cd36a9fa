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

Behaviours (option ``behaviour``, ``auto`` = from the profile's task): ``pick-place``,
``circle``, ``heading``, ``reach``, ``still`` (``behaviours.py``). The person's body and
sensors are ``person.Person``; ``SimOperator`` is their mind (what they see, the stages of
a session, driving through the scheme, clutching); ``ImuSimSource`` only runs it.
"""

from __future__ import annotations

import collections
from typing import Any

import numpy as np

from console import (
    InputSource,
    Mode,
    ModeEvent,
    Option,
    RobotState,
    Sample,
    SourceHealth,
    TaskView,
)
from teleop_imu import operator
from teleop_imu.behaviours import PLANNERS, Behaviour
from teleop_imu.lsl import IMU_BOUNDS
from teleop_imu.person import Person

BEHAVIOURS = ("auto", *PLANNERS)
"""The ``behaviour`` option's choices."""
CALIB_CODES = {"stand": 1.0, "stoop": 2.0}
"""The ``calib`` sample value of the prelude's parts (0 otherwise)."""


class SimOperator:
    """The simulated person's mind: seeing (late), the session's stages, moving through the
    scheme, clutching and re-centring; the behaviour's planner decides the task.

    Stages: ``prelude`` (stand, stoop: the calibration), ``ready`` (take the comfortable
    posture), ``start`` (press START until the console leaves STANDBY), ``task``.

    Args:
        person: the body. behaviour: the planner. calibrate: begin with the prelude.
    """

    def __init__(self, person: Person, behaviour: Behaviour, calibrate: bool) -> None:
        self.person = person
        self.behaviour = behaviour
        self.t_ns = 0
        self.t0_ns = 0
        self.events: list[ModeEvent] = []
        self._views: collections.deque = collections.deque()
        self.seen: Any = None  # (t_ns, eef position, rotation, TaskView) once seen
        """The view the person sees now: (t_ns, EEF position, EEF rotation, TaskView)."""
        self._clock_offset = 0  # engine time - the views' robot time (ns)
        self._efference: collections.deque = collections.deque()
        self.stage = "prelude" if calibrate else "ready"
        self.stage_t = 0.0
        self.prelude_part = ""
        self._clutching = False
        self._clutch_wait = 0.0
        self._last_button = -1.0
        self._r_tool0: np.ndarray | None = None
        self.k_l = operator.GainLearner(person.scale_belief)
        """The gain the person believes from their hand to the TCP (learnt by looking)."""
        self.k_a = operator.GainLearner(person.scale_belief)
        """The gain the person believes from their forearm's turn to the tool's."""
        self._own: collections.deque = collections.deque()
        self._last_seen: tuple | None = None

    # ------------------------------------------------------------------ seeing

    def see(self, state: RobotState, view: TaskView) -> None:
        """What is visible now; it is seen ``delay_ns`` later."""
        t = int(state.t_ns)
        self._views.append((t, np.array(state.position, dtype=float),
                            np.array(state.eef[:3, :3], dtype=float), view))
        cutoff = t - self.person.delay_ns
        while len(self._views) > 1 and self._views[1][0] <= cutoff:
            self._views.popleft()
        if self._views[0][0] <= cutoff or self.seen is None:
            self.seen = self._views[0]

    def new_trial(self) -> None:
        """A new trial's scene (the task reset, the robot homed): forget what was seen,
        take the ready posture again and start the task afresh (pressing START); a
        calibration under way goes on."""
        self._views.clear()
        self.seen = None
        self._efference.clear()
        self._clutching = False
        self.prelude_part = ""
        self.behaviour.new_trial()
        if self.stage in ("start", "task"):
            self.stage, self.stage_t = "ready", 0.0

    def sync_clock(self, now_ns: int) -> None:
        """Engine time minus robot time: the efference is kept in the views' clock, which
        restarts with every trial and need not start at the engine's."""
        self._clock_offset = now_ns - self._views[-1][0] if self._views else 0

    def mode(self) -> Mode:
        """The mode the person sees on the console."""
        return Mode(self.seen[3].mode) if self.seen is not None else Mode.STANDBY

    @property
    def elapsed(self) -> float:
        """Time since the operator's first sample (s)."""
        return (self.t_ns - self.t0_ns) * 1e-9

    def calib(self) -> float:
        """The ``calib`` sample value now."""
        return CALIB_CODES.get(self.prelude_part if self.stage == "prelude" else "", 0.0)

    # ------------------------------------------------------------------ acting

    def press(self, event: ModeEvent) -> None:
        """Press the button for ``event`` (it rides on the next sample)."""
        self.events.append(event)
        self._last_button = self.elapsed
        if self.stage == "task":
            self.person.twitch()

    def step(self, dt: float) -> None:
        """One IMU period of ``dt`` (s): decide, then move the body."""
        p = self.person
        p.walk_bias(dt)
        self.stage_t += dt
        intent = np.zeros(5)
        p.tilt_dot = 0.0
        p.psi_dot = 0.0
        if self.stage == "prelude":
            self.prelude_part = p.stoop(self.stage_t, p.opts["prelude_s"] / 2.0)
            if not self.prelude_part:
                self.stage, self.stage_t = "ready", 0.0
        elif self.stage == "ready":
            intent = p.to_posture(operator.READY)
            if np.abs(operator.READY - p.theta).max() < 0.02:
                self.stage, self.stage_t = "start", 0.0
        elif self.stage == "start":
            mode = self.mode()
            if mode is Mode.STANDBY and self.elapsed - self._last_button > 0.5:
                self.press(ModeEvent.START)
            elif mode is not Mode.STANDBY:
                self.stage, self.stage_t = "task", 0.0
        else:
            if self.mode() is Mode.STANDBY and self.elapsed - self._last_button > 1.0:
                self.stage = "start"
            intent = self._task(dt)
            p.turn(dt, self.stage_t, self.behaviour.turns)
        p.move(intent, dt, self.elapsed, self.stage == "task")

    def _task(self, dt: float) -> np.ndarray:
        if self.seen is None:
            return np.zeros(5)
        if self._clutching:
            return self._recentre()
        return self.behaviour.step(self, dt)

    def _recentre(self) -> np.ndarray:
        """Clutched: bring the arm back to the comfortable posture, then release."""
        self._efference.clear()
        if self.mode() is not Mode.CLUTCH:
            if self.elapsed - self._last_button > 0.6:
                self.press(ModeEvent.CLUTCH)       # not clutched yet (delayed view): retry
            return np.zeros(5)
        if np.abs(operator.READY - self.person.theta).max() > 0.03:
            return self.person.to_posture(operator.READY)
        self.press(ModeEvent.CLUTCH)
        self._clutching = False
        self._clutch_wait = self.elapsed
        return np.zeros(5)

    def _learn(self) -> None:
        """Relearn ``k_l`` and ``k_a`` when a newer view shows how the EEF moved since
        the last one, against how their own hand and forearm moved over that interval
        (robot time), both while driving (a clutch or mode change restarts it)."""
        p = self.person
        t_r = self.t_ns - self._clock_offset
        self._own.append((t_r, p.hand_fbf(), p.forearm_fbf()))
        while len(self._own) > 2 and self._own[1][0] <= self.seen[0] - 2_000_000_000:
            self._own.popleft()
        t_seen = self.seen[0]
        last = self._last_seen
        if self.mode() not in (Mode.COARSE, Mode.FINE) or self._clutching:
            self._last_seen = None
            return
        if last is None:
            self._last_seen = (t_seen, self.seen[1].copy(), self.seen[2].copy())
            return
        if t_seen - last[0] < 100_000_000:
            return
        own0, own1 = self._own_at(last[0]), self._own_at(t_seen)
        if own0 is not None and own1 is not None:
            self.k_l.update(self.seen[1] - last[1], own1[1] - own0[1])
            self.k_a.update(operator.rotation_error(self.seen[2], last[2]),
                            operator.rotation_error(own1[2], own0[2]))
        self._last_seen = (t_seen, self.seen[1].copy(), self.seen[2].copy())

    def _own_at(self, t_r: int):
        """The own (hand, forearm) record nearest robot time ``t_r`` (None before any)."""
        best = None
        for rec in self._own:
            if rec[0] <= t_r:
                best = rec
            else:
                break
        return best

    def _predicted_eef(self) -> np.ndarray:
        """Seen EEF (delayed) plus the operator's own commanded motion since then."""
        t_seen, p_seen = self.seen[0], self.seen[1]
        while self._efference and self._efference[0][0] <= t_seen:
            self._efference.popleft()
        pred = p_seen.copy()
        for _, dp in self._efference:
            pred += self.person.opts["prediction"] * dp
        return pred

    def drive(self, goal: np.ndarray, dt: float, careful: bool = False,
              speed_cap: float = 0.25) -> np.ndarray:
        """Joint rates that move the EEF toward ``goal`` (B, m) through the scheme.

        The arm speed is the person's (comfortable, or ``careful`` for final descents); the
        EEF speed it yields scales with the displayed linear scale.
        """
        p = self.person
        if self.mode() in (Mode.CLUTCH, Mode.STANDBY) or self.elapsed - self._clutch_wait < 0.3:
            return np.zeros(5)
        self._learn()
        a, l = self.k_a.k, self.k_l.k
        if l <= 1e-9:
            return np.zeros(5)
        pred = self._predicted_eef()
        err = goal - pred
        v = p.gain * (p.opts["careful"] if careful else 1.0) * err
        n = float(np.linalg.norm(v))
        if n > speed_cap:
            v *= speed_cap / n
        r_seen = self.seen[2]
        if self._r_tool0 is None:
            self._r_tool0 = r_seen.copy()
        w = 1.5 * operator.rotation_error(self._r_tool0, r_seen)
        w[2] = 0.0   # tool yaw does not matter for a cylinder; tilt does
        wn = float(np.linalg.norm(w))
        if wn > 0.3:
            w *= 0.3 / wn
        c = operator.body_jacobian(p.theta, a, l, p.l1, p.l2)
        theta_dot = operator.joint_rates_for(c, np.concatenate([w, v]), p.theta)
        theta_dot = operator.limit_speed(
            theta_dot, p.speed * (p.opts["careful"] if careful else 1.0))
        at_edge = operator.near_comfort_limit(p.theta, theta_dot) or operator.leaving_reach(
            p.theta, theta_dot, p.l1, p.l2, p.hand_ready, p.reach)
        if at_edge and n > 0.02:   # far from the target yet: clutch and re-centre
            self._clutching = True
            self.press(ModeEvent.CLUTCH)
            return np.zeros(5)
        self._efference.append((self.t_ns - self._clock_offset,
                                (c @ theta_dot)[3:] * dt))
        return theta_dot

    def settled(self, goal: np.ndarray, tol: float) -> bool:
        """Seen (delayed) EEF within ``tol`` of ``goal`` and the predicted one too."""
        return (float(np.linalg.norm(self.seen[1] - goal)) < tol
                and float(np.linalg.norm(self._predicted_eef() - goal)) < tol)

    def settled_xy(self, goal: np.ndarray, tol: float) -> bool:
        """``settled`` in the horizontal plane only (set-down checks)."""
        return (float(np.linalg.norm(self.seen[1][:2] - goal[:2])) < tol
                and float(np.linalg.norm(self._predicted_eef()[:2] - goal[:2])) < tol)

    def hand_path(self, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Joint rates moving the real hand along ``p`` (m, FBf) at ``v`` (m/s)."""
        if self.mode() in (Mode.CLUTCH, Mode.STANDBY):
            return np.zeros(5)
        person = self.person
        err = p - person.hand_fbf()
        rates = operator.hand_rates_for(person.theta, v + 4.0 * err, person.l1, person.l2)
        return operator.limit_speed(rates, 3.0 * person.speed)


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
        Option("orient_noise_deg", "float", 0.75, "orientation error of each sensor's "
               "fusion filter (stationary std per axis, deg; Xsens MTw: 0.75° dynamic)",
               min=0.0, max=10.0),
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
        self.person = Person(self.opts, self.context.rng("operator"),
                             self.context.rng("orientation filter"))
        planner = PLANNERS[self._behaviour()]()
        self.op = SimOperator(self.person, planner, bool(self.opts["calibrate"]))
        self._period_ns = int(round(1e9 / self.opts["rate_hz"]))
        self._t_ns: int | None = None
        self._trial: int | None = None  # the trial number of the last view
        self._count = 0
        self.last_sample: Sample | None = None

    def close(self) -> None:
        self._opened = False

    def _behaviour(self) -> str:
        b = self.opts["behaviour"]
        if b != "auto":
            return b
        task = str(self.context.profile.get("task", {}).get("plugin", ""))
        return task if task in PLANNERS else "still"

    # what tools and tests follow of the person and their progress
    psi = property(lambda self: self.person.psi, doc="The body heading in G (rad).")
    psi_home = property(lambda self: self.person.psi_home,
                        doc="The body heading at the start (rad).")
    _stage = property(lambda self: self.op.stage, doc="The operator's stage.")
    _script_t = property(lambda self: self.op.behaviour.script_t,
                         doc="Time into the circle / heading script (s).")
    _heading_k = property(lambda self: self.op.behaviour.k,
                          doc="The heading whose cross is under way.")

    # ------------------------------------------------------------------ seeing

    def observe(self, state: RobotState, view: TaskView) -> None:
        if not getattr(self, "_opened", False):
            self.open()
        if self._trial is not None and view.trial != self._trial:
            self.op.new_trial()
        self._trial = view.trial
        self.op.see(state, view)

    # ------------------------------------------------------------------ reading

    def read(self, now_ns: int) -> Sample | None:
        if not getattr(self, "_opened", False):
            self.open()
        op = self.op
        if self._t_ns is None:
            self._t_ns = now_ns - self._period_ns
            op.t0_ns = now_ns
        if now_ns - self._t_ns < self._period_ns:
            return None
        op.sync_clock(now_ns)
        steps = 0
        while now_ns - self._t_ns >= self._period_ns and steps < 20:
            self._t_ns += self._period_ns
            op.t_ns = self._t_ns
            op.step(self._period_ns * 1e-9)
            steps += 1
        if now_ns - self._t_ns >= self._period_ns:   # far behind: skip, never burst
            self._t_ns = now_ns
            op.t_ns = now_ns
        self._count += 1
        values = self.person.readings(op.calib(), self._period_ns * 1e-9 * max(1, steps))
        events = tuple(op.events)
        op.events.clear()
        sample = Sample(now_ns, self.context.role or self.name, "imu", values, events)
        self.last_sample = sample
        return sample

    def health(self, now_ns: int) -> SourceHealth:
        last = getattr(self, "last_sample", None)
        age = float("inf") if last is None else (now_ns - last.t_ns) * 1e-9
        return SourceHealth(self.context.role or self.name, rate_hz=self.opts["rate_hz"],
                            age_s=age, drops=0, connected=True)
