"""Simulated operators ``oracle`` and ``oracle-sloppy``: EEF motion for the ``passthrough`` mapper.

They see only the task's ``TaskView`` (what a person at the table sees) and emit samples
of kind ``"eef"`` with values ``{"twist": (6,) [ω, v] at the TCP in B (rad/s, m/s),
"gripper": (1,) closure 0 open .. 1 closed}``; a sample carries ``ModeEvent.START``
whenever the console shows STANDBY (the first sample, and after every trial restart);
a view with a new trial number starts a new plan.

The plan is picked from what the view shows:
- an object and a goal circle (``pick-place``): approach above the object, descend, close,
  lift, carry over the goal (correcting for where the object sits in the hand), lower it
  until it is just above the table, open, retreat; when the view shows the object is not
  in the hand for 0.3 s after the grasp (missed or dropped), it opens and tries again;
- a peg and a hole (``peg-in-hole``): the same, then a slow insertion, backing off and
  re-centring when the felt force exceeds ``back_off_n`` (each jam halves the aim error);
- a ``circle`` goal: go to its start point and trace it at constant tangential speed;
- a ``next`` target (``heading``) or a ``goal`` target (``reach``): straight-line moves.

Motion: ``v = clip(k (p* − p), v_max)`` toward the current subgoal, angular velocity
zero (the tool keeps its orientation). ``oracle-sloppy`` is the same person with a seeded
visual delay, a first-order hand lag (overshoot with the delay), physiological tremor
(8–12 Hz) and speed-dependent noise, and a seeded aiming error at the grasp and at the
place, and a seeded approach height (sometimes too low, so a finger sweeps into the
object on the way) — so touch and boundary violations happen on some seeds. Everything is computed
from ``now_ns`` and the session's seeded generators: headless runs are deterministic.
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
    SampleBounds,
    SourceHealth,
    TaskView,
)

MAX_HAND_SPEED = 10.0
"""No person's hand moves faster (m/s; Olympic boxers' punches average 9.1 m/s, Walilko,
Viano & Bir 2005); the simulated operators' twists are hand motion (rad/s alike)."""

OBJECT_HALF_HEIGHT = {"cylinder": 0.04, "peg": 0.05}
GRASP_ABOVE_CENTER = {"cylinder": 0.0, "peg": 0.025}
"""Where the oracle grasps, above the object's centre (m): pads centred on the cylinder,
on the upper half of the peg so the fingers clear the hole block."""
CLOSED_WIDTH = {"cylinder": 0.04, "peg": 0.02}


def _norm(v: np.ndarray) -> float:
    """Euclidean norm of a vector (what ``np.linalg.norm`` computes, at a tenth the cost)."""
    return math.sqrt(float(v.dot(v)))


def _clip(v: np.ndarray, vmax: float) -> np.ndarray:
    n = _norm(v)
    return v * (vmax / n) if n > vmax else v


