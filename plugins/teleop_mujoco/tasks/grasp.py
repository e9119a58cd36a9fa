"""The grasp tasks (DESIGN.md §12): ``pick-place`` and ``peg-in-hole``.

Tasks score from ``RobotState`` (object poses, contacts, wrench, gripper opening) as the
``mujoco`` backend documents them; ``view()`` shows what a person at the table sees
(object and area positions, whether the gripper visibly holds the object). A state
without the task's objects (``kinematic``, ``point``) never crashes a task: it simply
cannot progress. Geometry (m) matches ``assets/scene.xml``.

Definitions (pick-place, after the CWR paper's Table 6):
- *first motion*: the TCP has moved more than 1 mm from where the trial started.
- *gripper open*: opening wider than the object plus ``open_margin`` and not closing
  (the opening has not shrunk within the last 50 ms), so the fingers closing on the
  object are part of the grasp, not a touch.
- *picking touch violation*: a robot–object contact episode while the gripper is open,
  before the first grasp; contacts separated by less than ``touch_gap_s`` are one episode.
- *grasp*: robot–object contact with the gripper closed on the object (opening within
  [width − 10 mm, width + ``open_margin``]: the fingers stopped on it, not shut empty).
- *at rest*: object speed below ``rest_speed`` for ``rest_time_s`` with no robot contact.
- *boundary violation* ("Out"): after the grasp, the object at rest is not upright
  (tilt > 10°) or its footprint is not fully inside the goal circle,
  ``|p_xy − g_xy| + r_obj > r_goal``.
- *total time*: first motion to the moment the released object came to rest.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from console import (
    ModeEvent,
    Option,
    RobotState,
    SafetyStatus,
    TaskSetup,
    TaskStatus,
    TaskView,
    TrialResult,
)
from teleop_mujoco.tasks.scoring import Scored

CYLINDER_R = 0.02
CYLINDER_H = 0.08
PEG_HALF = 0.01
PEG_H = 0.10
HOLE_HALF = 0.011
HOLE_DEPTH = 0.04
CLEARANCE_M = HOLE_HALF - PEG_HALF
"""Peg-in-hole clearance per side (m): a 20 mm square peg in a 22 mm square hole."""
UPRIGHT_COS = math.cos(math.radians(10.0))


def _tilt_cos(quat: np.ndarray) -> float:
    """z-component of the body z axis for a unit quaternion ``[w, x, y, z]``."""
    _, x, y, _ = quat.tolist()
    return 1.0 - 2.0 * (x * x + y * y)

class Grasping(Scored):
    """Touch episodes, grasp detection and rest detection for one object."""

    obj_name = ""
    obj_width = 0.0

    def _reset_grasp(self) -> None:
        self._reset_common()
        self.touches = 0
        self._touching = False
        self._last_touch_t = -(10**18)
        self._last_closing_t = -(10**18)
        self._prev_opening: float | None = None
        self.t_grasp: int | None = None
        self._prev_obj: list[float] | None = None
        self._rest_since: int | None = None
        self.z_rest: float | None = None

    def update(self, state: RobotState, safety: SafetyStatus,
               events: Sequence[ModeEvent]) -> TaskStatus:
        """Score one tick: forces, touches, grasp and rest, then the task's ``_score``."""
        dt = self._common(state, safety)
        obj = state.objects.get(self.obj_name)
        if self.done or obj is None:
            return TaskStatus(self.phase if obj is not None else "no object", self.done,
                              self.success)
        self._grasp_update(state, obj)
        rest = self._rest_update(state, obj, dt)
        self._score(state, obj, rest, _tilt_cos(obj[3:]) >= UPRIGHT_COS)
        return TaskStatus(self.phase, self.done, self.success)

    def _score(self, state: RobotState, obj: np.ndarray, rest: bool, upright: bool) -> None:
        """The task's phases and end, after the shared bookkeeping (``upright``: within 10°)."""
        raise NotImplementedError

    def _holding(self, state: RobotState) -> bool:
        """Robot–object contact with the fingers stopped on the object (not shut empty)."""
        return (("robot", "object") in state.contacts
                and self.obj_width - 0.01 <= state.gripper <= self.obj_width
                + self.opts["open_margin"])

    def _grasp_update(self, state: RobotState, obj: np.ndarray) -> None:
        t = state.t_ns
        opening = state.gripper
        if self._prev_opening is not None and opening < self._prev_opening - 1e-5:
            self._last_closing_t = t
        self._prev_opening = opening
        closing = t - self._last_closing_t < 50_000_000
        touching = ("robot", "object") in state.contacts
        is_open = opening > self.obj_width + self.opts["open_margin"] and not closing
        if self.z_rest is None:
            self.z_rest = float(obj[2])
        if self.t_grasp is None:
            # an episode starts with an open-gripper contact that follows the last contact
            # of any kind by more than touch_gap_s (a finger deflected by the contact reads
            # as closing for a moment; the contact goes on as the same episode)
            if touching:
                if is_open and not self._touching and (
                        t - self._last_touch_t > self.opts["touch_gap_s"] * 1e9):
                    self.touches += 1
                self._touching = is_open
                self._last_touch_t = t
            else:
                self._touching = False
            if self._holding(state):
                self.t_grasp = t

    def _rest_update(self, state: RobotState, obj: np.ndarray, dt: float) -> bool:
        """True once the object has been still (and untouched) for ``rest_time_s``."""
        p = obj[:3].tolist()
        speed = 0.0 if self._prev_obj is None or dt <= 0 else math.dist(p, self._prev_obj) / dt
        self._prev_obj = p
        still = speed < self.opts["rest_speed"] and ("robot", "object") not in state.contacts
        if not still:
            self._rest_since = None
            return False
        if self._rest_since is None:
            self._rest_since = state.t_ns
        return state.t_ns - self._rest_since >= self.opts["rest_time_s"] * 1e9

    def _elapsed(self, t_ns: int | None) -> float | None:
        if t_ns is None:
            return None
        start = self.t_first_motion if self.t_first_motion is not None else self._t0
        return max(0.0, (t_ns - (start or 0)) * 1e-9)


