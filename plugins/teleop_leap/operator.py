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

Task logic: ``planner.TaskPlanner`` (what to aim at, in which mode, which gripper gesture).

Everything is computed from the frame times and the seeded generator: deterministic.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass, field

import numpy as np

from console import Mode
from teleop_leap import hand as H
from teleop_leap.hand import Gesture
from teleop_leap.planner import Plan, TaskPlanner
from teleop_leap.protocol import Hand, HandFrame

__all__ = ["OperatorParams", "Perception", "Plan", "Seen", "SimOperator", "TaskPlanner"]

R_BL_DEFAULT = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
PALM_HOME = np.array([0.0, 0.22, 0.0])
"""Where the right palm rests over the sensor (m, ``L``)."""
BOX_LO = np.array([-0.10, 0.12, -0.09])
BOX_HI = np.array([0.10, 0.34, 0.09])
"""The comfortable part of the sensor's range (m, ``L``); leaving it means clutching."""
LEFT_PALM = np.array([-0.05, 0.25, 0.02])
MOTION_MODES = frozenset({Mode.COARSE, Mode.FINE, Mode.SINGLE_AXIS, Mode.ROTATION})
TRACKED_MODES = frozenset({Mode.COARSE, Mode.FINE, Mode.SINGLE_AXIS})
"""Modes in which the operator's hand motion moves the EEF (its internal model)."""
GESTURE_HOLD_MAX_S = 2.5
"""A gesture that has not taken effect by then is relaxed and tried again (s)."""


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
    mode: Mode
    s: float
    force: np.ndarray
    grasped: bool
    objects: dict
    goals: dict
    targets: dict
    phase: str
    safety: str


