"""What the simulated IMU operator does in a task: one small planner per behaviour.

Each planner's ``step(op, dt)`` returns the joint rates (rad/s, 5) the person intends this
IMU period, given the operator ``op`` (``sim.SimOperator``: what it sees, late, and how it
moves through the scheme). Planners keep their progress across trials.

- ``pick-place``: approach, align, descend, close, lift, carry, lower [, realign, lower],
  open, retreat; the *object* is put over the goal, released only when it looks in place.
- ``circle``: ``circle_laps`` horizontal circles of ``circle_radius_m`` with the hand.
- ``heading``: a cross of hand strokes at each body heading of ``headings_deg``.
- ``reach``: drive the EEF to the view's first target. ``still``: nothing.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from console import Mode, ModeEvent

if TYPE_CHECKING:
    from teleop_imu.sim import SimOperator

ABOVE_M = 0.08
"""Height above a grasp or place point from which the hand goes straight down (m)."""


class Behaviour:
    """A planner: ``step`` gives the intended joint rates; ``turns``: whether the body
    wanders in heading meanwhile (the heading task turns it on purpose)."""

    name = "still"
    turns = True

    def new_trial(self) -> None:
        """A new trial's scene: forget the sub-task under way (progress kept otherwise)."""

    def step(self, op: SimOperator, dt: float) -> np.ndarray:
        return np.zeros(5)


class Still(Behaviour):
    """Does nothing (the arm still drifts and trembles)."""


class Reach(Behaviour):
    """Drive the EEF to the view's first target."""

    name = "reach"

    def step(self, op: SimOperator, dt: float) -> np.ndarray:
        view = op.seen[3]
        if view.targets:
            goal = np.asarray(next(iter(view.targets.values())), dtype=float)[:3]
            return op.drive(goal, dt)
        return np.zeros(5)


class PickPlace(Behaviour):
    """Pick the object seen and place it on the goal, judged by eye (see the module)."""

    name = "pick-place"

    def __init__(self) -> None:
        self.sub = ""
        self.sub_t = 0.0
        self._grasp_at = np.zeros(3)
        self._lift_from = np.zeros(3)
        self._retreat_from = np.zeros(3)

    def new_trial(self) -> None:
        self.sub = ""

    def _next(self, op: SimOperator, sub: str) -> None:
        self.sub, self.sub_t = sub, op.elapsed

    def step(self, op: SimOperator, dt: float) -> np.ndarray:
        view = op.seen[3]
        if not view.objects or not view.goals:
            return np.zeros(5)
        obj = np.asarray(next(iter(view.objects.values())), dtype=float)[:3]
        goal = np.asarray(view.goals.get("goal", next(iter(view.goals.values()))), dtype=float)
        targets = {k: np.asarray(v, dtype=float)[:3] for k, v in view.targets.items()}
        tol = op.person.opts["align_tol_m"]
        if not self.sub:
            self.sub, self.sub_t = "approach", op.elapsed
        above = ABOVE_M
        grasp = targets.get("grasp", obj)
        seen_eef = op.seen[1]
        sub = self.sub
        if sub == "approach":
            target = grasp + [0.0, 0.0, above]
            if op.settled(target, 3 * tol):
                self._next(op, "align")
            return op.drive(target, dt)
        if sub == "align":
            target = grasp + [0.0, 0.0, above]
            if op.settled(target, tol):
                self._next(op, "descend")
            return op.drive(target, dt)
        felt = float(np.linalg.norm(view.force)) > op.person.opts["contact_n"]
        if sub == "descend":
            if op.settled(grasp, tol) or (felt and seen_eef[2] < grasp[2] + 0.02):
                self._grasp_at = grasp.copy()
                op.press(ModeEvent.GRIPPER_CLOSE)
                self._next(op, "close")
            return op.drive(grasp, dt, careful=True)
        if sub == "close":
            if view.grasped or op.elapsed - self.sub_t > 1.0:
                self._lift_from = seen_eef.copy()
                self._next(op, "lift")
            return np.zeros(5)
        # a person puts the *object* over the goal: aim the TCP at the goal plus the offset
        # between the TCP and the object they see in the gripper
        held = (seen_eef[:2] - obj[:2]) if sub in ("carry", "lower", "realign") \
            else np.zeros(2)
        place = np.array([goal[0] + held[0], goal[1] + held[1], self._grasp_at[2] + 0.004])
        if "place" in targets:
            place = targets["place"]
        if sub == "lift":
            target = self._lift_from + [0.0, 0.0, above]
            if op.settled(target, 3 * tol):
                self._next(op, "carry")
            return op.drive(target, dt)
        if sub == "carry":
            target = place + [0.0, 0.0, above]
            if op.settled(target, 3 * tol):
                self._next(op, "lower")
            return op.drive(target, dt)
        if sub == "lower":
            down = felt and seen_eef[2] < place[2] + 0.02
            if op.settled(place, tol) or (down and op.settled_xy(place, tol)):
                op.press(ModeEvent.GRIPPER_OPEN)
                self._next(op, "release")
            elif down:   # set down visibly off the goal: lift a little and re-align first
                self._next(op, "realign")
            return op.drive(place, dt, careful=True)
        if sub == "realign":
            if op.settled_xy(place, tol):
                self._next(op, "lower")
            return op.drive(place + [0.0, 0.0, 0.01], dt, careful=True)
        if sub == "release":
            if op.elapsed - self.sub_t > 0.8:
                self._retreat_from = seen_eef.copy()
                self._next(op, "retreat")
            return np.zeros(5)
        if sub == "retreat":
            return op.drive(self._retreat_from + [0.0, 0.0, above], dt)
        return np.zeros(5)


