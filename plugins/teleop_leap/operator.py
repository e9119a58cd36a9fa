"""A simulated operator using the Leap gesture scheme with both hands (DESIGN.md §11).

The left hand commands: to change mode the operator forms a gesture of the library
(``hand.GESTURES``), moving its fingers with staggered minimum-jerk profiles from the
relaxed rest pose (transition poses the classifier must reject), holds it until the
console shows the effect (or a time-out), and relaxes again. The single-axis gesture is
held for as long as single-axis motion is wanted. The right hand positions: the
operator knows the mapping it sees on the console (``R_BL``, the scale ``s``) and moves
its palm with a bounded-speed P-law on the error between its aim and the end effector
it sees ``delay_s`` late, corrected by an internal model of its own recent hand motion
(a Smith predictor: people anticipate what they just did). Motion has physiological
tremor (8–12 Hz) and signal-dependent noise (grows with speed); tracking adds noise.
When the palm would leave a comfortable part of the sensor's range the operator
clutches, re-centres its hand and clutches again. Contact force (felt through the
vibrotactile feedback, shown on the console) makes it back off along the force.

Task logic (``TaskPlanner``): approach above the object in COARSE, FINE near it,
single-axis descent, close the gripper, lift and carry in COARSE, lower with FINE and
single axis, open, retreat. The geometry comes from the task's view: ``targets`` named
``grasp`` / ``place`` (TCP positions in ``B``) when the task gives them, else the first
object's position and the first goal's centre.

Everything is computed from the frame times and the seeded generator: deterministic.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass, field

import numpy as np

from teleop_leap import hand as H
from teleop_leap.protocol import Hand, HandFrame

R_BL_DEFAULT = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
PALM_HOME = np.array([0.0, 0.22, 0.0])
"""Where the right palm rests over the sensor (m, ``L``)."""
BOX_LO = np.array([-0.10, 0.12, -0.09])
BOX_HI = np.array([0.10, 0.34, 0.09])
"""The comfortable part of the sensor's range (m, ``L``); leaving it means clutching."""
LEFT_PALM = np.array([-0.05, 0.25, 0.02])
MOTION_MODES = ("COARSE", "FINE", "SINGLE_AXIS", "ROTATION")


@dataclass
class OperatorParams:
    """A simulated person's traits.

    Attributes:
        hand_length_m: hand length (m). delay_s: visual delay (s).
        gain: P gain of the aim error (1/s). max_hand_speed: palm speed cap (m/s).
        max_eef_speed: EEF speed the operator is comfortable commanding (m/s).
        tremor_m: tremor amplitude per axis (m). motor_noise: signal-dependent velocity
        noise (fraction of speed). tracking_noise_m: tracker noise per joint (m).
        hold_s: minimum time a gesture is held (s). react_force_n: felt force that makes
        the operator back off (N). fine_radius_m: distance under which FINE is used (m).
    """

    hand_length_m: float = 0.19
    delay_s: float = 0.15
    gain: float = 2.5
    max_hand_speed: float = 0.35
    max_eef_speed: float = 0.18
    tremor_m: float = 0.00025
    motor_noise: float = 0.08
    tracking_noise_m: float = 0.0003
    hold_s: float = 0.3
    react_force_n: float = 20.0
    fine_radius_m: float = 0.012


@dataclass
class Seen:
    """What the operator saw at one instant (a delayed copy of the view)."""

    t_ns: int
    eef: np.ndarray
    gripper: float
    mode: str
    s: float
    force: np.ndarray
    grasped: bool
    objects: dict
    goals: dict
    targets: dict
    phase: str
    safety: str