class _Plan:
    """One trial's subgoal sequence; ``step`` returns (linear velocity (3,), closure)."""

    def __init__(self, source: OracleSource, rng: np.random.Generator) -> None:
        self.src = source
        self.opts = source.opts
        self.stage = "start"
        self.t_stage = 0.0
        self.grip = 0.0
        self.z_rest: float | None = None
        self.offset = np.zeros(2)  # TCP - object, measured once grasped (m)
        sloppy = source.sloppy
        self.grasp_aim = rng.normal(0.0, self.opts["aim_error"], 2) if sloppy else np.zeros(2)
        self.place_aim = rng.normal(0.0, self.opts["aim_error"], 2) if sloppy else np.zeros(2)
        # a sloppy person does not always lift high enough before coming over the object
        self.hover = self.opts["hover"] * (rng.uniform(0.2, 1.0) if sloppy else 1.0)
        self.theta = 0.0
        self.backoffs = 0
        self.aim: np.ndarray | None = None
        self.lost = 0.0
        self.retries = 0
        self.dt = 0.0

    def _go(self, p: np.ndarray, target: np.ndarray, vmax: float) -> np.ndarray:
        return _clip(self.opts["gain"] * (target - p), vmax)

    def _next(self, stage: str) -> None:
        self.stage, self.t_stage = stage, 0.0

    def step(self, view: TaskView, dt: float) -> tuple[np.ndarray, float]:
        self.t_stage += dt
        self.dt = dt
        objs = view.objects
        if "cylinder" in objs and "goal" in view.goals:
            return self._pick(view, "cylinder", view.goals["goal"][:2]), self.grip
        if "peg" in objs and "hole" in view.goals:
            return self._pick(view, "peg", view.goals["hole"][:2]), self.grip
        if "circle" in view.goals and "start" in view.targets:
            return self._circle(view, dt), self.grip
        for key in ("next", "goal"):
            if key in view.targets:
                # a careful person finishes the stroke it is on before taking the next one
                if self.aim is None or _norm(view.eef - self.aim) < \
                        self.opts["precision"]:
                    self.aim = np.asarray(view.targets[key], float).copy()
                return self._go(view.eef, self.aim, self.opts["speed"] * 0.6), self.grip
        return np.zeros(3), self.grip

    # ------------------------------------------------------------ pick / place / insert
    def _pick(self, view: TaskView, name: str, goal_xy: np.ndarray) -> np.ndarray:
        o = self.opts
        p = view.eef
        obj = view.objects[name]
        fast, slow = o["speed"], o["speed"] * 0.4
        if self.z_rest is None:
            self.z_rest = float(obj[2])
        grasp_z = self.z_rest + GRASP_ABOVE_CENTER[name]
        hover = grasp_z + self.hover
        carry_z = max(hover, 0.20)
        st = self.stage
        if st in ("lift", "carry", "place", "lower", "insert", "backoff"):
            # the object is not in the hand (missed or dropped): open and try again
            self.lost = 0.0 if view.grasped else self.lost + self.dt
            if self.lost > 0.3:
                self.grip, self.lost, self.retries = 0.0, 0.0, self.retries + 1
                self._next("regrasp")
                st = self.stage
        if st == "regrasp":  # up and clear before approaching again
            self.grip = 0.0
            target = np.array([p[0], p[1], carry_z])
            if abs(carry_z - p[2]) < 2 * o["precision"] and self.t_stage > 0.3:
                self._next("approach")
            return self._go(p, target, slow)
        if st == "start":
            self.grip = 0.0
            self._next("approach")
            st = self.stage
        if st == "approach":
            target = np.array([*(obj[:2] + self.grasp_aim), hover])
            if _norm(target - p) < 2 * o["precision"]:
                self._next("descend")
            return self._go(p, target, fast)
        if st == "descend":
            target = np.array([*(obj[:2] + self.grasp_aim), grasp_z])
            if _norm(target - p) < o["precision"]:
                self._next("grasp")
            return self._go(p, target, slow)
        if st == "grasp":
            self.grip = 1.0
            closed = view.gripper <= CLOSED_WIDTH[name] + 0.004
            if (view.grasped or closed) and self.t_stage > 0.5:
                self.offset = p[:2] - obj[:2]
                self._next("lift")
            return np.zeros(3)
        if st == "lift":
            target = np.array([p[0], p[1], carry_z])
            if abs(carry_z - p[2]) < 2 * o["precision"]:
                self._next("carry")
            return self._go(p, target, fast)
        if st == "carry":
            self.offset = p[:2] - obj[:2]  # follow any slip in the hand
            target = np.array([*(goal_xy + self.offset + self.place_aim), carry_z])
            if _norm(target - p) < o["precision"]:
                self._next("place" if name == "cylinder" else "lower")
            return self._go(p, target, fast)
        if st == "lower":  # peg: to just above the hole's mouth
            xy = goal_xy + (p[:2] - obj[:2]) + self.place_aim
            mouth = view.goals["hole"][2]
            z = p[2] + (mouth + 0.008) - (float(obj[2]) - OBJECT_HALF_HEIGHT[name])
            target = np.array([*xy, z])
            if _norm(target - p) < 0.001:
                self._next("insert")
            return self._go(p, target, slow)
        if st == "insert":
            xy = goal_xy + (p[:2] - obj[:2]) + self.place_aim
            fz = float(view.force[2])
            if fz > o["back_off_n"] and self.backoffs < 20:
                self.backoffs += 1
                self.place_aim = 0.5 * self.place_aim  # felt the jam: aim more carefully
                self._next("backoff")
                return np.zeros(3)
            v = self._go(p, np.array([*xy, p[2]]), slow)
            v[2] = -o["insert_speed"]
            return v
        if st == "backoff":
            v = np.array([0.0, 0.0, o["insert_speed"]])
            if self.t_stage > 0.2:
                self._next("lower")
            return v
        if st == "place":
            xy = goal_xy + (p[:2] - obj[:2]) + self.place_aim
            bottom = float(obj[2]) - (self.z_rest or 0.0)  # height of the object above rest
            target = np.array([*xy, p[2] - (bottom - 0.002)])
            if abs(bottom - 0.002) < o["precision"]:
                self._next("release")
            return self._go(p, target, slow)
        if st == "release":
            self.grip = 0.0
            if self.t_stage > 0.6:
                self._next("retreat")
            return np.zeros(3)
        if st == "retreat":
            target = np.array([p[0], p[1], carry_z])
            if abs(carry_z - p[2]) < 0.005:
                self._next("done")
            return self._go(p, target, slow)
        return np.zeros(3)

    # ------------------------------------------------------------ circle
    def _circle(self, view: TaskView, dt: float) -> np.ndarray:
        o = self.opts
        p = view.eef
        c = view.targets["center"]
        start = view.targets["start"]
        r = _norm(start - c)
        u = (start - c) / r
        w = view.targets["quarter"] - c
        w = w / _norm(w)
        if self.stage == "start":
            if _norm(start - p) < 0.002:
                self._next("trace")
            return self._go(p, start, o["speed"] * 0.6)
        if self.stage == "trace":
            speed = o["speed"] * 0.5
            self.theta += speed / r * dt
            ref = c + r * (math.cos(self.theta) * u + math.sin(self.theta) * w)
            tangent = speed * (-math.sin(self.theta) * u + math.cos(self.theta) * w)
            return tangent + o["gain"] * (ref - p)
        return np.zeros(3)