class Circle(Behaviour):
    """Horizontal circles with the real hand, in the body frame, open loop on the robot."""

    name = "circle"

    def __init__(self) -> None:
        self.p0: np.ndarray | None = None
        self.script_t = 0.0
        self._phi = 0.0

    def step(self, op: SimOperator, dt: float) -> np.ndarray:
        if op.mode() is not Mode.COARSE:
            return np.zeros(5)
        if self.p0 is None:
            self.p0 = op.person.hand_fbf()
            self.script_t = 0.0
        opts = op.person.opts
        r, period = opts["circle_radius_m"], opts["circle_period_s"]
        total = period * opts["circle_laps"]
        self.script_t += dt
        t = min(self.script_t, total)
        w = 2 * np.pi / period
        # ease in/out over the first/last quarter lap so the hand starts and stops at rest
        ramp = min(1.0, t / (period / 4), max(0.0, (total - t) / (period / 4)))
        phase_rate = w * ramp
        self._phi += phase_rate * dt
        phi = self._phi
        c = self.p0 - np.array([r, 0.0, 0.0])
        p = c + r * np.array([math.cos(phi), math.sin(phi), 0.0])
        v = r * phase_rate * np.array([-math.sin(phi), math.cos(phi), 0.0])
        return op.hand_path(p, v)


STROKES = (np.array([1.0, 0, 0]), np.array([-1.0, 0, 0]), np.array([0, 1.0, 0]),
           np.array([0, -1.0, 0]))
"""The cross's stroke directions in ``FBf``: forward, back, left, right."""


class Heading(Behaviour):
    """A cross (forward, back, left, right strokes, out and back) at each body heading."""

    name = "heading"
    turns = False

    def __init__(self) -> None:
        self.p0: np.ndarray | None = None
        self.script_t = 0.0
        self.k = 0
        """Index of the heading whose cross is under way (all done at ``len(headings)``)."""

    def step(self, op: SimOperator, dt: float) -> np.ndarray:
        person, opts = op.person, op.person.opts
        headings = tuple(opts["headings_deg"])
        if self.k >= len(headings):
            return np.zeros(5)
        if self.p0 is None:
            self.p0 = person.hand_fbf()
            self.script_t = -1.0
        person.psi_target = person.psi_home + math.radians(headings[self.k])
        if abs(person.psi_target - person.psi) > 1e-3:
            self.script_t = -0.5
            return op.hand_path(self.p0, np.zeros(3))
        self.script_t += dt
        if self.script_t < 0:
            return op.hand_path(self.p0, np.zeros(3))
        d = opts["cross_m"]
        stroke = opts["stroke_s"]
        k = int(self.script_t // stroke)
        if k >= 2 * len(STROKES):
            self.k += 1
            self.script_t = -1.0
            return op.hand_path(self.p0, np.zeros(3))
        u = (self.script_t - k * stroke) / stroke
        out = k % 2 == 0
        s = 0.5 * (1 - math.cos(math.pi * u))
        ds = 0.5 * math.pi * math.sin(math.pi * u) / stroke
        direc = STROKES[k // 2]
        amount = s if out else 1.0 - s
        rate = ds if out else -ds
        return op.hand_path(self.p0 + d * amount * direc, d * rate * direc)


PLANNERS: dict[str, type[Behaviour]] = {
    cls.name: cls for cls in (PickPlace, Circle, Heading, Reach, Still)}
"""Behaviour name -> planner class."""