GRASP_OPTIONS = (
    Option("jitter", "float", 0.01, "uniform jitter of the object's start position (± m)",
           min=0.0, max=0.05),
    Option("open_margin", "float", 0.005, "gripper counts as open when wider than the object "
           "by this (m)", min=0.0, max=0.04),
    Option("touch_gap_s", "float", 0.05, "contacts closer in time are one touch episode (s)",
           min=0.0, max=2.0),
    Option("rest_speed", "float", 0.005, "object speed below this is at rest (m/s)",
           min=1e-5, max=1.0),
    Option("rest_time_s", "float", 0.1, "object still this long is at rest (s)", min=0.0,
           max=5.0),
)


class PickPlaceTask(Grasping):
    """Pick a Ø 40 mm cylinder from a start circle and place it inside a Ø 60 mm goal."""

    name = "pick-place"
    description = "pick a Ø40 mm cylinder, place it fully inside a Ø60 mm goal circle"
    result_fields = (("goal_error_m", "goal error (m)"),)
    options = (
        Option("start", "floats", [0.45, 0.15], "start circle centre in B (x, y; m)", length=2,
               min=-1.0, max=1.0),
        Option("goal", "floats", [0.40, -0.20], "goal circle centre in B (x, y; m)", length=2,
               min=-1.0, max=1.0),
        Option("goal_diameter", "float", 0.06, "goal circle diameter (m)", min=0.041, max=0.5),
        *GRASP_OPTIONS,
    )
    obj_name = "cylinder"
    obj_width = 2 * CYLINDER_R

    def reset(self, rng: np.random.Generator) -> TaskSetup:
        """Jitter the cylinder inside the start circle (uniform in a disc of ``jitter``)."""
        self._reset_grasp()
        r = self.opts["jitter"] * math.sqrt(rng.uniform())
        a = rng.uniform(0, 2 * math.pi)
        sx, sy = self.opts["start"]
        self.start_xy = np.array([sx + r * math.cos(a), sy + r * math.sin(a)])
        self.goal_xy = np.asarray(self.opts["goal"], float)
        self.goal_r = self.opts["goal_diameter"] / 2
        self.boundary = False
        self.t_rest: int | None = None
        self.t_release: int | None = None
        self.rest_xy: np.ndarray | None = None
        sx, sy = self.opts["start"]
        self._goals = {"start": np.array([sx, sy, 0.0, self.goal_r]),
                       "goal": np.array([*self.goal_xy, 0.0, self.goal_r])}
        pose = np.array([*self.start_xy, CYLINDER_H / 2, 1.0, 0.0, 0.0, 0.0])
        return TaskSetup({"cylinder": pose})

    def _score(self, state: RobotState, obj: np.ndarray, rest: bool, upright: bool) -> None:
        """Phases and the end of the trial (see the module docstring for the definitions)."""
        if self.t_grasp is None:
            self.phase = "approach"
            if rest and not upright:  # knocked over before the grasp
                self._finish(state, obj, upright)
        else:
            holding = self._holding(state)
            if holding:
                self.phase = "carry"
                self.t_release = None
            elif self.t_release is None:
                self.t_release = state.t_ns
                self.phase = "release"
            if (rest and not holding) or obj[2] < -0.1:
                self._finish(state, obj, upright)

    def _finish(self, state: RobotState, obj: np.ndarray, upright: bool) -> None:
        self.rest_xy = obj[:2].copy()
        inside = upright and float(np.linalg.norm(obj[:2] - self.goal_xy)) + CYLINDER_R \
            <= self.goal_r
        self.boundary = not inside
        self.t_rest = self._rest_since if self._rest_since is not None else state.t_ns
        self.success = bool(inside and self.t_grasp is not None)
        self.done = True
        self.phase = "done"

    def result(self) -> TrialResult:
        """Touch, boundary and time (Table 6), phase times grab / carry / release."""
        phases: dict[str, float] = {}
        if self.t_grasp is not None:
            phases["grab"] = self._elapsed(self.t_grasp) or 0.0
            end = self.t_release if self.t_release is not None else self.t_rest
            if end is not None:
                phases["carry"] = (end - self.t_grasp) * 1e-9
                if self.t_rest is not None:
                    phases["release"] = max(0.0, (self.t_rest - end) * 1e-9)
        metrics = {}
        if self.rest_xy is not None:
            metrics["goal_error_m"] = float(np.linalg.norm(self.rest_xy - self.goal_xy))
        return TrialResult(
            self.name, self.success, self.touches, self.boundary if self.done else False,
            self._elapsed(self.t_rest) if self.done and self.t_grasp is not None else None,
            self.forces.max_n, self.forces.over_s, self.forces.stops, phases, metrics)

    def view(self, state: RobotState) -> TaskView:
        """TCP, gripper, the cylinder's position, the start and goal circles."""
        obj = state.objects.get(self.obj_name)
        objects = {} if obj is None else {self.obj_name: obj[:3].copy()}
        # positional (t_ns, eef, gripper, objects, goals, targets, phase, grasped, force):
        # keywords cost more, every tick
        return TaskView(state.t_ns, state.position.copy(), state.gripper, objects,
                        getattr(self, "_goals", {}), {}, self.phase,
                        obj is not None and self._holding(state), np.asarray(state.force))