class OracleSource(InputSource):
    """A perfect operator: sees the task view, plans the task, outputs EEF twists."""

    name = "oracle"
    description = "simulated perfect operator: plans the task from its view, emits EEF twists"
    kind = "eef"
    bounds = SampleBounds(ranges={"twist": (-MAX_HAND_SPEED, MAX_HAND_SPEED),
                                  "gripper": (0.0, 1.0)},
                          shapes={"twist": (6,), "gripper": (1,)})
    sloppy = False
    options = (
        Option("rate_hz", "float", 100.0, "sample rate (Hz)", min=1.0, max=2000.0),
        Option("speed", "float", 0.15, "top hand speed (m/s)", min=0.01, max=1.0),
        Option("gain", "float", 6.0, "proportional gain toward the subgoal (1/s)", min=0.1,
               max=50.0),
        Option("hover", "float", 0.08, "approach height above the grasp point (m)",
               min=0.02, max=0.3),
        Option("insert_speed", "float", 0.015, "peg insertion speed (m/s)", min=0.001,
               max=0.1),
        Option("back_off_n", "float", 15.0, "insertion force that makes it back off (N)",
               min=1.0, max=100.0),
        Option("precision", "float", 0.0015, "how close it must see the TCP to a subgoal (m)",
               min=0.0002, max=0.02),
        Option("delay_s", "float", 0.0, "visual delay (s)", min=0.0, max=1.0),
        Option("aim_error", "float", 0.0, "std of the aiming error at grasp and place (m)",
               min=0.0, max=0.05),
        Option("lag_s", "float", 0.0, "hand lag time constant (s)", min=0.0, max=1.0),
        Option("tremor", "float", 0.0, "tremor velocity amplitude (m/s)", min=0.0, max=0.2),
        Option("noise", "float", 0.0, "speed-dependent noise (fraction of speed)", min=0.0,
               max=1.0),
    )

    def __init__(self, options=None, context=None) -> None:
        super().__init__(options, context)
        self._period_ns = int(round(1e9 / self.opts["rate_hz"]))
        self._opened = False
        self._reset_all()

    def _reset_all(self) -> None:
        self._rng = self.context.rng("oracle")
        self._views: collections.deque[TaskView] = collections.deque()
        self._plan: _Plan | None = None
        self._trial: int | None = None  # the trial number of the last view
        self._next_ns: int | None = None
        self._last_ns: int | None = None
        self._last_sample_ns: int | None = None
        self._last_start_ns = -(10**18)
        self._v = np.zeros(3)
        self._count = 0
        self._tremor_f = 8.0 + 4.0 * self._rng.uniform()
        self._tremor_phase = self._rng.uniform(0, 2 * math.pi, 3)
        spread = (0.75 + 0.5 * self._rng.uniform()) if self.sloppy else 1.0
        self._delay_ns = int(self.opts["delay_s"] * spread * 1e9)

    def open(self) -> None:
        """Nothing to connect (idempotent)."""
        self._opened = True

    def close(self) -> None:
        """Nothing to release (idempotent)."""
        self._opened = False

    def observe(self, state: RobotState, view: TaskView) -> None:
        """See the scene; a view of a new trial (its number changed) starts a new plan."""
        if self._trial is not None and view.trial != self._trial:
            self._views.clear()
            self._plan = None
        self._trial = view.trial
        self._views.append(view)
        horizon = self._delay_ns
        while len(self._views) > 1 and self._views[1].t_ns <= view.t_ns - horizon:
            self._views.popleft()

    def wants_view(self, now_ns: int) -> bool:
        """Every tick with a visual delay (the delayed view is picked from them all),
        otherwise only where ``read`` samples (it acts on the newest view alone)."""
        return self._delay_ns > 0 or self._next_ns is None or now_ns >= self._next_ns

    def _seen(self) -> TaskView | None:
        return self._views[0] if self._views else None

    def read(self, now_ns: int) -> Sample | None:
        """The newest EEF-motion sample at ``rate_hz`` (None between samples)."""
        if self._next_ns is not None and now_ns < self._next_ns:
            return None
        if self._last_ns is not None and now_ns < self._last_ns:
            self._next_ns = None  # clock restarted
        dt = 1.0 / self.opts["rate_hz"] if self._last_ns is None or now_ns <= self._last_ns \
            else (now_ns - self._last_ns) * 1e-9
        self._last_ns = now_ns
        self._next_ns = now_ns + self._period_ns
        view = self._seen()
        events: tuple[ModeEvent, ...] = ()
        show_mode = view.mode if view is not None else "STANDBY"
        if self._count == 0 or (show_mode == "STANDBY"
                                and now_ns - self._last_start_ns > 100_000_000):
            events = (ModeEvent.START,)
            self._last_start_ns = now_ns
        self._count += 1
        self._last_sample_ns = now_ns
        if view is None:
            return Sample(now_ns, self.context.role, "eef",
                          {"twist": np.zeros(6), "gripper": np.zeros(1)}, events)
        # positions in metres: their sum is finite exactly when every one is
        if not math.isfinite(sum(view.eef.tolist()) + sum(
                sum(np.ravel(o).tolist()) for o in view.objects.values())):
            return Sample(now_ns, self.context.role, "eef", {}, events, valid=False,
                          reason="the task view holds non-finite positions")
        if self._plan is None:
            self._plan = _Plan(self, self._rng)
        v, grip = self._plan.step(view, dt)
        v = self._humanise(v, now_ns, dt)
        twist = np.zeros(6)
        twist[3:] = v
        return Sample(now_ns, self.context.role, "eef",
                      {"twist": twist, "gripper": np.array([grip])}, events)

    def _humanise(self, v: np.ndarray, now_ns: int, dt: float) -> np.ndarray:
        """Hand lag, tremor and speed-dependent noise (all zero for the oracle)."""
        o = self.opts
        if o["lag_s"] > 0:
            a = min(1.0, dt / o["lag_s"])
            self._v = self._v + a * (v - self._v)
            v = self._v
        if o["tremor"] > 0:
            t = now_ns * 1e-9
            v = v + o["tremor"] * np.sin(2 * math.pi * self._tremor_f * t + self._tremor_phase)
        if o["noise"] > 0:
            v = v + o["noise"] * _norm(v) * self._rng.normal(0.0, 1.0, 3)
        return v

    def health(self, now_ns: int) -> SourceHealth:
        """Always connected; rate and age of the newest sample."""
        age = float("inf") if self._last_sample_ns is None else max(
            0.0, (now_ns - self._last_sample_ns) * 1e-9)
        return SourceHealth(self.context.role or self.name, self.opts["rate_hz"], age, 0,
                            True, "")


class SloppyOracleSource(OracleSource):
    """The oracle with a person's flaws: delay, lag (overshoot), tremor, noise, aim error."""

    name = "oracle-sloppy"
    description = "simulated sloppy operator: delay, overshoot, tremor, noise and aim error"
    sloppy = True
    options = tuple(
        Option(o.name, o.type, {"delay_s": 0.15, "aim_error": 0.006, "lag_s": 0.08,
                                "tremor": 0.004, "noise": 0.1, "gain": 3.0,
                                "speed": 0.2, "precision": 0.004}.get(o.name, o.default),
               o.doc, o.min, o.max, o.choices, o.length)
        for o in OracleSource.options)