class Perception:
    """Where a person judges the scene's things to be, by eye: never the exact poses.

    Each thing (an object, a goal, a target; a target named ``grasp`` shares the first
    object's error, ``place`` the first goal's) is seen with an error drawn once per
    trial and kept (a person misjudges a position consistently, not afresh every frame):
    ``depth_sd_m`` along the viewing direction (B's x: the operator faces the robot) and
    ``lateral_sd_m`` across it. The defaults come from human acuity, not from the papers:
    depth ``D² η / b`` with a 1 m viewing distance ``D``, stereoacuity ``η`` ≈ 20 arcsec
    and ``b`` = 65 mm between the eyes (1.5 mm; Howard & Rogers, *Seeing in Depth*, 2002);
    across, twice a 10 arcsec vernier acuity at 1 m (0.1 mm). A thing under
    the gripper (within ``occlusion_m`` horizontally, below it) is hidden: its last
    judged position is kept. The EEF itself is seen as it is.
    """

    def __init__(self, rng: np.random.Generator, depth_sd_m: float = 0.0015,
                 lateral_sd_m: float = 0.0001, occlusion_m: float = 0.03) -> None:
        self.rng = rng
        self.sd = np.array([depth_sd_m, lateral_sd_m, lateral_sd_m])
        self.occlusion_m = occlusion_m
        self.error: dict[str, np.ndarray] = {}
        self.last: dict[str, np.ndarray] = {}

    def new_trial(self) -> None:
        """A new scene: judge everything afresh."""
        self.error.clear()
        self.last.clear()

    def _error(self, key: str) -> np.ndarray:
        if key not in self.error:
            self.error[key] = self.sd * self.rng.standard_normal(3)
        return self.error[key]

    def judge(self, key: str, value: np.ndarray, eef: np.ndarray, hideable: bool = True
              ) -> np.ndarray:
        """``value`` (position first, m, in B; further components kept) as judged."""
        value = np.asarray(value, float)
        if hideable and key in self.last and float(np.linalg.norm(
                value[:2] - eef[:2])) < self.occlusion_m and float(value[2]) < float(eef[2]):
            return self.last[key]
        out = value.copy()
        out[:3] = value[:3] + self._error(key)
        self.last[key] = out
        return out

    def scene(self, eef: np.ndarray, grasped: bool, objects: dict, goals: dict,
              targets: dict) -> tuple[dict, dict, dict]:
        """Objects, goals and targets as judged (dicts of arrays); a grasped object is in
        plain sight (it hangs below the gripper)."""
        share = {"grasp": next(iter(objects), ""), "place": next(iter(goals), "")}
        seen_t = {}
        for k, v in targets.items():
            v = np.asarray(v, float).copy()
            v[:3] += self._error(share.get(k) or k)
            seen_t[k] = v
        return ({k: self.judge(k, v, eef, not grasped) for k, v in objects.items()},
                {k: self.judge(k, v, eef) for k, v in goals.items()}, seen_t)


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
        # the right hand's shape and flexion are drawn and not used (only its palm is
        # tracked): the draws keep every seed's later ones where they were
        H.hand_shape(params.hand_length_m, "right", rng)
        H.formed_pose(style, H.REST, rng)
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
        self.gesture_goal: Mode | str = ""
        """What shows a gesture took: a mode, ``"gripper:open"`` / ``"gripper:closed"``,
        or ``"held"`` (the single-axis gesture, held while wanted)."""
        self.clutching = False
        self.recentre: np.ndarray | None = None
        self.aim: np.ndarray | None = None
        self.resume_mode = Mode.COARSE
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
        self.resume_mode = Mode.COARSE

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

    def _start_gesture(self, label: int, t: float, goal: Mode | str) -> None:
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
        if isinstance(g, Mode):
            ok = v.mode is g
        elif g == "gripper:closed":
            ok = v.grasped or v.gripper < 0.07
        elif g == "gripper:open":
            ok = v.gripper > 0.075
        if ok and g in ("gripper:closed", "gripper:open"):
            self.planner.done_gestures.add(self.gesture)
        return ok or held > GESTURE_HOLD_MAX_S  # it did not take: relax and try again

    def _decide(self, t: float, t_ns: int, v: Seen) -> np.ndarray:
        p = self.p
        pred = self._predicted_eef(t_ns, v)
        plan = self.planner.step(t, v, pred)
        self.aim = plan.target
        mode = v.mode
        # a gesture under way: keep forming / holding it, hands still otherwise
        single = Gesture.SINGLE_AXIS
        if self.gesture and self.gesture != single:
            if self._gesture_done(t, v):
                self._relax(t)
            return self._record(t_ns, np.zeros(3), v)
        if self.gesture == single and (plan.mode is not Mode.SINGLE_AXIS or mode not in (
                Mode.SINGLE_AXIS, Mode.FINE) or self.clutching or plan.gesture):
            self._relax(t)  # releasing the held gesture: SINGLE_AXIS_RELEASED
            return self._record(t_ns, np.zeros(3), v)
        if not self.left.settled(t) and self.gesture != single:
            return self._record(t_ns, np.zeros(3), v)
        if mode is Mode.STANDBY and v.safety not in ("FORCE_STOP", "ESTOP", "PLUGIN_FAULT"):
            if plan.active:
                self._start_gesture(Gesture.TASK_START, t, Mode.COARSE)
            return self._record(t_ns, np.zeros(3), v)
        if mode is Mode.REPRODUCTION:
            return self._record(t_ns, np.zeros(3), v)
        # clutching: re-centre the palm while the robot is held
        if mode is Mode.CLUTCH:
            if self.clutching and self.recentre is not None:
                err = self.recentre - self.palm
                if np.linalg.norm(err) < 0.01:
                    self.clutching = False
                    self._start_gesture(Gesture.CLUTCH, t, self.resume_mode)
                    return self._record(t_ns, np.zeros(3), v)
                vel = 3.0 * err
                n = float(np.linalg.norm(vel))
                return self._record(t_ns, vel * min(1.0, p.max_hand_speed / max(n, 1e-9)),
                                    v, moving=False)
            self._start_gesture(Gesture.CLUTCH, t, self.resume_mode)
            return self._record(t_ns, np.zeros(3), v)
        if plan.gesture:
            goals: dict[int, str] = {Gesture.OPEN_GRIPPER: "gripper:open",
                                     Gesture.CLOSE_GRIPPER: "gripper:closed"}
            goal = goals.get(plan.gesture, "")
            self._start_gesture(plan.gesture, t, goal)
            return self._record(t_ns, np.zeros(3), v)
        want = plan.mode
        if want is Mode.COARSE and mode is not Mode.COARSE:
            self._start_gesture(Gesture.COARSE, t, Mode.COARSE)
            return self._record(t_ns, np.zeros(3), v)
        if want in (Mode.FINE, Mode.SINGLE_AXIS) and mode is Mode.COARSE:
            self._start_gesture(Gesture.FINE, t, Mode.FINE)
            return self._record(t_ns, np.zeros(3), v)
        if want is Mode.SINGLE_AXIS and mode is Mode.FINE and self.gesture != single:
            self._start_gesture(single, t, "held")
            return self._record(t_ns, np.zeros(3), v)
        if want is Mode.SINGLE_AXIS and mode is not Mode.SINGLE_AXIS:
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
        if mode is Mode.SINGLE_AXIS:
            k = int(np.argmax(np.abs(vel_l)))
            only = np.zeros(3)
            only[k] = vel_l[k]
            vel_l = only
        # leaving the comfortable range: clutch and re-centre
        ahead = self.palm + vel_l * 0.15
        if np.any(ahead < BOX_LO) or np.any(ahead > BOX_HI):
            if np.linalg.norm(vel_l) > 1e-4:
                self.clutching = True
                self.resume_mode = Mode.FINE if mode is Mode.SINGLE_AXIS else mode
                d = vel_l / np.linalg.norm(vel_l)
                self.recentre = np.clip(PALM_HOME - 0.07 * d, BOX_LO + 0.01, BOX_HI - 0.01)
                self._start_gesture(Gesture.CLUTCH, t, Mode.CLUTCH)
                return self._record(t_ns, np.zeros(3), v)
        return self._record(t_ns, vel_l, v)

    def _record(self, t_ns: int, vel_l: np.ndarray, v: Seen, moving: bool = True
                ) -> np.ndarray:
        """Remember the EEF motion this hand motion will cause (the internal model)."""
        if moving and v.mode in TRACKED_MODES:
            dt = 1.0 / 110.0
            dl = vel_l * dt
            if v.mode is Mode.SINGLE_AXIS:
                k = int(np.argmax(np.abs(dl)))
                only = np.zeros(3)
                only[k] = dl[k]
                dl = only
            self.history.append((t_ns, v.s * (self.R @ dl)))
            if len(self.history) > 1000:  # no new view for a long time: forget the oldest
                self.history.popleft()
        return vel_l