@dataclass
class LeftHand:
    """The commander hand: its current pose and the transition under way."""

    style: H.HandStyle
    start: np.ndarray
    end: np.ndarray
    t0: float = 0.0
    onsets: np.ndarray = field(default_factory=lambda: np.zeros(5))
    durations: np.ndarray = field(default_factory=lambda: np.full(5, 0.2))
    label: int = 0

    def form(self, label: int, t: float, rng: np.random.Generator) -> None:
        """Start moving the fingers toward pose ``label`` at time ``t`` (s)."""
        self.start = self.flex(t)
        self.end = H.formed_pose(self.style, label, rng)
        self.t0 = t
        self.onsets = rng.uniform(0.0, 0.08, 5)
        self.durations = rng.uniform(0.15, 0.28, 5)
        self.label = label

    def flex(self, t: float) -> np.ndarray:
        """Noise-free flexions (5, 3) at time ``t``."""
        f, _ = H.transition_flex(self.start, self.end, np.asarray(t - self.t0), self.onsets,
                                 self.durations)
        return f

    def settled(self, t: float) -> bool:
        """All fingers arrived."""
        return bool(t - self.t0 >= float(np.max(self.onsets + self.durations)))


class SimOperator:
    """Both hands of one simulated person, frame by frame.

    Args:
        params: the person's traits. rng: their generator. behaviour: ``"task"`` (do the
        task) or ``"idle"`` (move both hands about without making any gesture).
    """

    def __init__(self, params: OperatorParams, rng: np.random.Generator,
                 behaviour: str = "task", R_BL: np.ndarray = R_BL_DEFAULT) -> None:
        self.p = params
        self.rng = rng
        self.behaviour = behaviour
        self.R = np.asarray(R_BL, dtype=float)
        style = H.person(params.hand_length_m, rng)
        rest = H.formed_pose(style, H.REST, rng)
        self.left = LeftHand(style, rest, rest)
        self.right_shape = H.hand_shape(params.hand_length_m, "right", rng)
        self.right_flex = H.formed_pose(style, H.REST, rng)
        self.palm = PALM_HOME.copy()
        self.vel = np.zeros(3)
        self.noise_v = np.zeros(3)
        self.tremor_f = rng.uniform(8.0, 12.0, (3, 3))
        self.tremor_ph = rng.uniform(0, 2 * np.pi, (3, 3))
        self.seen: collections.deque[Seen] = collections.deque()
        self.history: collections.deque[tuple[int, np.ndarray]] = collections.deque()
        self.planner = TaskPlanner(params)
        self.gesture: int = 0
        self.gesture_t0 = 0.0
        self.gesture_goal: str = ""
        self.clutching = False
        self.recentre: np.ndarray | None = None
        self.aim: np.ndarray | None = None
        self.resume_mode = "COARSE"
        self.intended: list[tuple[float, int]] = []
        """(time s, gesture) of every gesture the operator meant to make."""
        self.idle_goal = LEFT_PALM.copy()
        self.idle_next = 0.0

    def new_trial(self) -> None:
        """A new trial's scene (the task reset, the robot homed): plan it afresh from what
        is seen from now on. The hands stay where they are; a gesture under way completes
        (or times out) as it would have."""
        self.seen.clear()
        self.history.clear()
        self.planner = TaskPlanner(self.p)
        self.clutching = False
        self.recentre = None
        self.aim = None
        self.resume_mode = "COARSE"

    # ------------------------------------------------------------------ perception
    def see(self, t_ns: int, seen: Seen) -> None:
        """Record what is visible now; decisions use it ``delay_s`` later."""
        self.seen.append(seen)
        keep = int(self.p.delay_s * 1e9)
        while len(self.seen) > 1 and self.seen[1].t_ns <= t_ns - keep:
            self.seen.popleft()

    def _view(self, t_ns: int) -> Seen | None:
        if not self.seen:
            return None
        v = self.seen[0]
        return v if v.t_ns <= t_ns - int(self.p.delay_s * 1e9) + 1 else None

    # ------------------------------------------------------------------ the frame
    def frame(self, t_ns: int, dt: float, frame_id: int) -> tuple[HandFrame, dict]:
        """Advance by ``dt`` (s) and return the tracked frame and extra sample values."""
        t = t_ns * 1e-9
        v = self._view(t_ns)
        desired_v = np.zeros(3)
        if self.behaviour == "idle":
            desired_v = self._idle(t)
        elif self.behaviour == "pose":
            pass  # holding a pose on request (enrollment)
        elif v is not None:
            desired_v = self._decide(t, t_ns, v)
        self._move(desired_v, dt)
        truth = self.palm.copy()
        tremor = self.p.tremor_m * np.sin(2 * np.pi * self.tremor_f * t
                                          + self.tremor_ph).sum(axis=1) / np.sqrt(3)
        palm = truth + tremor + self.rng.normal(0.0, self.p.tracking_noise_m, 3)
        rot_r = H.PALM_DOWN
        # the right hand's fingers carry no command: only its palm pose is tracked here
        right_joints = None
        left_flex = self.left.flex(t)
        left_flex = left_flex + self.rng.normal(0.0, self.left.style.frame_sd, (5, 3))
        left_rot = H.PALM_DOWN
        left_joints = self._joints(self.left.style.shape, left_flex, left_rot, LEFT_PALM)
        frame = HandFrame(frame_id, t_ns // 1000,
                          Hand(LEFT_PALM.copy(), left_rot, left_joints),
                          Hand(palm, rot_r, right_joints))
        extra = {"truth": truth}
        if self.aim is not None:
            extra["target"] = self.aim.copy()
        return frame, extra

    def _joints(self, shape: H.HandShape, flex: np.ndarray, rot: np.ndarray,
                palm: np.ndarray) -> np.ndarray:
        wrist = palm - rot @ np.array([0.35 * shape.length_m, 0.0, 0.0])
        pts = H.forward(shape, flex, rot, wrist)
        return pts + self.rng.normal(0.0, self.p.tracking_noise_m, pts.shape)

    def _move(self, desired_v: np.ndarray, dt: float) -> None:
        speed = float(np.linalg.norm(desired_v))
        # signal-dependent noise: a low-pass (≈ 0.1 s) random velocity proportional to speed
        a = min(1.0, dt / 0.1)
        self.noise_v += a * (self.rng.normal(0.0, 1.0, 3) * self.p.motor_noise * speed
                             - self.noise_v)
        # the palm's own dynamics: first-order, ≈ 60 ms
        b = min(1.0, dt / 0.06)
        self.vel += b * (desired_v + self.noise_v - self.vel)
        self.palm = self.palm + self.vel * dt

    # ------------------------------------------------------------------ idle hands
    def _idle(self, t: float) -> np.ndarray:
        """Hands moving about with no gesture: the left hand drifts among relaxed poses."""
        if t >= self.idle_next:
            self.idle_next = t + self.rng.uniform(0.4, 2.0)
            rest = H.formed_pose(self.left.style, H.REST, self.rng)
            # relaxed variations: curl all fingers a bit more or less together
            rest = rest + self.rng.normal(0.0, 8.0 * H.D2R) * np.ones((5, 3)) * 0.5
            self.left.start = self.left.flex(t)
            self.left.end = np.maximum(rest, 0.0)
            self.left.t0 = t
            self.left.onsets = self.rng.uniform(0, 0.1, 5)
            self.left.durations = self.rng.uniform(0.3, 0.8, 5)
            self.idle_goal = PALM_HOME + self.rng.uniform(-0.08, 0.08, 3) * [1, 0.8, 0.8]
        err = self.idle_goal - self.palm
        v = 2.0 * err
        n = float(np.linalg.norm(v))
        return v * min(1.0, 0.25 / n) if n > 0 else v

    # ------------------------------------------------------------------ decisions
    def _predicted_eef(self, t_ns: int, v: Seen) -> np.ndarray:
        """The seen EEF plus what the operator's own recent hand motion will add."""
        while self.history and self.history[0][0] <= v.t_ns:
            self.history.popleft()
        pred = v.eef.copy()
        for _, dr in self.history:
            pred += dr
        return pred

    def _start_gesture(self, label: int, t: float, goal: str) -> None:
        self.intended.append((t, label))
        self.left.form(label, t, self.rng)
        self.gesture = label
        self.gesture_t0 = t
        self.gesture_goal = goal

    def _relax(self, t: float) -> None:
        self.left.form(H.REST, t, self.rng)
        self.gesture = 0

    def _gesture_done(self, t: float, v: Seen) -> bool:
        """Held long enough and the console / gripper shows the effect (or it timed out)."""
        g = self.gesture_goal
        held = t - self.gesture_t0
        if held < self.p.hold_s + 0.3:
            return False
        ok = True
        if g.startswith("mode:"):
            ok = v.mode == g[5:]
        elif g == "gripper:closed":
            ok = v.grasped or v.gripper < 0.07
        elif g == "gripper:open":
            ok = v.gripper > 0.075
        if ok and g.startswith("gripper:"):
            self.planner.done_gestures.add(self.gesture)
        return ok or held > 2.5  # it did not take: relax and try again

    def _decide(self, t: float, t_ns: int, v: Seen) -> np.ndarray:
        p = self.p
        pred = self._predicted_eef(t_ns, v)
        plan = self.planner.step(t, v, pred)
        self.aim = plan.target
        mode = v.mode
        # a gesture under way: keep forming / holding it, hands still otherwise
        if self.gesture and self.gesture != 7:
            if self._gesture_done(t, v):
                self._relax(t)
            return self._record(t_ns, np.zeros(3), v)
        if self.gesture == 7 and (plan.mode != "SINGLE_AXIS" or mode not in (
                "SINGLE_AXIS", "FINE") or self.clutching or plan.gesture):
            self._relax(t)  # releasing the held gesture: SINGLE_AXIS_RELEASED
            return self._record(t_ns, np.zeros(3), v)
        if not self.left.settled(t) and self.gesture != 7:
            return self._record(t_ns, np.zeros(3), v)
        if mode == "STANDBY" and v.safety not in ("FORCE_STOP", "ESTOP", "PLUGIN_FAULT"):
            if plan.active:
                self._start_gesture(1, t, "mode:COARSE")
            return self._record(t_ns, np.zeros(3), v)
        if mode == "REPRODUCTION":
            return self._record(t_ns, np.zeros(3), v)
        # clutching: re-centre the palm while the robot is held
        if mode == "CLUTCH":
            if self.clutching and self.recentre is not None:
                err = self.recentre - self.palm
                if np.linalg.norm(err) < 0.01:
                    self.clutching = False
                    self._start_gesture(3, t, "mode:" + self.resume_mode)
                    return self._record(t_ns, np.zeros(3), v)
                vel = 3.0 * err
                n = float(np.linalg.norm(vel))
                return self._record(t_ns, vel * min(1.0, p.max_hand_speed / max(n, 1e-9)),
                                    v, moving=False)
            self._start_gesture(3, t, "mode:" + self.resume_mode)
            return self._record(t_ns, np.zeros(3), v)
        if plan.gesture:
            goal = {8: "gripper:open", 9: "gripper:closed"}.get(plan.gesture, "")
            self._start_gesture(plan.gesture, t, goal)
            return self._record(t_ns, np.zeros(3), v)
        want = plan.mode
        if want == "COARSE" and mode != "COARSE":
            self._start_gesture(5, t, "mode:COARSE")
            return self._record(t_ns, np.zeros(3), v)
        if want in ("FINE", "SINGLE_AXIS") and mode == "COARSE":
            self._start_gesture(6, t, "mode:FINE")
            return self._record(t_ns, np.zeros(3), v)
        if want == "SINGLE_AXIS" and mode == "FINE" and self.gesture != 7:
            self._start_gesture(7, t, "held")
            return self._record(t_ns, np.zeros(3), v)
        if want == "SINGLE_AXIS" and mode != "SINGLE_AXIS":
            return self._record(t_ns, np.zeros(3), v)  # waiting for the mode to show
        if plan.target is None or mode not in MOTION_MODES:
            return self._record(t_ns, np.zeros(3), v)
        # the right hand's motion toward the aim
        s = max(v.s, 1e-6)
        err_b = plan.target - pred
        vel_b = p.gain * err_b
        n = float(np.linalg.norm(vel_b))
        cap = min(p.max_eef_speed, p.max_hand_speed * s)
        if n > cap:
            vel_b *= cap / n
        if plan.hold:
            vel_b = np.zeros(3)
        vel_l = self.R.T @ vel_b / s
        if mode == "SINGLE_AXIS":
            k = int(np.argmax(np.abs(vel_l)))
            only = np.zeros(3)
            only[k] = vel_l[k]
            vel_l = only
        # leaving the comfortable range: clutch and re-centre
        ahead = self.palm + vel_l * 0.15
        if np.any(ahead < BOX_LO) or np.any(ahead > BOX_HI):
            if np.linalg.norm(vel_l) > 1e-4:
                self.clutching = True
                self.resume_mode = "FINE" if mode == "SINGLE_AXIS" else mode
                d = vel_l / np.linalg.norm(vel_l)
                self.recentre = np.clip(PALM_HOME - 0.07 * d, BOX_LO + 0.01, BOX_HI - 0.01)
                self._start_gesture(3, t, "mode:CLUTCH")
                return self._record(t_ns, np.zeros(3), v)
        return self._record(t_ns, vel_l, v)

    def _record(self, t_ns: int, vel_l: np.ndarray, v: Seen, moving: bool = True
                ) -> np.ndarray:
        """Remember the EEF motion this hand motion will cause (the internal model)."""
        if moving and v.mode in ("COARSE", "FINE", "SINGLE_AXIS"):
            dt = 1.0 / 110.0
            dl = vel_l * dt
            if v.mode == "SINGLE_AXIS":
                k = int(np.argmax(np.abs(dl)))
                only = np.zeros(3)
                only[k] = dl[k]
                dl = only
            self.history.append((t_ns, v.s * (self.R @ dl)))
            if len(self.history) > 1000:  # no new view for a long time: forget the oldest
                self.history.popleft()
        return vel_l


