"""The simulated Leap operator's task logic: subgoals from what it sees (DESIGN.md §11).

Approach above the object in COARSE, FINE near it, single-axis descent, close the gripper,
lift and carry in COARSE, lower with FINE and single axis, open, retreat. The geometry comes
from the task's view: ``targets`` named ``grasp`` / ``place`` (TCP positions in ``B``) when
the task gives them, else the first object's position and the first goal's centre. Pure;
no random draws.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from console import Mode
from teleop_leap.hand import Gesture

if TYPE_CHECKING:
    from teleop_leap.operator import OperatorParams, Seen


SEARCH_AFTER_S = 0.3
"""Time resting on the block before the operator starts searching for the hole (s)."""
SEARCH_PRESS_M = 0.0005
"""How far below the block's top the operator aims the peg's bottom while searching: a
light push that keeps the contact (m)."""
SEARCH_PITCH_M = 0.00015
SEARCH_SPEED_M_S = 0.003
SEARCH_MAX_M = 0.006


def spiral(t: float) -> np.ndarray:
    """Offset (m) at ``t`` (s) along an Archimedean spiral of pitch ``SEARCH_PITCH_M``
    travelled at about ``SEARCH_SPEED_M_S``, restarting beyond ``SEARCH_MAX_M``: it passes
    within half a pitch (0.075 mm) of every point of the disc, inside the 0.08 mm clearance."""
    a = SEARCH_PITCH_M / (2 * np.pi)
    # arc length of r = a φ is ≈ a φ² / 2: φ(t) = sqrt(2 v t / a)
    phi = float(np.sqrt(2 * SEARCH_SPEED_M_S * max(t, 0.0) / a))
    phi_max = SEARCH_MAX_M / a
    phi = phi % phi_max
    return a * phi * np.array([np.cos(phi), np.sin(phi)])


@dataclass
class Plan:
    """The planner's wish for this frame."""

    target: np.ndarray | None
    mode: Mode = Mode.COARSE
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
        self.search_s = 0.0
        """Time spent searching for the hole so far (s)."""
        self._search_prev: float | None = None

    def _to(self, stage: str, t: float) -> None:
        self.stage, self.t_stage = stage, t

    def _move(self, target: np.ndarray, pred: np.ndarray, tol: float, fine_radius: float,
              lateral_tol: float = 0.0015) -> tuple[Plan, bool]:
        err = target - pred
        dist = float(np.linalg.norm(err))
        lateral = float(np.linalg.norm(err[:2]))
        if dist > fine_radius:
            mode = Mode.COARSE
        elif lateral < lateral_tol and abs(err[2]) > 0.002:
            mode = Mode.SINGLE_AXIS
        else:
            mode = Mode.FINE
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
            if self.stage == "insert" and self._search_prev is None:
                self._to("lower", t)
        if t < self.backoff_until:
            return Plan(pred + 0.004 * self.backoff_dir, Mode.FINE)
        st = self.stage
        if st == "open":
            if v.gripper > 0.075 or Gesture.OPEN_GRIPPER in self.done_gestures:
                self._to("approach", t)
                return self.step(t, v, pred)
            return Plan(pred, Mode.COARSE, hold=True,
                        gesture=Gesture.OPEN_GRIPPER if v.mode is not Mode.STANDBY else 0)
        if st == "approach":
            plan, ok = self._move(np.array([*obj[:2], hover]), pred, 0.003, 0.0)
            if ok:
                self._to("descend", t)
            return plan
        if st == "descend":
            plan, ok = self._move(np.array([*obj[:2], grasp_z]), pred, 0.0015, 0.010)
            if ok:
                self.done_gestures.discard(Gesture.CLOSE_GRIPPER)
                self._to("close", t)
            return plan
        if st == "close":
            if Gesture.CLOSE_GRIPPER in self.done_gestures or v.grasped:
                if v.grasped or t - self.t_stage > 3.0:
                    self.offset = v.eef[:2] - obj[:2]
                    self._to("lift", t)
                return Plan(pred, Mode.FINE, hold=True)
            return Plan(pred, Mode.FINE, gesture=Gesture.CLOSE_GRIPPER, hold=True)
        if goal is None:
            return Plan(pred, Mode.COARSE, hold=True)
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
            if bottom > mouth - 0.004 and (self._search_prev is not None or (
                    t - self.t_stage > SEARCH_AFTER_S and fn > 1.0)):
                # resting on the block beside the hole: the paper's compliant search, a
                # horizontal spiral keeping contact until the force drops (the peg falls in)
                # (the spiral goes on where it was after a back-off)
                if self._search_prev is not None:
                    self.search_s += min(t - self._search_prev, 0.05)
                self._search_prev = t
                z = v.eef[2] - (bottom - (mouth - SEARCH_PRESS_M))  # the peg's bottom pressed
                return Plan(np.array([*(xy + spiral(self.search_s)), z]), Mode.FINE)
            self._search_prev = None
            if bottom > mouth - 0.004:  # the tip is not in yet: fine, single axis, down
                return Plan(np.array([*xy, pred[2] - 0.01]), Mode.SINGLE_AXIS)
            # the walls guide the peg now: push it home in COARSE, slowing as it arrives
            target = np.array([*xy, v.eef[2] - (bottom - (mouth - 0.034))])
            plan, _ = self._move(target, pred, 0.0, 0.0)
            return plan
        if st == "place":
            target = np.array([*xy, v.eef[2] - (bottom - 0.002)])
            plan, ok = self._move(target, pred, 0.0015, 0.010)
            if abs(bottom - 0.002) < 0.0015:
                self.done_gestures.discard(Gesture.OPEN_GRIPPER)
                self._to("release", t)
            return plan
        if st == "release":
            if Gesture.OPEN_GRIPPER in self.done_gestures:
                if t - self.t_stage > 0.8:
                    self._to("retreat", t)
                return Plan(pred, Mode.FINE, hold=True)
            return Plan(pred, Mode.FINE, gesture=Gesture.OPEN_GRIPPER, hold=True)
        if st == "retreat":
            plan, ok = self._move(np.array([*pred[:2], carry_z]), pred, 0.01, 0.0)
            if ok:
                self._to("done", t)
            return plan
        return Plan(pred, Mode.COARSE, hold=True)