class PegInHoleTask(Grasping):
    """Pick a 20 mm square peg, carry it to the hole block and insert it.

    Clearance: 1.0 mm per side (22 mm hole). MuJoCo itself is not the limit: with the
    oracle (peg centred to ≈ 0.01 mm) the 2 ms contact model inserted the peg at 0.5, 0.25,
    0.1 and 0.02 mm per side too (checked with scene copies); 1 mm is chosen so a person's
    few-millimetre aim, corrected by feel, gets the peg in after some jams (the
    ``oracle-sloppy`` operator). Inserted means the peg is upright, centred within the
    clearance and its bottom ``insert_depth`` below the block's top.
    Phases (the paper's Fig. 11): grab (first motion to grasp), move (grasp to the peg's
    tip inside the hole's mouth or touching the block), insert (to inserted).
    """

    name = "peg-in-hole"
    description = "pick a 20 mm square peg and insert it into a 22 mm hole (1 mm clearance)"
    options = (
        Option("start", "floats", [0.45, 0.15], "peg start in B (x, y; m)", length=2,
               min=-1.0, max=1.0),
        Option("hole", "floats", [0.42, -0.15], "hole centre in B (x, y; m)", length=2,
               min=-1.0, max=1.0),
        Option("insert_depth", "float", 0.03, "inserted when the peg bottom is this far below "
               "the block top (m)", min=0.005, max=HOLE_DEPTH),
        *GRASP_OPTIONS,
    )
    obj_name = "peg"
    obj_width = 2 * PEG_HALF

    def reset(self, rng: np.random.Generator) -> TaskSetup:
        """Jitter the peg's start position; the hole stays where the options put it."""
        self._reset_grasp()
        j = self.opts["jitter"]
        sx, sy = self.opts["start"]
        self.start_xy = np.array([sx + rng.uniform(-j, j), sy + rng.uniform(-j, j)])
        self.hole_xy = np.asarray(self.opts["hole"], float)
        self.t_move: int | None = None
        self.t_inserted: int | None = None
        return TaskSetup({"peg": np.array([*self.start_xy, PEG_H / 2, 1.0, 0.0, 0.0, 0.0]),
                          "hole": np.array([*self.hole_xy, 0.0, 1.0, 0.0, 0.0, 0.0])})

    def _score(self, state: RobotState, obj: np.ndarray, rest: bool, upright: bool) -> None:
        """Phases grab, move (to the hole's mouth), insert; the end of the trial."""
        bottom = float(obj[2]) - PEG_H / 2
        off = float(np.max(np.abs(obj[:2] - self.hole_xy)))
        if self.t_grasp is None:
            self.phase = "grab"
            if rest and not upright:
                self._end(False)
            return
        if self.t_move is None:
            self.phase = "move"
            at_mouth = off < 0.005 and bottom < HOLE_DEPTH + 0.005
            if at_mouth or ("object", "fixture") in state.contacts:
                self.t_move = state.t_ns
        if self.t_move is not None:
            self.phase = "insert"
            if upright and off <= CLEARANCE_M + 1e-3 and bottom <= HOLE_DEPTH - \
                    self.opts["insert_depth"]:
                self.t_inserted = state.t_ns
                self._end(True)
        if not self.done and rest and not self._holding(state) and (
                not upright or bottom < 0.002):
            self._end(False)  # dropped or knocked over

    def _end(self, ok: bool) -> None:
        self.done, self.success, self.phase = True, ok, "done"

    def result(self) -> TrialResult:
        """Phase times grab / move / insert, forces, touches, clearance."""
        phases: dict[str, float] = {}
        if self.t_grasp is not None:
            phases["grab"] = self._elapsed(self.t_grasp) or 0.0
            if self.t_move is not None:
                phases["move"] = (self.t_move - self.t_grasp) * 1e-9
                if self.t_inserted is not None:
                    phases["insert"] = (self.t_inserted - self.t_move) * 1e-9
        return TrialResult(self.name, self.success, self.touches, False,
                           self._elapsed(self.t_inserted), self.forces.max_n, self.forces.over_s,
                           self.forces.stops, phases, {"clearance_mm": CLEARANCE_M * 1e3})

    def view(self, state: RobotState) -> TaskView:
        """TCP, gripper, the peg and the hole (as a goal area of the clearance's radius)."""
        obj = state.objects.get(self.obj_name)
        objects = {} if obj is None else {self.obj_name: np.asarray(obj[:3]).copy()}
        goals = {"hole": np.array([*self.hole_xy, HOLE_DEPTH, HOLE_HALF])}
        return TaskView(state.t_ns, state.position.copy(), state.gripper, objects, goals,
                        phase=self.phase, grasped=obj is not None and self._holding(state),
                        force=np.asarray(state.force))