@dataclass
class Plan:
    """The planner's wish for this frame."""

    target: np.ndarray | None
    mode: str = "COARSE"
    gesture: int = 0
    hold: bool = False
    active: bool = True


class TaskPlanner:
    """Subgoals of pick-and-place / peg-in-hole / reach from what the operator sees.

    Geometry a person judges by eye: the object rests with its centre at ``z_rest`` (so
    its top is at ``2 z_rest``) and is grasped 25 mm below its top; a goal named ``goal``
    (or ``hole``, whose ``z`` is the block's top) is where it goes; a task with targets
    but no object (``reach``) is a point to bring the TCP to.
    """

    def __init__(self, params: OperatorParams) -> None:
        self.p = params
        self.stage = "open"
        self.t_stage = 0.0
        self.z_rest: float | None = None
        self.offset = np.zeros(2)
        self.backoff_until = 0.0
        self.backoff_dir = np.zeros(3)
        self.backoffs = 0
        self.done_gestures: set[int] = set()

    def _to(self, stage: str, t: float) -> None:
        self.stage, self.t_stage = stage, t

    def _move(self, target: np.ndarray, pred: np.ndarray, tol: float, fine_radius: float,
              lateral_tol: float = 0.0015) -> tuple[Plan, bool]:
        err = target - pred
        dist = float(np.linalg.norm(err))
        lateral = float(np.linalg.norm(err[:2]))
        if dist > fine_radius:
            mode = "COARSE"
        elif lateral < lateral_tol and abs(err[2]) > 0.002:
            mode = "SINGLE_AXIS"
        else:
            mode = "FINE"
        return Plan(target, mode), dist < tol

    def step(self, t: float, v: Seen, pred: np.ndarray) -> Plan:
        """This frame's plan."""
        goal = v.goals.get("goal", v.goals.get("hole"))
        if not v.objects:
            if v.targets:
                target = np.asarray(next(iter(v.targets.values())), float)[:3]
                plan, _ = self._move(target, pred, 0.001, self.p.fine_radius_m)
                return plan
            return Plan(None, active=False)
        name, obj = next(iter(v.objects.items()))
        obj = np.asarray(obj, float)[:3]
        if self.z_rest is None:
            self.z_rest = float(obj[2])
        peg = goal is not None and "hole" in v.goals
        grasp_z = 2.0 * self.z_rest - 0.025
        hover = grasp_z + 0.07
        carry_z = max(hover, 0.20)
        fn = float(np.linalg.norm(v.force))
        if fn > self.p.react_force_n and t > self.backoff_until and self.stage not in (
                "close", "release"):
            # felt contact (vibration, force bars): back off along the force a moment
            self.backoff_until = t + 0.4
            self.backoff_dir = v.force / fn
            self.backoffs += 1
            if self.stage == "insert":
                self._to("lower", t)
        if t < self.backoff_until:
            return Plan(pred + 0.004 * self.backoff_dir, "FINE")
        st = self.stage
        if st == "open":
            if v.gripper > 0.075 or 8 in self.done_gestures:
                self._to("approach", t)
                return self.step(t, v, pred)
            return Plan(pred, "COARSE", gesture=8 if v.mode != "STANDBY" else 0, hold=True)
        if st == "approach":
            plan, ok = self._move(np.array([*obj[:2], hover]), pred, 0.003, 0.0)
            if ok:
                self._to("descend", t)
            return plan
        if st == "descend":
            plan, ok = self._move(np.array([*obj[:2], grasp_z]), pred, 0.0015, 0.010)
            if ok:
                self.done_gestures.discard(9)
                self._to("close", t)
            return plan
        if st == "close":
            if 9 in self.done_gestures or v.grasped:
                if v.grasped or t - self.t_stage > 3.0:
                    self.offset = v.eef[:2] - obj[:2]
                    self._to("lift", t)
                return Plan(pred, "FINE", hold=True)
            return Plan(pred, "FINE", gesture=9, hold=True)
        if goal is None:
            return Plan(pred, "COARSE", hold=True)
        goal = np.asarray(goal, float)
        if st == "lift":
            plan, ok = self._move(np.array([*pred[:2], carry_z]), pred, 0.006, 0.0)
            if ok:
                self._to("carry", t)
            return plan
        if v.grasped:
            self.offset = v.eef[:2] - obj[:2]  # follow any slip in the hand
        xy = goal[:2] + self.offset
        if st == "carry":
            plan, ok = self._move(np.array([*xy, carry_z]), pred, 0.003, 0.0)
            if ok:
                self._to("lower" if peg else "place", t)
            return plan
        # height of the object above its rest height; targets from the same (seen) instant
        bottom = float(obj[2]) - self.z_rest
        if st == "lower":  # peg: its bottom 4 mm above the hole's mouth, aligned
            z = v.eef[2] + (float(goal[2]) + 0.004) - bottom
            plan, ok = self._move(np.array([*xy, z]), pred, 0.0006, 0.010, lateral_tol=0.0004)
            if ok:
                self._to("insert", t)
            return plan
        if st == "insert":
            mouth = float(goal[2])
            if bottom > mouth - 0.004:  # the tip is not in yet: fine, single axis, down
                return Plan(np.array([*xy, pred[2] - 0.01]), "SINGLE_AXIS")
            # the walls guide the peg now: push it home in COARSE, slowing as it arrives
            target = np.array([*xy, v.eef[2] - (bottom - (mouth - 0.034))])
            plan, _ = self._move(target, pred, 0.0, 0.0)
            return plan
        if st == "place":
            target = np.array([*xy, v.eef[2] - (bottom - 0.002)])
            plan, ok = self._move(target, pred, 0.0015, 0.010)
            if abs(bottom - 0.002) < 0.0015:
                self.done_gestures.discard(8)
                self._to("release", t)
            return plan
        if st == "release":
            if 8 in self.done_gestures:
                if t - self.t_stage > 0.8:
                    self._to("retreat", t)
                return Plan(pred, "FINE", hold=True)
            return Plan(pred, "FINE", gesture=8, hold=True)
        if st == "retreat":
            plan, ok = self._move(np.array([*pred[:2], carry_z]), pred, 0.01, 0.0)
            if ok:
                self._to("done", t)
            return plan
        return Plan(pred, "COARSE", hold=True)
